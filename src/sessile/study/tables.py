"""The tidy tables of a study: their names and columns (the contract between the
task graph that fills them and the figures, claims and report that read them).

Every table is a CSV file ``DIR/tables/<name>.csv`` with one row per observation.
Common key columns:

- ``source``: ``"sim"`` (a simulated colony of the ensemble) or ``"real"`` (an imported
  experimental colony);
- ``colony``: the colony's index in the ensemble (0, 1, ...) or the real colony's label
  (e.g. ``"k12_f88"``); in a table holding both, the indices are written as text
  ("0", "1", ...), so compare with ``str(s)``;
- ``frame``: the trajectory frame index (real colonies: their single frame, 0);
- ``t`` [sqrt(d/g)] and ``generation`` g = t alpha / ln 2 (MODEL-NOTES; real colonies:
  log2(N / 2), the generation at which a two-cell seed reaches N);
- ``N``: the number of cells.

Lengths are in cell diameters d, areas in d^2.

Tables
------
colonies
    One row per simulated colony: colony, seed, frames, N_final, t_final.
growth
    N(t) of every simulated colony every 0.05 generation, from its lineage (cells born
    by t minus cells divided by t), for the growth synchrony of Fig 5.2: colony, t,
    generation, N.
frames
    One row per analysed frame (simulated frames of the time series, and real colonies),
    colony-level measures: :data:`FRAME_COLUMNS`.
partitions
    One row per analysed frame x analysis x mapping x c_t, summarised over repeats:
    :data:`PARTITION_KEYS` + the ``*_mean``/``*_std`` columns of
    :func:`sessile.reporting.summary.summarise_repeats` (n_domains, domain_size, r_sigma,
    S_sigma, silhouette, quality), ``nmi_mean`` (mean pairwise NMI of the repeats),
    ``repeats``, and, where the resampled-network test ran (§5.6), ``resamples,
    resample_observed_size_mean, resample_permuted_size_mean, resample_F, resample_p``.
    ``analysis`` is ``"series"`` (every analysed frame: few c_t, few repeats), ``"sweep"``
    (the generations of the sweep figures: the full c_t sweep) or ``"match"`` (the
    simulated frame closest in N to each real colony, and the real colonies: linear at
    the sweep's c_t).
repeats
    One row per partition (repeat): PARTITION_KEYS + repeat, seed, quality, n_domains,
    domain_size, r_sigma, S_sigma, silhouette.
profiles
    Radial and pair functions: source, colony, frame, t, generation, N, quantity, r,
    value, count. ``quantity`` is ``"g"`` (g(r) of the bulk, eq 4.9), ``"C2"`` (C2(r),
    eq 4.19), ``"S_r"`` (radial nematic order, eq 5.2, r from the centre of mass) or
    ``"eta"`` (packing fraction in radial shells, eq 5.1). ``r`` is the bin mid-point
    [d] and ``count`` the number of cells (S_r, eta) or pairs (g, C2) in it.
distributions
    Histograms of bulk quantities (Fig 5.5): source, colony, frame, t, generation, N,
    quantity, lo, hi, count. ``quantity`` is ``"contact_number"`` (integer bins
    [k - 1/2, k + 1/2)) or ``"contact_angle"`` (c = |u_i . u_j| in 50 bins on [0, 1]).
domain_sizes
    Every domain of the best-quality repeat: PARTITION_KEYS + domain, size (cells),
    area (sum of cell areas, d^2), radius (smallest enclosing circle of its centres, d).
    Kept for the series analyses at the series c_t closest to 0.96 (every series
    mapping), for the sweep analyses at the sweep c_t closest to 0.96 (every mapping),
    and for the "match" analyses and real colonies at every sweep c_t (linear only).
nmi
    Pairwise NMI of partitions at the NMI generation (Fig 5.8): source, colony, frame,
    generation, N, ct, mapping_a, mapping_b, value; one row per pair of repeats (for
    mapping_a == mapping_b, the R(R-1)/2 distinct pairs; otherwise all R x R pairs).
reals
    One row per real colony: real (label), N, key (its task key; the imported colony is
    ``DIR/tasks/real/<key>.h5``).
matches
    The simulated frame closest in N to each real colony, per simulated colony (Figs
    5.15-5.16): real, colony, frame, N_real, N_sim. Their analyses are the "match"
    rows of the other tables (one analysis per distinct frame).
memberships
    Domain of every cell for the colony drawings (Fig 5.7): colony, frame, generation,
    mapping, ct, id, domain (best-quality repeat) — for colony 0 at the snapshot
    generations.

temporal_sweep, temporal_frames, temporal_events, temporal_lifetimes
    Only with a ``[temporal]`` section (:data:`TEMPORAL_TABLES`), one set per simulated
    colony, from :mod:`sessile.analysis.temporal` at the section's mapping and c_t.
    ``temporal_sweep``: colony, mapping, ct, omega, persistence (mean fraction of cells that
    keep their domain between consecutive frames), quality (mean static normalised quality),
    quality_loss, domains_per_frame, domains, mean_lifetime [generations] of the domains born
    and dead inside the window, recommended (the omega the others were made with).
    ``temporal_frames``: colony, mapping, ct, omega, frame, generation, t, n_cells, n_domains,
    quality, persistence (to the frame before; empty for the first). ``temporal_events``:
    colony, mapping, ct, omega and the columns of
    :data:`sessile.analysis.temporal_events.EVENT_COLUMNS`, with the generation of ``frame``.
    ``temporal_lifetimes``: colony, mapping, ct, omega, the columns of
    :data:`~sessile.analysis.temporal_events.LIFETIME_COLUMNS` (``lifetime`` in generations,
    t_first and t_last in sqrt(d/g)), generation_first, generation_last.

Non-tabular data: ``DIR/tables/consensus.npz`` holds the RCM-ordered consensus matrices
(Fig 5.9) as dense arrays averaged down to at most 400 x 400, under keys
``"<mapping>_g<generation>_ct<ct>"``.

Files
-----
:func:`write_tables` writes each table atomically with every float in full (the shortest
text that reads back to the same double; :func:`read_tables` reads it back exactly), so
the tables hold what the tasks computed, and claims and figures drawn from them are the
same whether drawn by the run or by ``--redraw``. A table without rows is written as an
empty line (never as a bare header). :func:`read_tables` trusts
nothing it reads: a table that is missing, empty, cut short (no final newline), not
UTF-8, not CSV, a bare header, or without one of its :data:`COLUMNS`, and a consensus
archive that does not load or holds anything but square matrices, each raise
:class:`~sessile.errors.InputError` naming the file.
"""
from __future__ import annotations

