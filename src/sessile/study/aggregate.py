"""Gather the task results of a study into its tidy tables (:mod:`sessile.study.tables`),
and write and read them under ``DIR/tables``.
"""
from __future__ import annotations

import io
import logging
from pathlib import Path

import numpy as np
import pandas as pd

from .store import Store, atomic_path, atomic_write_text
from .tables import EXTRA_TABLES, TABLES

__all__ = ["collect_tables", "write_tables", "read_tables", "EXTRA_TABLES"]

log = logging.getLogger(__name__)


def collect_tables(nodes: dict, outcome, store: Store) -> tuple[dict[str, pd.DataFrame], dict[str, np.ndarray]]:
    """The study's tables and consensus matrices from the records and payloads of ``outcome``."""
    parts: dict[str, list] = {name: [] for name in TABLES + EXTRA_TABLES}
    consensus: dict[str, np.ndarray] = {}
    colonies, growth = [], []
    seen: set = set()
    for name, node in nodes.items():
        rec = outcome.records.get(name)
        if rec is None:
            continue
        if node.kind == "grow":
            colonies.append({"colony": rec["colony"], "seed": rec["seed"], "key": rec["key"],
                             "frames": len(rec["frames"]), "N_final": rec["frames"][-1]["N"],
                             "t_final": rec["frames"][-1]["t"], "mean_substeps": rec.get("mean_substeps")})
            rate = nodes[name].rate
            growth.append(pd.DataFrame({"colony": rec["colony"], "t": rec["growth"]["t"],
                                        "generation": np.asarray(rec["growth"]["t"]) * rate / np.log(2),
                                        "N": rec["growth"]["N"]}))
            continue
        if node.kind == "real":
            parts["reals"].append(pd.DataFrame([{"real": rec["label"], "N": rec["N"], "key": rec["key"]}]))
        if name.startswith("match["):
            s, label = name[len("match["):-1].split(",", 1)
            real = outcome.records.get(f"real[{label}]")
            parts["matches"].append(pd.DataFrame([{"real": label, "colony": int(s), "frame": rec["frame"],
                                                   "N_real": real["N"] if real else np.nan, "N_sim": rec["N"]}]))
        if rec["key"] in seen:  # two match nodes on one frame share one result
            continue
        seen.add(rec["key"])
        payload = store.read_pickle(node.kind, rec["key"])
        for table, df in payload["tables"].items():
            parts[table].append(df)
        consensus.update(payload["consensus"])
    tables = {name: (pd.concat(dfs, ignore_index=True) if dfs else pd.DataFrame()) for name, dfs in parts.items()}
    tables["colonies"] = pd.DataFrame(colonies)
    tables["growth"] = pd.concat(growth, ignore_index=True) if growth else pd.DataFrame()
    for name, df in tables.items():
        sort = [c for c in ("source", "colony", "frame", "analysis", "mapping", "ct", "repeat", "quantity")
                if c in df.columns]
        if sort and len(df):
            df["colony"] = df["colony"].astype(str) if df["colony"].map(type).nunique() > 1 else df["colony"]
            tables[name] = df.sort_values(sort, kind="stable", key=_sort_key).reset_index(drop=True)
    return tables, consensus


def _sort_key(col: pd.Series) -> pd.Series:
    if col.dtype == object:
        return col.astype(str)
    return col


def write_tables(out_dir, tables: dict[str, pd.DataFrame], consensus: dict[str, np.ndarray]) -> list[Path]:
    """Write every table as ``tables/<name>.csv`` and the consensus matrices as
    ``tables/consensus.npz``, each atomically."""
    folder = Path(out_dir) / "tables"
    folder.mkdir(parents=True, exist_ok=True)
    written = []
    for name, df in tables.items():
        path = folder / f"{name}.csv"
        atomic_write_text(path, df.to_csv(index=False, float_format="%.10g"))
        written.append(path)
    path = folder / "consensus.npz"
    with atomic_path(path) as tmp:
        buf = io.BytesIO()
        np.savez_compressed(buf, **consensus)
        tmp.write_bytes(buf.getvalue())
    written.append(path)
    return written


def read_tables(out_dir) -> tuple[dict[str, pd.DataFrame], dict[str, np.ndarray]]:
    """The tables and consensus matrices written by :func:`write_tables`."""
    from ..errors import InputError

    folder = Path(out_dir) / "tables"
    if not folder.is_dir():
        raise InputError(f"{out_dir}: has no tables/ folder; run the study first")
    tables = {}
    for name in TABLES + EXTRA_TABLES:
        path = folder / f"{name}.csv"
        try:
            # colony holds indices and real labels: read it as text, as claims and figures compare it
            tables[name] = pd.read_csv(path, dtype={"colony": str, "real": str}, low_memory=False)
        except FileNotFoundError:
            raise InputError(f"{path}: missing; run the study again (without --redraw)") from None
        except pd.errors.EmptyDataError:
            tables[name] = pd.DataFrame()
    consensus = {}
    path = folder / "consensus.npz"
    if path.is_file():
        with np.load(path) as data:
            consensus = {k: data[k] for k in data.files}
    return tables, consensus
