"""A small but complete synthetic table set of a study (the contract of
:mod:`sessile.study.tables`), for the claims, figures and report tests.

Not a test module. :func:`synthetic_tables` builds every table for two simulated colonies
(series frames every half generation from g = 5 to 11, sweeps at g = 7, 9, 11) and two
real colonies, shaped so that every claim of :func:`sessile.study.claims.evaluate_claims`
holds; tests then break one table at a time. :func:`synthetic_files` also writes the
HDF5 files the colony figures read (colony 0's trajectory, the real colonies) and the
consensus matrices.
"""
from __future__ import annotations

import functools
import io
import json
import math
from pathlib import Path

import numpy as np
import pandas as pd

from sessile.colony import Colony
from sessile.io.trajectory import TrajectoryWriter, write_colony
from sessile.study.tables import FRAME_COLUMNS, FRAME_KEYS, PARTITION_KEYS

MAPPINGS = ("heaviside", "signum", "linear")
SWEEP_CT = (0.1, 0.2, 0.56, 0.81, 0.86, 0.91, 0.96, 0.99)
SERIES_CT = (0.81, 0.96)
SWEEP_GENERATIONS = (7, 9, 11)
SERIES_GENERATIONS = tuple(np.arange(5.0, 11.01, 0.5))
REAL = {"k12_f88": 330, "k12_f89": 420}      # label -> N (generation log2(N/2) ~ 7.4, 7.7)
SNAPSHOT_GENERATIONS = (7.0, 9.0)
N_COLONIES = 2
REPEATS = 3
DRAWN_CELLS = 150                            # cells per drawn frame (the files are small)


def settings() -> dict:
    return {"sweep_generations": list(SWEEP_GENERATIONS), "nmi_generation": 9, "representative_ct": 0.96,
            "consensus_ct": 0.81, "mappings": list(MAPPINGS), "sweep_ct": list(SWEEP_CT),
            "series_ct": list(SERIES_CT), "real": list(REAL), "snapshot_generations": list(SNAPSHOT_GENERATIONS)}


def _n_cells(g: float, colony: int) -> int:
    """Synchronised growth: N = 2 * 2^g with a half-generation wobble."""
    return int(round(2 * 2 ** g * (1 + 0.06 * math.sin(2 * math.pi * g + colony))))


def zero_crossing(g: float) -> float:
    """The synthetic first zero crossing of C2 [d], growing linearly in g."""
    return 2.0 + 0.5 * (g - 5.0)


def _size_mean(mapping: str, ct: float, g: float) -> float:
    """Mean domain size [cells]: shrinking with c_t, growing with g."""
    return 1.5 + (1.0 - ct) * 30 * (1 + 0.1 * (g - 5)) + (0.5 if mapping == "heaviside" else 0.0)


def _silhouette(mapping: str, ct: float) -> float:
    if mapping == "heaviside":
        return 0.2 + 0.1 * ct
    return 0.6 - 3.0 * (ct - 0.96) ** 2          # maximum at c_t = 0.96


def _domains(rng, n: int, mean: float) -> tuple[np.ndarray, np.ndarray]:
    """Sizes [cells] and areas [d^2] of domains covering about n cells: areas are
    exponential above one cell's area (2.6 d^2), sizes = area / 2.9 rounded."""
    k = max(2, int(round(n / mean)))
    area = 2.6 + rng.exponential(2.9 * max(mean - 0.9, 0.1), k)
    return np.maximum(1, np.round(area / 2.9)).astype(int), area


def _frame_rows(rng) -> list[dict]:
    rows = []
    for c in range(N_COLONIES):
        for g in SERIES_GENERATIONS:
            n = _n_cells(g, c)
            rows.append({"source": "sim", "colony": c, "frame": int(round(2 * g)), "t": g / 2, "generation": g,
                         "N": n})
    for label, n in REAL.items():
        rows.append({"source": "real", "colony": label, "frame": 0, "t": math.nan,
                     "generation": math.log2(n / 2), "N": n})
    return rows