import io
from pathlib import Path

__all__ = ["TABLES", "EXTRA_TABLES", "TEMPORAL_TABLES",
           "FRAME_COLUMNS", "PARTITION_KEYS", "FRAME_KEYS", "COLUMNS", "write_tables",
           "read_tables", "read_table", "read_consensus", "table_files"]

#: Columns that identify an analysed frame.
FRAME_KEYS = ("source", "colony", "frame", "t", "generation", "N")

#: Colony-level measures of one analysed frame (table ``frames``).
FRAME_COLUMNS = FRAME_KEYS + (
    "n_contacts", "contact_number_mean", "n_bulk", "bulk_contact_number_mean", "contact_angle_mean",
    "parallel_fraction", "S", "C2_zero_crossing", "packing_fraction_mean", "bulk_packing_fraction_mean",
    "bulk_S_r", "edge_S_r", "colony_radius", "bulk_margin",
)

#: Columns that identify one partition setting (tables partitions, repeats, domain_sizes).
PARTITION_KEYS = FRAME_KEYS + ("analysis", "mapping", "ct")

#: Table names, in the order they are written.
TABLES = ("colonies", "growth", "frames", "partitions", "repeats", "profiles", "distributions",
          "domain_sizes", "nmi", "memberships")

#: Tables of the colonies themselves: the real colonies and the frames matched to them.
EXTRA_TABLES = ("reals", "matches")

