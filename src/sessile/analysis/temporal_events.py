"""Domain lineages: births, deaths, growth, merges, splits and continuations between frames.

For each pair of consecutive analysed frames (t-1, t), a domain b of frame t is compared with
a domain a of frame t-1 through the **ancestor ids** of b's cells: A(b) is the set of the
nearest ancestors-or-self in frame t-1 of b's cells (a mother of two daughters in b counts
once). Their overlap is the Jaccard index J(a, b) = |a ∩ A(b)| / |a ∪ A(b)|. In the style of
Greene, Doyle & Cunningham (2010), a and b are **matched** when J(a, b) >= threshold
(default 0.3); a domain id present in both frames is also matched with itself, since the
shared labels of the multilayer optimisation already say it is the same domain. Then, with
P(b) the matched domains of frame t-1 and S(a) the matched domains of frame t:

- ``birth``: P(b) is empty (b has no predecessor);
- ``death``: S(a) is empty (a has no successor); its ``frame`` is the first frame without it;
- ``merge``: |P(b)| >= 2 (``sources`` P(b) became ``targets`` b);
- ``split``: |S(a)| >= 2;
- ``growth`` / ``continuation``: a one-to-one match (|S(a)| = |P(b)| = 1), ``growth`` when b
  has more cells than a, ``continuation`` otherwise.

A small domain absorbed by a much larger one has a small Jaccard index (|a| / |a ∪ b|) and
is then recorded as a ``death``; the absorbing domain's row counts it in ``joined``.

**Censoring.** A domain present in the first analysed frame was born before the window
(``left_censored``), one present in the last is still alive after it (``right_censored``):
either way its measured lifetime is only a lower bound, and a domain born late has less
window left to live. :func:`kaplan_meier` is the product-limit estimate of the lifetime
distribution with right-censored lifetimes entering as lower bounds;
:func:`lifetime_survival` applies it to the domains born inside the window (a left-censored
domain's birth, hence the start of its lifetime, is unknown).
"""
from __future__ import annotations

import numpy as np
import pandas as pd

from ..errors import InputError

__all__ = ["DEFAULT_THRESHOLD", "EVENTS", "EVENT_COLUMNS", "LIFETIME_COLUMNS", "SURVIVAL_COLUMNS", "jaccard_pairs",
           "domain_events", "domain_lifetimes", "censoring_flags", "kaplan_meier", "median_lifetime",
           "lifetime_survival"]

#: Jaccard threshold for a match between domains of consecutive frames.
DEFAULT_THRESHOLD = 0.3

EVENTS = ("birth", "death", "growth", "merge", "split", "continuation")

EVENT_COLUMNS = ["event", "frame", "frame_before", "domain", "sources", "targets", "size_before", "size_after",
                 "jaccard", "born", "joined"]

LIFETIME_COLUMNS = ["domain", "first_frame", "last_frame", "t_first", "t_last", "n_frames", "lifetime",
                    "size_first", "size_max", "size_last", "origin", "end", "left_censored", "right_censored"]

#: Columns of a Kaplan-Meier table (:func:`kaplan_meier`).
SURVIVAL_COLUMNS = ["lifetime", "at_risk", "deaths", "censored", "survival"]


def _check_threshold(threshold) -> float:
    try:
        value = float(threshold)
    except (TypeError, ValueError):
        raise InputError(f"threshold: expected a number in (0, 1], got {threshold!r}") from None
    if not 0.0 < value <= 1.0:
        raise InputError(f"threshold: expected a number in (0, 1], got {threshold!r}")
    return value


def jaccard_pairs(prev_labels, cur_labels, ancestor) -> pd.DataFrame:
    """Overlap of the domains of two consecutive frames through ancestor ids.

    ``prev_labels`` (N_prev,), ``cur_labels`` (N_cur,) domain ids; ``ancestor`` (N_cur,)
    index into the previous frame of each current cell's nearest ancestor-or-self (-1 for
    none). Returns one row per pair (a, b) with a nonzero overlap: ``a``, ``b``,
    ``intersection`` |a ∩ A(b)|, ``jaccard``.
    """
    prev_labels = np.asarray(prev_labels, dtype=np.int64)
    cur_labels = np.asarray(cur_labels, dtype=np.int64)
    ancestor = np.asarray(ancestor, dtype=np.int64)
    has = ancestor >= 0
    # the set A(b): each (ancestor, b) once
    anc_b = np.unique(np.column_stack([ancestor[has], cur_labels[has]]), axis=0)
    b_ids, a_set_size = np.unique(anc_b[:, 1], return_counts=True) if anc_b.size else (np.zeros(0, np.int64),) * 2
    pairs, inter = (np.unique(np.column_stack([prev_labels[anc_b[:, 0]], anc_b[:, 1]]), axis=0, return_counts=True)
                    if anc_b.size else (np.zeros((0, 2), np.int64), np.zeros(0, np.int64)))
    a_ids, a_size = np.unique(prev_labels, return_counts=True)
    size_a = a_size[np.searchsorted(a_ids, pairs[:, 0])] if pairs.size else np.zeros(0, np.int64)
    size_ab = a_set_size[np.searchsorted(b_ids, pairs[:, 1])] if pairs.size else np.zeros(0, np.int64)
    jac = inter / (size_a + size_ab - inter) if pairs.size else np.zeros(0)
    return pd.DataFrame({"a": pairs[:, 0], "b": pairs[:, 1], "intersection": inter, "jaccard": jac})