def synthetic_tables(seed: int = 0, roundtrip: bool = True) -> dict[str, pd.DataFrame]:
    """Every table of :data:`sessile.study.tables.TABLES` and ``EXTRA_TABLES``, small and
    deterministic; with ``roundtrip`` passed through CSV as ``read_tables`` gives them.
    Built once per process; each call returns fresh copies."""
    return {k: v.copy() for k, v in _synthetic_tables(seed, roundtrip).items()}


@functools.lru_cache(maxsize=4)
def _synthetic_tables(seed: int, roundtrip: bool) -> dict[str, pd.DataFrame]:
    rng = np.random.default_rng(seed)
    keys = _frame_rows(rng)

    colonies = pd.DataFrame({"colony": range(N_COLONIES), "seed": [11, 12], "frames": [23, 23],
                             "N_final": [_n_cells(11.0, c) for c in range(N_COLONIES)], "t_final": [5.5, 5.5]})
    growth = pd.DataFrame([{"colony": c, "frame": k, "t": k / 4, "generation": k / 2, "N": _n_cells(k / 2, c)}
                           for c in range(N_COLONIES) for k in range(23)])

    frames = []
    for key in keys:
        g, n = key["generation"], key["N"]
        radius = math.sqrt(n) * 0.9
        frames.append({**key, "n_contacts": int(1.7 * n), "contact_number_mean": 3.4, "n_bulk": int(0.5 * n),
                       "bulk_contact_number_mean": 3.6, "contact_angle_mean": 0.72,
                       "parallel_fraction": 0.62 + rng.normal(0, 0.01), "S": 0.1,
                       "C2_zero_crossing": zero_crossing(g) + rng.normal(0, 0.05),
                       "packing_fraction_mean": 0.8 + 0.005 * g, "bulk_packing_fraction_mean": 0.85 + 0.005 * g,
                       "bulk_S_r": 2 / math.pi + rng.normal(0, 0.005), "edge_S_r": 0.45 + rng.normal(0, 0.01),
                       "colony_radius": radius, "bulk_margin": 8.0})
    frames = pd.DataFrame(frames, columns=list(FRAME_COLUMNS))

    partitions, repeats, domain_sizes = [], [], []

    def add_partition(key, analysis, mapping, ct, keep_domains, resample=False):
        g, n = key["generation"], key["N"]
        mean = _size_mean(mapping, ct, g)
        sil = _silhouette(mapping, ct)
        reps = []
        for r in range(REPEATS):
            k = max(1, int(round(n / (mean * (1 + rng.normal(0, 0.03))))))
            reps.append({"repeat": r, "seed": r, "quality": 0.3 + rng.normal(0, 0.01), "n_domains": k,
                         "domain_size": n / k, "r_sigma": 0.8 * math.sqrt(n / k) + rng.normal(0, 0.02),
                         "S_sigma": 0.99 - 0.3 * (1 - ct) + rng.normal(0, 0.002),
                         "silhouette": sil + rng.normal(0, 0.002)})
        base = {**key, "analysis": analysis, "mapping": mapping, "ct": ct}
        repeats.extend({**base, **rep} for rep in reps)
        rep = pd.DataFrame(reps)
        row = dict(base)
        for col in ("n_domains", "domain_size", "r_sigma", "S_sigma", "silhouette", "quality"):
            row[f"{col}_mean"] = float(rep[col].mean())
            row[f"{col}_std"] = float(rep[col].std(ddof=0))
        row["algorithm"] = "components" if mapping == "heaviside" else "leiden"
        deterministic = mapping == "heaviside" or (mapping == "linear" and ct <= 0.2)
        row["nmi_mean"] = 1.0 if deterministic else 0.8 + 0.15 * ct
        row["repeats"] = REPEATS
        if resample:
            row.update({"resamples": 4, "resample_observed_size_mean": mean, "resample_permuted_size_mean": 1.2,
                        "resample_F": 50.0, "resample_p": 1e-6})
        partitions.append(row)
        if keep_domains:
            sizes, area = _domains(rng, n, mean)
            domain_sizes.append(pd.DataFrame({**{k: [v] * sizes.size for k, v in base.items()},
                                              "domain": np.arange(sizes.size), "size": sizes, "area": area,
                                              "radius": 0.6 * np.sqrt(area)}))

    sim_keys = [k for k in keys if k["source"] == "sim"]
    for key in sim_keys:
        for mapping in MAPPINGS:
            for ct in SERIES_CT:
                add_partition(key, "series", mapping, ct, keep_domains=True)
        if key["generation"] in SWEEP_GENERATIONS:
            for mapping in MAPPINGS:
                for ct in SWEEP_CT:
                    add_partition(key, "sweep", mapping, ct, keep_domains=False, resample=True)
    match_keys = [k for k in keys if k["source"] == "real"]
    matched = {}
    for label, n_real in REAL.items():
        for c in range(N_COLONIES):
            own = [k for k in sim_keys if k["colony"] == c]
            matched.setdefault(label, []).append(min(own, key=lambda k: abs(k["N"] - n_real)))
            match_keys.append(matched[label][-1])
    seen = set()
    for key in match_keys:
        ident = (key["source"], key["colony"], key["frame"])
        if ident in seen:
            continue
        seen.add(ident)
        for ct in SWEEP_CT:
            add_partition(key, "match", "linear", ct, keep_domains=True)
    partitions = pd.DataFrame(partitions)
    repeats = pd.DataFrame(repeats)
    domain_sizes = pd.concat(domain_sizes, ignore_index=True)

    profiles, distributions = [], []
    for key in sim_keys:
        g, n = key["generation"], key["N"]
        radius = math.sqrt(n) * 0.9
        z = zero_crossing(g)
        for r in np.arange(0.05, 8.0, 0.1):
            gr = 1 + 1.5 * math.exp(-((r - (1.1 - 0.01 * g)) / 0.2) ** 2) if r > 0.7 else 0.0
            profiles.append({**key, "quantity": "g", "r": r, "value": gr, "count": 10})
        for r in np.arange(0.125, 2.5 * z, 0.25):
            profiles.append({**key, "quantity": "C2", "r": r, "value": math.cos(math.pi * r / (2 * z)) * math.exp(-r / z),
                             "count": 100})
        for r in np.arange(1.0, radius, 2.0):
            edge = r > radius - 4
            profiles.append({**key, "quantity": "S_r", "r": r, "value": 0.35 if edge else 2 / math.pi, "count": 20})
            profiles.append({**key, "quantity": "eta", "r": r, "value": 0.5 if edge else 0.8 + 0.01 * g, "count": 20})
        for k_c in range(9):
            distributions.append({**key, "quantity": "contact_number", "lo": k_c - 0.5, "hi": k_c + 0.5,
                                  "count": int(n * math.exp(-((k_c - 3.5) / 1.5) ** 2) / 3)})
        edges = np.linspace(0, 1, 51)
        for lo, hi in zip(edges[:-1], edges[1:]):
            c = 0.5 * (lo + hi)
            distributions.append({**key, "quantity": "contact_angle", "lo": lo, "hi": hi,
                                  "count": int(n * (1 + 3 * c ** 6) / 20)})
    profiles = pd.DataFrame(profiles)
    distributions = pd.DataFrame(distributions)

    nmi = []
    for key in sim_keys:
        if key["generation"] != 9:
            continue
        for a_i, a in enumerate(MAPPINGS):
            for b in MAPPINGS[a_i:]:
                for ct in SWEEP_CT:
                    n_pairs = REPEATS * (REPEATS - 1) // 2 if a == b else REPEATS * REPEATS
                    for _ in range(n_pairs):
                        if a == b == "heaviside" or (a == b == "linear" and ct <= 0.2):
                            value = 1.0
                        else:
                            value = min(1.0, 0.5 + 0.5 * ct + rng.normal(0, 0.02))
                        nmi.append({k: key[k] for k in ("source", "colony", "frame", "generation", "N")}
                                   | {"ct": ct, "mapping_a": a, "mapping_b": b, "value": value})
    nmi = pd.DataFrame(nmi)

    memberships = []
    for g in SNAPSHOT_GENERATIONS:
        colony = drawn_colony(0, g)
        for ct in (0.56, 0.86, 0.96):
            cell = 12 * (1.0 - ct) + 1.5                      # domain = square patch of side `cell` d
            ix = np.floor(colony.x[:, 0] / cell).astype(int)
            iy = np.floor(colony.x[:, 1] / cell).astype(int)
            _, domain = np.unique(ix * 1000 + iy, return_inverse=True)
            memberships.append(pd.DataFrame({"colony": 0, "frame": int(round(2 * g)), "generation": g,
                                             "mapping": "linear", "ct": ct, "id": colony.id,
                                             "domain": domain.reshape(-1)}))
    memberships = pd.concat(memberships, ignore_index=True)

    reals = pd.DataFrame({"real": list(REAL), "N": list(REAL.values()), "key": ["abc123", "def456"]})
    matches = pd.DataFrame([{"real": label, "colony": m["colony"], "frame": m["frame"], "N_real": REAL[label],
                             "N_sim": m["N"]} for label, ms in matched.items() for m in ms])
    tables = {"colonies": colonies, "growth": growth, "frames": frames, "partitions": partitions,
              "repeats": repeats, "profiles": profiles, "distributions": distributions,
              "domain_sizes": domain_sizes, "nmi": nmi, "memberships": memberships, "reals": reals,
              "matches": matches}
    if roundtrip:   # as read back from tables/*.csv: mixed sim/real colony columns become text
        tables = {k: pd.read_csv(io.StringIO(v.to_csv(index=False, float_format="%.10g"))) for k, v in tables.items()}
    return tables