#: Tables of the optional ``[temporal]`` section (written only by a study that has it).
TEMPORAL_TABLES = ("temporal_sweep", "temporal_frames", "temporal_events", "temporal_lifetimes")

_TEMPORAL_KEYS = ("colony", "mapping", "ct")

#: The columns each table must hold when it has rows (it may hold more).
COLUMNS = {
    "colonies": ("colony", "seed", "key", "frames", "N_final", "t_final"),
    "growth": ("colony", "t", "generation", "N"),
    "frames": FRAME_COLUMNS,
    "partitions": PARTITION_KEYS + ("repeats", "n_domains_mean", "domain_size_mean", "r_sigma_mean",
                                    "S_sigma_mean", "silhouette_mean", "nmi_mean"),
    "repeats": PARTITION_KEYS + ("repeat", "seed", "quality", "n_domains", "domain_size", "r_sigma", "S_sigma",
                                 "silhouette"),
    "profiles": FRAME_KEYS + ("quantity", "r", "value", "count"),
    "distributions": FRAME_KEYS + ("quantity", "lo", "hi", "count"),
    "domain_sizes": PARTITION_KEYS + ("domain", "size", "area", "radius"),
    "nmi": ("source", "colony", "frame", "generation", "N", "ct", "mapping_a", "mapping_b", "value"),
    "memberships": ("colony", "frame", "generation", "mapping", "ct", "id", "domain"),
    "reals": ("real", "N", "key"),
    "matches": ("real", "colony", "frame", "N_real", "N_sim"),
    "temporal_sweep": _TEMPORAL_KEYS + ("omega", "persistence", "quality", "quality_loss", "domains_per_frame",
                                        "domains", "mean_lifetime", "recommended"),
    "temporal_frames": _TEMPORAL_KEYS + ("omega", "frame", "generation", "t", "n_cells", "n_domains", "quality",
                                         "persistence"),
    "temporal_events": _TEMPORAL_KEYS + ("omega", "event", "frame", "generation", "domain", "size_before",
                                         "size_after"),
    "temporal_lifetimes": _TEMPORAL_KEYS + ("omega", "domain", "first_frame", "last_frame", "n_frames", "lifetime",
                                            "origin", "end", "left_censored", "right_censored", "generation_first",
                                            "generation_last"),
}

#: Where the consensus matrices are kept, relative to the study folder.
CONSENSUS_FILE = "tables/consensus.npz"

_AGAIN = "run the study again (without --redraw) to rebuild it"


def table_files(optional: tuple = ()) -> list[str]:
    """The files of :func:`write_tables`, relative to the study folder; ``optional``: the
    tables of the study's optional sections (:data:`TEMPORAL_TABLES`)."""
    return [f"tables/{name}.csv" for name in TABLES + EXTRA_TABLES + tuple(optional)] + [CONSENSUS_FILE]


def write_tables(out_dir, tables: dict, consensus: dict) -> list[Path]:
    """Write every table as ``tables/<name>.csv`` (floats in full; a table without rows as
    an empty line) and the consensus matrices as ``tables/consensus.npz``, each atomically.
    Returns the paths written."""
    import numpy as np

    from .store import atomic_write_bytes, atomic_write_text

    folder = Path(out_dir) / "tables"
    folder.mkdir(parents=True, exist_ok=True)
    written = []
    for name, df in tables.items():
        path = folder / f"{name}.csv"
        # a bare header is what a truncated file looks like, so an empty table has none
        atomic_write_text(path, df.to_csv(index=False) if len(df) else "\n")
        written.append(path)
    path = Path(out_dir) / CONSENSUS_FILE
    buf = io.BytesIO()
    np.savez_compressed(buf, **consensus)
    atomic_write_bytes(path, buf.getvalue())
    written.append(path)
    return written