def _ids(values) -> str:
    return " ".join(str(int(v)) for v in values)


def domain_events(result, threshold: float = DEFAULT_THRESHOLD) -> pd.DataFrame:
    """The events table of a :class:`~sessile.analysis.temporal.TemporalDomains` result.

    One row per event, columns :data:`EVENT_COLUMNS`: ``event`` (one of :data:`EVENTS`),
    ``frame`` (trajectory frame index where the change is first seen), ``frame_before`` (the
    previous analysed frame), ``domain`` (the domain the row is about: b for birth, merge,
    growth and continuation; a for death and split), ``sources`` / ``targets``
    (space-separated domain ids in frame_before / frame), ``size_before`` (cells of the
    sources) and ``size_after`` (cells of the targets), ``jaccard`` (space-separated, one per
    source-target pair of the row), ``born`` (cells of the targets whose ancestor in
    frame_before is a source but which are not that cell itself: born by division inside)
    and ``joined`` (cells of the targets whose ancestor lies outside the sources, or that
    have none). Rows are ordered by frame, then event, then domain.
    """
    threshold = _check_threshold(threshold)
    supra, frames = result.supra, result.data.frames
    rows = []
    for t in range(1, supra.n_frames):
        lo, mid, hi = supra.offsets[t - 1], supra.offsets[t], supra.offsets[t + 1]
        prev, cur = result.labels[lo:mid], result.labels[mid:hi]
        anc_global = supra.ancestor[mid:hi]
        anc = np.where(anc_global >= 0, anc_global - lo, -1)
        jp = jaccard_pairs(prev, cur, anc)
        a_ids, a_n = np.unique(prev, return_counts=True)
        b_ids, b_n = np.unique(cur, return_counts=True)
        size_a, size_b = dict(zip(a_ids.tolist(), a_n.tolist())), dict(zip(b_ids.tolist(), b_n.tolist()))
        jac = {(int(a), int(b)): float(j) for a, b, j in zip(jp["a"], jp["b"], jp["jaccard"])}
        matched = {k for k, j in jac.items() if j >= threshold}
        matched |= {(d, d) for d in set(size_a) & set(size_b)}
        pred: dict[int, list] = {b: [] for b in size_b}
        succ: dict[int, list] = {a: [] for a in size_a}
        for a, b in sorted(matched):
            pred[b].append(a)
            succ[a].append(b)
        same_cell = np.zeros(cur.size, dtype=bool)
        same_cell[anc >= 0] = result.data.ids[t][anc >= 0] == result.data.ids[t - 1][anc[anc >= 0]]
        anc_label = np.where(anc >= 0, prev[np.maximum(anc, 0)], -1)

        def growth_counts(sources, targets):
            inside = np.isin(cur, targets)
            from_src = inside & (anc >= 0) & np.isin(anc_label, sources)
            return int(np.sum(from_src & ~same_cell)), int(np.sum(inside & ~from_src))

        def row(event, domain, sources, targets):
            born, joined = growth_counts(sources, targets)
            jj = [jac.get((a, b), 0.0) for a in sources for b in targets]
            rows.append({"event": event, "frame": int(frames[t]), "frame_before": int(frames[t - 1]),
                         "domain": int(domain), "sources": _ids(sources), "targets": _ids(targets),
                         "size_before": int(sum(size_a[a] for a in sources)),
                         "size_after": int(sum(size_b[b] for b in targets)),
                         "jaccard": " ".join(f"{j:.4g}" for j in jj), "born": born, "joined": joined})

        for b, ps in pred.items():
            if not ps:
                row("birth", b, [], [b])
            elif len(ps) >= 2:
                row("merge", b, ps, [b])
            elif len(succ[ps[0]]) == 1:
                row("growth" if size_b[b] > size_a[ps[0]] else "continuation", b, ps, [b])
        for a, ss in succ.items():
            if not ss:
                row("death", a, [a], [])
            elif len(ss) >= 2:
                row("split", a, [a], ss)
    table = pd.DataFrame(rows, columns=EVENT_COLUMNS)
    if len(table):
        table["_e"] = table["event"].map({e: k for k, e in enumerate(EVENTS)})
        table = table.sort_values(["frame", "_e", "domain"], kind="stable").drop(columns="_e").reset_index(drop=True)
    return table