def drawn_colony(colony: int, g: float, n: int | None = None) -> Colony:
    """A small disc of rods with patchy orientations (the frame drawn for colony ``colony``
    at generation ``g``; at most :data:`DRAWN_CELLS` cells)."""
    n = n or min(_n_cells(g, colony), DRAWN_CELLS)
    rng = np.random.default_rng(1000 * colony + int(10 * g))
    radius = 1.1 * math.sqrt(n)
    rho = radius * np.sqrt(rng.uniform(0, 1, n))
    phi = rng.uniform(0, 2 * math.pi, n)
    x = np.column_stack([rho * np.cos(phi), rho * np.sin(phi)])
    theta = np.floor(x[:, 0] / 4) * 0.7 + np.floor(x[:, 1] / 4) * 1.3 + rng.normal(0, 0.1, n)
    u = np.column_stack([np.cos(theta), np.sin(theta)])
    return Colony(x=x, u=u, length=rng.uniform(2.0, 4.0, n), t=g / 2)


def synthetic_files(folder) -> dict:
    """Write colony 0's trajectory (every growth frame), the real colonies' one-frame files,
    and build the consensus matrices. Returns ``{"trajectories", "real_colonies", "consensus"}``
    as :func:`sessile.study.figures.draw_figures` takes them."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    traj = folder / "colony0.h5"
    # the frames have t = g / 2, i.e. alpha = 2 ln 2, which Fig 5.1 reads from the config to
    # find the frames of its generations (with "{}" it found none and drew three notes)
    config = json.dumps({"growth": {"rate": 2.0 * math.log(2.0)}})
    with TrajectoryWriter(traj, config_json=config, dim=2) as writer:
        for k in range(23):
            writer.append_frame(drawn_colony(0, k / 2))
    real = {}
    for label, n in REAL.items():
        path = folder / f"{label}.h5"
        write_colony(path, drawn_colony(5, math.log2(n / 2), n=DRAWN_CELLS), source="synthetic")
        real[label] = path
    consensus = {}
    for mapping in MAPPINGS:
        for g in SWEEP_GENERATIONS:
            block = 5 if mapping == "heaviside" else 3
            n = 60
            lab = np.arange(n) // block
            consensus[f"{mapping}_g{g}_ct0.81"] = (lab[:, None] == lab[None, :]).astype(float) * 0.9
    return {"trajectories": {0: traj}, "real_colonies": real, "consensus": consensus}


__all__ = ["settings", "synthetic_tables", "synthetic_files", "drawn_colony", "zero_crossing", "FRAME_KEYS",
           "PARTITION_KEYS"]