def _exact_floats(pd) -> dict:
    """read_csv options that read every float back exactly: pandas 3 does by default (and
    deprecates the option), pandas 2 needs ``float_precision="round_trip"``."""
    return {} if int(pd.__version__.split(".")[0]) >= 3 else {"float_precision": "round_trip"}


def _read_bytes(path) -> bytes:
    """The bytes of a study product; :class:`~sessile.errors.InputError` naming the file when
    it is missing or cannot be read."""
    from ..errors import InputError

    try:
        return Path(path).read_bytes()
    except FileNotFoundError:
        raise InputError(f"{path}: missing; {_AGAIN}") from None
    except OSError as exc:
        raise InputError(f"{path}: cannot be read ({exc.strerror}); {_AGAIN}") from None


def read_table(path, name: str):
    """The table ``name`` from the CSV file ``path`` (a DataFrame; without rows or columns
    when it was written empty). Raises :class:`~sessile.errors.InputError` naming the file
    when it is missing or damaged (see the module docstring)."""
    import pandas as pd

    from ..errors import InputError

    where = str(path)
    data = _read_bytes(path)
    if not data:
        raise InputError(f"{where}: empty (truncated); {_AGAIN}")
    if not data.endswith(b"\n"):
        raise InputError(f"{where}: truncated (its last line is incomplete); {_AGAIN}")
    try:
        data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise InputError(f"{where}: not UTF-8 text (byte {exc.start}); {_AGAIN}") from None
    if not data.strip():
        return pd.DataFrame()
    try:
        # colony holds indices and real labels: read it as text, as claims and figures compare it
        df = pd.read_csv(io.BytesIO(data), dtype={"colony": str, "real": str}, low_memory=False,
                         **_exact_floats(pd))
    except (pd.errors.ParserError, pd.errors.EmptyDataError, ValueError) as exc:
        raise InputError(f"{where}: not a CSV table ({' '.join(str(exc).split())[:120]}); {_AGAIN}") from None
    if len(df) == 0:
        raise InputError(f"{where}: a header without rows (truncated); {_AGAIN}")
    missing = [c for c in COLUMNS.get(name, ()) if c not in df.columns]
    if missing:
        raise InputError(f"{where}: lacks the column(s) {', '.join(missing)} of table {name!r}; {_AGAIN}")
    return df


def read_consensus(path) -> dict:
    """{key: 2D array} from ``tables/consensus.npz``; :class:`~sessile.errors.InputError`
    naming the file when it is missing, does not load, or holds anything but square
    numeric matrices."""
    import numpy as np

    from ..errors import InputError

    where = str(path)
    data = _read_bytes(path)
    try:
        with np.load(io.BytesIO(data), allow_pickle=False) as npz:
            out = {k: npz[k] for k in npz.files}
    except Exception as exc:  # BadZipFile, zlib.error, EOFError, ValueError ...: any damage means unusable
        raise InputError(f"{where}: not a readable .npz archive ({type(exc).__name__}); {_AGAIN}") from None
    for key, mat in out.items():
        if mat.ndim != 2 or mat.shape[0] != mat.shape[1] or mat.dtype.kind not in "fiu":
            raise InputError(f"{where}: {key!r} is not a square numeric matrix (shape {mat.shape}); {_AGAIN}")
    return out


def read_tables(out_dir, optional: tuple = ()) -> tuple[dict, dict]:
    """({name: DataFrame}, {key: consensus matrix}) of the study folder ``out_dir``, every
    file checked by :func:`read_table` and :func:`read_consensus`; ``optional``: the tables
    of the study's optional sections, read and checked as the others."""
    from ..errors import InputError

    folder = Path(out_dir) / "tables"
    if not folder.is_dir():
        raise InputError(f"{folder}: missing; run the study first")
    tables = {name: read_table(folder / f"{name}.csv", name) for name in TABLES + EXTRA_TABLES + tuple(optional)}
    return tables, read_consensus(Path(out_dir) / CONSENSUS_FILE)