def domain_lifetimes(result, events: pd.DataFrame) -> pd.DataFrame:
    """One row per shared domain id, columns :data:`LIFETIME_COLUMNS`.

    ``first_frame``/``last_frame`` (trajectory frame indices) and ``t_first``/``t_last``
    [sqrt(d/g)] of its first and last appearance; ``n_frames`` analysed frames it appears in;
    ``lifetime`` = t_last - t_first [sqrt(d/g)]; cell counts at the first appearance, the
    largest and at the last; ``origin`` how it appeared (``start`` in the first analysed
    frame, else ``birth``, ``split``, ``merge`` or ``continuation``: the event of that frame
    that names it as a target without it among the sources) and ``end`` how it ended
    (``end`` in the last analysed frame, else ``death``, ``merge``, ``split`` or
    ``continuation``: the event of the next frame that names it as a source without it among
    the targets); ``left_censored`` / ``right_censored``: present in the first / last analysed
    frame, so that its true lifetime is longer than the one measured.
    """
    supra, data = result.supra, result.data
    frame_of = supra.frame_of
    labels = result.labels
    if labels.size == 0:
        return pd.DataFrame(columns=LIFETIME_COLUMNS)
    k = int(labels.max()) + 1
    counts = np.zeros((supra.n_frames, k), dtype=np.int64)
    np.add.at(counts, (frame_of, labels), 1)
    present = counts > 0
    first = present.argmax(axis=0)
    last = supra.n_frames - 1 - present[::-1].argmax(axis=0)
    # how each domain appeared and ended, read once from the events rows
    rank = {"birth": 0, "split": 1, "merge": 2, "continuation": 3, "growth": 3}
    precedence = {"death": 0, "merge": 1, "split": 2, "continuation": 3, "growth": 3}
    origin_of: dict = {}
    ends_of: dict = {}
    for e, f, s, tg in zip(events["event"], events["frame"], events["sources"], events["targets"]):
        src = {int(v) for v in str(s).split()} if isinstance(s, str) else set()
        tgt = {int(v) for v in str(tg).split()} if isinstance(tg, str) else set()
        for d in tgt - src:
            key = (int(f), d)
            if key not in origin_of or rank[e] < rank[origin_of[key]]:
                origin_of[key] = e
        for d in src - tgt:
            key = (int(f), d)
            if key not in ends_of or precedence[e] < precedence[ends_of[key]]:
                ends_of[key] = e
    rows = []
    for d in range(k):
        f0, f1 = int(first[d]), int(last[d])
        origin, end = "start", "end"
        if f0 > 0:
            origin = origin_of.get((int(data.frames[f0]), d), "continuation")
        if f1 < supra.n_frames - 1:
            end = ends_of.get((int(data.frames[f1 + 1]), d), "death")
        origin = "continuation" if origin == "growth" else origin
        end = "continuation" if end == "growth" else end
        sizes = counts[:, d]
        rows.append({"domain": d, "first_frame": int(data.frames[f0]), "last_frame": int(data.frames[f1]),
                     "t_first": float(data.times[f0]), "t_last": float(data.times[f1]),
                     "n_frames": int(present[:, d].sum()), "lifetime": float(data.times[f1] - data.times[f0]),
                     "size_first": int(sizes[f0]), "size_max": int(sizes.max()), "size_last": int(sizes[f1]),
                     "origin": origin, "end": end, "left_censored": f0 == 0,
                     "right_censored": f1 == supra.n_frames - 1})
    return pd.DataFrame(rows, columns=LIFETIME_COLUMNS)


def censoring_flags(lifetimes: pd.DataFrame) -> tuple[np.ndarray, np.ndarray]:
    """(left, right): (n,) bool arrays of the ``left_censored`` and ``right_censored`` columns
    of a lifetimes table, read as booleans whether they hold bools or, as after a round trip
    through CSV, the strings "True" / "False"."""
    out = []
    for column in ("left_censored", "right_censored"):
        if column not in lifetimes.columns:
            raise InputError(f"lifetimes: missing the column {column!r}")
        values = lifetimes[column]
        if values.dtype == bool:
            out.append(values.to_numpy())
            continue
        text = values.astype(str).str.strip().str.lower()
        bad = ~text.isin(["true", "false"])
        if bad.any():
            raise InputError(f"lifetimes.{column}: expected True or False, got {values[bad].iloc[0]!r}")
        out.append(text.eq("true").to_numpy())
    return out[0], out[1]


