"""Gather the task results of a study into its tidy tables (:mod:`sessile.study.tables`,
which also writes and reads them under ``DIR/tables``).
"""
from __future__ import annotations

import logging

import numpy as np
import pandas as pd

from .store import Store
from .tables import EXTRA_TABLES, TABLES, TEMPORAL_TABLES, read_tables, write_tables

__all__ = ["collect_tables", "write_tables", "read_tables", "EXTRA_TABLES"]

log = logging.getLogger(__name__)


def collect_tables(nodes: dict, outcome, store: Store) -> tuple[dict[str, pd.DataFrame], dict[str, np.ndarray]]:
    """The study's tables and consensus matrices from the records and payloads of ``outcome``
    (the temporal tables only when the graph has temporal nodes)."""
    temporal = TEMPORAL_TABLES if any(node.kind == "temporal" for node in nodes.values()) else ()
    parts: dict[str, list] = {name: [] for name in TABLES + EXTRA_TABLES + temporal}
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