def kaplan_meier(lifetime, observed) -> pd.DataFrame:
    """Kaplan-Meier (product-limit) estimate of the survival function S(t) = P(T > t) of
    lifetimes T of which some are right-censored.

    ``lifetime`` (n,) finite, >= 0, in any unit (sqrt(d/g) or generations); ``observed``
    (n,) bool: True where the lifetime is exact, False where it is a lower bound (the
    domain was still alive when observation stopped). One row per distinct lifetime value
    t_i, ascending, columns :data:`SURVIVAL_COLUMNS`: ``at_risk`` n_i (lifetimes >= t_i),
    ``deaths`` d_i (exact lifetimes equal to t_i), ``censored`` (lower bounds equal to t_i)
    and ``survival`` S(t_i) = prod_{t_j <= t_i} (1 - d_j / n_j), evaluated by
    ``scipy.stats.ecdf`` on ``scipy.stats.CensoredData``. A lower bound equal to a death
    time counts as at risk at it, the usual convention. No exact lifetime leaves S = 1.
    """
    from scipy import stats

    t = np.asarray(lifetime, dtype=float).reshape(-1)
    obs = np.asarray(observed).reshape(-1)
    if obs.shape != t.shape:
        raise InputError(f"observed: expected {t.size} flags, one per lifetime, got {obs.size}")
    if obs.size and obs.dtype != bool:
        raise InputError(f"observed: expected booleans, got dtype {obs.dtype}")
    bad = ~np.isfinite(t) | (t < 0)
    if bad.any():
        raise InputError(f"lifetime: expected finite values >= 0, got {t[bad][0]!r}")
    if t.size == 0:
        return pd.DataFrame({c: np.zeros(0, dtype=float if c in ("lifetime", "survival") else np.int64)
                             for c in SURVIVAL_COLUMNS})
    times, inverse = np.unique(t, return_inverse=True)
    deaths = np.bincount(inverse, weights=obs, minlength=times.size).astype(np.int64)
    censored = np.bincount(inverse, weights=~obs, minlength=times.size).astype(np.int64)
    at_risk = t.size - np.concatenate([[0], np.cumsum(deaths + censored)[:-1]])
    if obs.any():
        fit = stats.ecdf(stats.CensoredData(uncensored=t[obs], right=t[~obs]))
        survival = fit.sf.evaluate(times)
    else:
        survival = np.ones(times.size)
    return pd.DataFrame({"lifetime": times, "at_risk": at_risk, "deaths": deaths, "censored": censored,
                         "survival": survival}, columns=SURVIVAL_COLUMNS)


def median_lifetime(survival: pd.DataFrame) -> float:
    """The Kaplan-Meier median of a :func:`kaplan_meier` table: the smallest lifetime t with
    S(t) <= 1/2, in the table's unit; NaN when S stays above 1/2 (more than half the
    lifetimes outlast the longest one measured, so the median is not estimable)."""
    reached = np.flatnonzero(survival["survival"].to_numpy(float) <= 0.5)
    return float(survival["lifetime"].iloc[reached[0]]) if reached.size else float("nan")


def lifetime_survival(lifetimes: pd.DataFrame, by: str | None = None) -> pd.DataFrame:
    """Kaplan-Meier lifetime distribution of the domains born inside the analysed window.

    ``lifetimes``: a :func:`domain_lifetimes` table (or the study's ``temporal_lifetimes``
    rows). Left-censored domains are left out, since their lifetime started at an unknown
    time before the window; right-censored ones enter as lower bounds. Returns the
    :func:`kaplan_meier` table (``lifetime`` in the table's unit); with ``by``, one estimate
    per value of that column, which comes first.
    """
    left, right = censoring_flags(lifetimes)
    born = lifetimes[~left].reset_index(drop=True).assign(_observed=~right[~left])
    if by is None:
        return kaplan_meier(born["lifetime"], born["_observed"].to_numpy(bool))
    if by not in lifetimes.columns:
        raise InputError(f"by: the lifetimes table has no column {by!r}")
    parts = []
    for value, rows in born.groupby(by, sort=True):
        table = kaplan_meier(rows["lifetime"], rows["_observed"].to_numpy(bool))
        table.insert(0, by, value)
        parts.append(table)
    return (pd.concat(parts, ignore_index=True) if parts
            else pd.DataFrame(columns=[by, *SURVIVAL_COLUMNS]))
