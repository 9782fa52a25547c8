"""Temporal microdomains: the supra-graph, the multiplex optimiser, the events and the CLI."""
from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from sessile.colony import Colony
from sessile.errors import InputError, SessileError
from sessile.analysis import temporal as tm
from sessile.analysis.temporal_events import jaccard_pairs
from sessile.analysis.detection.communities import detect_communities
from sessile.analysis.detection.similarity import nmi
from sessile.analysis.network.contacts import contact_network
from sessile.analysis.synthetic import planted_domains
from sessile.io.trajectory import TrajectoryWriter, write_colony

from cli_helpers import assert_one_line_error, run_cli

la = pytest.importorskip("leidenalg")


# --------------------------------------------------------------------------- planted trajectory
SIDE = 12  # cells per side of the grid; quadrants A (top left), B (top right), C, D (bottom)
MERGE_FRAME, SPLIT_FRAME, DIVISION_FRAME, N_FRAMES = 3, 6, 2, 8


def _angles(x, y, t):
    """Planted orientation [deg] of the cell at grid point (x, y) in frame t."""
    top, right = y >= SIDE // 2, x >= SIDE // 2
    if top and not right:
        return 0.0                                   # A
    if top and right:
        return 0.0 if t >= MERGE_FRAME else 90.0     # B: turns to A's orientation, A and B merge
    if not right:
        return 45.0                                  # C (its left column divides at DIVISION_FRAME)
    if t >= SPLIT_FRAME and x >= SIDE - 3:
        return 45.0                                  # the right part of D turns away: D splits
    return 135.0                                     # D


def planted_trajectory(noise=0.02, seed=0):
    """N_FRAMES colonies of short rods on a grid, with two domains merging at MERGE_FRAME, one
    splitting at SPLIT_FRAME, and the left column of C dividing at DIVISION_FRAME (the mother's
    id ends, one daughter takes her place, the other a new column at x = -1)."""
    rng = np.random.default_rng(seed)
    gx, gy = np.meshgrid(np.arange(SIDE), np.arange(SIDE), indexing="ij")
    gx, gy = gx.ravel().astype(float), gy.ravel().astype(float)
    ids = np.arange(gx.size, dtype=np.int64)
    parents = np.full(gx.size, -1, dtype=np.int64)
    next_id = gx.size
    colonies = []
    for t in range(N_FRAMES):
        if t == DIVISION_FRAME:
            mothers = np.flatnonzero((gx == 0) & (gy < SIDE // 2))
            n = mothers.size
            new_a = np.arange(next_id, next_id + n)
            new_b = np.arange(next_id + n, next_id + 2 * n)
            next_id += 2 * n
            mother_ids = ids[mothers].copy()
            ids[mothers], parents[mothers] = new_a, mother_ids
            gx, gy = np.concatenate([gx, np.full(n, -1.0)]), np.concatenate([gy, gy[mothers]])
            ids, parents = np.concatenate([ids, new_b]), np.concatenate([parents, mother_ids])
        theta = np.deg2rad([_angles(a, b, t) for a, b in zip(gx, gy)]) + rng.normal(0, noise, gx.size)
        colonies.append(Colony(x=np.column_stack([gx, gy]), u=np.column_stack([np.cos(theta), np.sin(theta)]),
                               length=np.full(gx.size, 1.6), id=ids.copy(), parent=parents.copy(), t=0.1 * t))
    return colonies


def write_trajectory(path, colonies):
    with TrajectoryWriter(path, config_json="{}", dim=2) as writer:
        seen: set = set()
        for c in colonies:
            new = np.array([k for k, i in enumerate(c.id) if int(i) not in seen], dtype=np.int64)
            if new.size:
                writer.add_lineage(c.id[new], c.parent[new], np.full(new.size, c.t))
                seen.update(int(i) for i in c.id[new])
            writer.append_frame(c)


@pytest.fixture(scope="module")
def planted():
    return planted_trajectory()


def _noisy_frames(n_frames=3, n_side=4, noise=0.15, seed=0):
    """Frames of one planted colony (same cells, ids 0..N-1) with fresh angle noise each."""
    base, _ = planted_domains(n_side=n_side, angle_noise=noise, seed=seed)
    rng = np.random.default_rng(seed + 1)
    out = []
    for t in range(n_frames):
        th = base.theta + rng.normal(0, 0.05, base.n)
        out.append(Colony(x=base.x, u=np.column_stack([np.cos(th), np.sin(th)]), length=base.length, t=float(t)))
    return out


# --------------------------------------------------------------------------- lineage and supra-graph
def test_nearest_ancestors_against_a_walk_up_the_tree():
    rng = np.random.default_rng(3)
    parent = {0: -1, 1: -1}
    for cell in range(2, 400):  # a random tree, each cell the daughter of an earlier one
        parent[cell] = int(rng.integers(0, cell))
    prev = rng.choice(400, 60, replace=False)
    cur = rng.choice(400, 80, replace=False)
    ids = np.array(sorted(parent)), np.array([parent[k] for k in sorted(parent)])
    got = tm.nearest_ancestors(prev, cur, ids)
    where = {int(p): k for k, p in enumerate(prev)}
    for c, g in zip(cur, got):
        a = int(c)
        while a != -1 and a not in where:
            a = parent[a]
        assert g == (where[a] if a != -1 else -1)


def test_daughters_are_each_coupled_with_the_full_omega(planted):
    data = tm.prepare_frames(planted, mapping="signum", ct=0.9)
    supra = tm.build_supra_graph(data, 0.7)
    assert np.all(supra.coupling_w == 0.7)
    # every cell of a later frame has exactly one backward coupling (its nearest ancestor) ...
    later = np.arange(supra.offsets[1], supra.n_nodes)
    assert np.array_equal(np.bincount(supra.coupling_j, minlength=supra.n_nodes)[later], np.ones(later.size))
    # ... so a mother in the frame before the division has two forward couplings of omega each
    lo = supra.offsets[DIVISION_FRAME - 1]
    before = planted[DIVISION_FRAME - 1]
    mothers = lo + np.flatnonzero((before.x[:, 0] == 0) & (before.x[:, 1] < SIDE // 2))
    forward = np.bincount(supra.coupling_i, weights=supra.coupling_w, minlength=supra.n_nodes)
    assert np.allclose(forward[mothers], 1.4)
    others = np.setdiff1d(np.arange(lo, supra.offsets[DIVISION_FRAME]), mothers)
    assert np.allclose(forward[others], 0.7)


# --------------------------------------------------------------------------- the three limits
def test_omega_zero_gives_the_static_partitions():
    frames = _noisy_frames()
    data = tm.prepare_frames(frames, mapping="linear", ct=0.96)
    res = tm.temporal_domains(data, omega=0.0, seed=0)
    for t, colony in enumerate(frames):
        static = detect_communities(contact_network(colony), "linear", 0.96, repeats=3, seed=0)
        q_static = np.mean([p.quality for p in static])
        assert res.quality[t] == pytest.approx(q_static, rel=0.01)
        between_static = nmi(static[0].membership, static[1].membership)
        assert nmi(res.frame_labels(t), static[0].membership) >= between_static - 0.03
    # without coupling no domain spans two frames
    per_frame = [set(res.frame_labels(t).tolist()) for t in range(len(frames))]
    assert all(not (per_frame[a] & per_frame[b]) for a in range(3) for b in range(a + 1, 3))


def test_without_divisions_equals_find_partition_temporal():
    import igraph

    frames = _noisy_frames(n_frames=4, n_side=3)
    data = tm.prepare_frames(frames, mapping="linear", ct=0.96)
    omega, seed = 0.02, 7
    graphs = []
    for net, w in zip(data.networks, data.weights):
        keep = w != 0
        g = igraph.Graph(n=net.n, edges=np.column_stack([net.i[keep], net.j[keep]]).tolist())
        g.es["weight"] = w[keep].tolist()
        g.vs["id"] = list(range(net.n))
        graphs.append(g)
    ref, _ = la.find_partition_temporal(graphs, la.CPMVertexPartition, interslice_weight=omega,
                                        resolution_parameter=0, seed=seed, n_iterations=2)
    ref = np.concatenate(ref)
    supra = tm.build_supra_graph(data, omega)
    ours = tm.optimise_temporal(supra, seed=seed, layers="frames")
    assert np.array_equal(ours, tm.relabel(ref))

    def objective(labels):
        intra = supra.intra_w[labels[supra.intra_i] == labels[supra.intra_j]].sum()
        return intra + supra.coupling_w[labels[supra.coupling_i] == labels[supra.coupling_j]].sum()

    # the merged layout optimises the same objective, by another path
    merged = tm.optimise_temporal(supra, seed=seed, layers="merged")
    assert objective(merged) == pytest.approx(objective(ours), rel=0.01)


def test_large_omega_keeps_labels_along_lineages(planted):
    res = tm.temporal_domains(planted, omega=1e3, mapping="signum", ct=0.9, seed=0)
    anc = res.supra.ancestor
    has = anc >= 0
    assert np.array_equal(res.labels[has], res.labels[anc[has]])
    assert np.all(res.persistence == 1.0)
    # at moderate omega the planted merge and split change the labels
    moderate = tm.temporal_domains(planted, omega=0.5, mapping="signum", ct=0.9, seed=0)
    assert moderate.persistence.min() < 1.0


def test_same_seed_same_labels(planted):
    a = tm.temporal_domains(planted, omega=0.5, mapping="signum", ct=0.9, seed=4)
    b = tm.temporal_domains(planted, omega=0.5, mapping="signum", ct=0.9, seed=4)
    assert np.array_equal(a.labels, b.labels)
    assert a.events().equals(b.events())


# --------------------------------------------------------------------------- events and lifetimes
def test_jaccard_pairs_against_sets():
    rng = np.random.default_rng(5)
    prev = rng.integers(0, 6, 50)
    cur = rng.integers(3, 9, 70)
    anc = np.where(rng.random(70) < 0.9, rng.integers(0, 50, 70), -1)
    table = jaccard_pairs(prev, cur, anc)
    for a, b, j in zip(table["a"], table["b"], table["jaccard"]):
        sa = {k for k in range(50) if prev[k] == a}
        sb = {int(anc[k]) for k in range(70) if cur[k] == b and anc[k] >= 0}
        assert j == pytest.approx(len(sa & sb) / len(sa | sb))
    expected = {(int(prev[anc[k]]), int(cur[k])) for k in range(70) if anc[k] >= 0}
    assert set(zip(table["a"].tolist(), table["b"].tolist())) == expected


def test_planted_merge_and_split_are_found_at_their_frames(planted):
    res = tm.temporal_domains(planted, omega=0.5, mapping="signum", ct=0.9, seed=0)
    events = res.events()
    changes = events[events["event"].isin(["merge", "split", "birth", "death"])]
    assert sorted(zip(changes["event"], changes["frame"])) == [("merge", MERGE_FRAME), ("split", SPLIT_FRAME)]
    merge = changes[changes["event"] == "merge"].iloc[0]
    assert len(merge["sources"].split()) == 2 and merge["size_before"] == 72 and merge["size_after"] == 72
    split = changes[changes["event"] == "split"].iloc[0]
    assert len(split["targets"].split()) == 2 and split["size_before"] == 36 and split["size_after"] == 36
    # the division inside C is growth by division: 6 mothers, 12 daughters
    grow = events[(events["event"] == "growth") & (events["frame"] == DIVISION_FRAME)]
    assert len(grow) == 1 and grow.iloc[0]["born"] == 12 and grow.iloc[0]["joined"] == 0
    assert grow.iloc[0]["size_after"] - grow.iloc[0]["size_before"] == 6
    life = res.lifetimes().set_index("domain")
    assert len(life) == 5  # A, B, C, D and the split-off part of D
    assert sorted(life["end"]) == ["end", "end", "end", "end", "merge"]
    merged = life[life["end"] == "merge"].iloc[0]
    assert merged["last_frame"] == MERGE_FRAME - 1 and merged["left_censored"] and not merged["right_censored"]
    assert sorted(life["origin"]) == ["split", "start", "start", "start", "start"]
    new = life[life["origin"] == "split"].iloc[0]
    assert new["first_frame"] == SPLIT_FRAME and new["lifetime"] == pytest.approx(0.1 * (N_FRAMES - 1 - SPLIT_FRAME))


def test_kaplan_meier_against_a_hand_computed_case():
    from sessile.analysis.temporal_events import kaplan_meier, median_lifetime

    # lifetimes 0, 1, 2, 3, 5 exact and 2, 4 lower bounds; by hand, S = prod (1 - d/n):
    # t=0: 6/7; t=1: 6/7 * 5/6 = 5/7; t=2 (one death, and the lower bound 2 still at risk):
    # 5/7 * 4/5 = 4/7; t=3: 4/7 * 2/3 = 8/21; t=4: no death, 8/21; t=5: 0
    table = kaplan_meier([5, 2, 4, 0, 3, 2, 1], np.array([True, True, False, True, True, False, True]))
    assert table["lifetime"].tolist() == [0, 1, 2, 3, 4, 5]
    assert table["at_risk"].tolist() == [7, 6, 5, 3, 2, 1]
    assert table["deaths"].tolist() == [1, 1, 1, 1, 0, 1] and table["censored"].tolist() == [0, 0, 1, 0, 1, 0]
    np.testing.assert_allclose(table["survival"], [6 / 7, 5 / 7, 4 / 7, 8 / 21, 8 / 21, 0.0], rtol=1e-12)
    assert median_lifetime(table) == 3.0  # the first t with S(t) <= 1/2
    # without censoring the product-limit estimate is the empirical survival function
    x = np.random.default_rng(1).exponential(size=40)
    km = kaplan_meier(x, np.ones(40, dtype=bool))
    np.testing.assert_allclose(km["survival"], 1 - np.arange(1, 41) / 40, atol=1e-12)
    assert median_lifetime(km) == pytest.approx(np.sort(x)[19])
    # only lower bounds: nothing died, S stays 1 and the median is not estimable
    only = kaplan_meier([1.0, 2.0], np.array([False, False]))
    assert only["survival"].tolist() == [1.0, 1.0] and math.isnan(median_lifetime(only))
    assert kaplan_meier([], []).empty
    with pytest.raises(InputError, match="lifetime.*-1"):
        kaplan_meier([1.0, -1.0], np.array([True, True]))
    with pytest.raises(InputError, match="observed.*2 flags"):
        kaplan_meier([1.0, 2.0], np.array([True]))


def test_planted_lifetimes_carry_their_censoring_into_the_survival_table(planted):
    """In the planted trajectory only the split-off part of D is born inside the window, and
    it is still alive at the last frame: one lower bound, nothing dies, S = 1."""
    from sessile.analysis.temporal_events import censoring_flags, lifetime_survival

    life = tm.temporal_domains(planted, omega=0.5, mapping="signum", ct=0.9, seed=0).lifetimes()
    left, right = censoring_flags(life)
    assert left.tolist() == (life["first_frame"] == 0).tolist()
    assert right.tolist() == (life["last_frame"] == N_FRAMES - 1).tolist()
    assert int(left.sum()) == 4 and int((left & right).sum()) == 3  # A, C, D span the window; B merges away
    survival = lifetime_survival(life)
    assert survival.to_dict("list") == {"lifetime": [pytest.approx(0.1 * (N_FRAMES - 1 - SPLIT_FRAME))],
                                        "at_risk": [1], "deaths": [0], "censored": [1], "survival": [1.0]}
    # the same table read back from CSV, where the flags are strings
    as_text = life.astype({"left_censored": str, "right_censored": str})
    assert [a.tolist() for a in censoring_flags(as_text)] == [left.tolist(), right.tolist()]
    with pytest.raises(InputError, match="lifetimes.right_censored.*'maybe'"):
        censoring_flags(as_text.assign(right_censored="maybe"))


def test_omega_sweep_and_recommendation(planted):
    data = tm.prepare_frames(planted, mapping="signum", ct=0.9)
    sweep = tm.omega_sweep(data, [0.0, 0.5, 1e3])
    assert list(sweep["omega"]) == [0.0, 0.5, 1e3]
    assert sweep["persistence"].iloc[0] == 0.0 and sweep["persistence"].iloc[-1] == 1.0
    assert sweep["quality"].iloc[0] >= sweep["quality"].iloc[-1]
    assert sweep["quality_loss"].iloc[0] == 0.0
    # omega = 0.5 loses almost nothing against the planted domains and keeps most labels
    assert 0.0 <= sweep["quality_loss"].iloc[1] < 0.01 and sweep["persistence"].iloc[1] > 0.8
    assert tm.recommend_omega(sweep) == 0.5


# --------------------------------------------------------------------------- bad input
@pytest.mark.parametrize("omega", [-0.1, math.nan, math.inf, "x"])
def test_bad_omega_is_refused(omega):
    with pytest.raises(InputError, match="omega"):
        tm.check_omega(omega)


def test_api_refuses_one_frame_and_repeated_ids(planted):
    with pytest.raises(InputError, match="at least two frames"):
        tm.prepare_frames(planted[:1])
    bad = planted[1]
    dup = Colony(x=bad.x, u=bad.u, length=bad.length, id=np.zeros(bad.n, dtype=np.int64))
    with pytest.raises(InputError, match="repeats the cell id 0"):
        tm.prepare_frames([planted[0], dup])


def test_missing_leidenalg_gives_one_line(monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "leidenalg", None)
    with pytest.raises(SessileError, match=r"pip install 'sessile\[temporal\]'"):
        tm.load_leidenalg()


@pytest.fixture(scope="module")
def planted_file(tmp_path_factory, planted):
    path = tmp_path_factory.mktemp("temporal") / "planted.h5"
    write_trajectory(path, planted)
    return path


def test_cli_bad_inputs(tmp_path, capsys, planted, planted_file):
    one = tmp_path / "one.h5"
    write_colony(one, planted[0])
    code, _, err = run_cli(capsys, "analyze", one, "--temporal", "--out", tmp_path / "a")
    assert_one_line_error(code, err, "at least two frames")
    for omega in ("-1", "nan", "inf"):
        code, _, err = run_cli(capsys, "analyze", planted_file, "--temporal", "--omega", omega, "--out", tmp_path / "b")
        assert_one_line_error(code, err, "--omega", omega)
    code, _, err = run_cli(capsys, "analyze", planted_file, "--temporal", "--frames", "2:20", "--out", tmp_path / "c")
    assert_one_line_error(code, err, "--frames", "stop 20 is out of range", "8 frames")
    code, _, err = run_cli(capsys, "analyze", planted_file, "--temporal", "--frames", "9:", "--out", tmp_path / "c")
    assert_one_line_error(code, err, "--frames", "start 9")
    code, _, err = run_cli(capsys, "analyze", planted_file, "--temporal", "--frames", "7:", "--out", tmp_path / "c")
    assert_one_line_error(code, err, "at least two frames")
    # frames whose cells share no id and no lineage: the file carries no cell identity
    a = planted[0]
    b = Colony(x=a.x, u=a.u, length=a.length, id=a.id + 10_000, t=0.1)
    no_ids = tmp_path / "no_ids.h5"
    write_trajectory(no_ids, [a, b])
    code, _, err = run_cli(capsys, "analyze", no_ids, "--temporal", "--out", tmp_path / "d")
    assert_one_line_error(code, err, "id", "share no cell id")
    code, _, err = run_cli(capsys, "analyze", planted_file, "--omega", "0.1", "--out", tmp_path / "e")
    assert_one_line_error(code, err, "only with --temporal")


def test_cli_writes_the_tables_and_figures(tmp_path, capsys, planted_file):
    out = tmp_path / "out"
    code, stdout, err = run_cli(capsys, "analyze", planted_file, "--temporal", "--mapping", "signum", "--ct", "0.9",
                                "--omega", "0.5", "--frames", "1:8", "--out", out)
    assert code == 0, err
    assert "7 frames" in stdout
    table = pd.read_csv(out / "temporal.csv")
    assert list(table.columns) == ["frame", "id", "domain"] and sorted(table["frame"].unique()) == list(range(1, 8))
    events = pd.read_csv(out / "events.csv")
    assert {("merge", MERGE_FRAME), ("split", SPLIT_FRAME)} <= set(zip(events["event"], events["frame"]))
    assert (out / "lifetimes.csv").exists() and (out / "frames.csv").exists()
    survival = pd.read_csv(out / "survival.csv")
    assert list(survival.columns) == ["lifetime", "at_risk", "deaths", "censored", "survival"]
    assert survival["survival"].between(0, 1).all()
    assert (out / "figures" / "alluvial.png").exists()
    from sessile.viz.temporal import ffmpeg_available

    if ffmpeg_available():
        assert (out / "figures" / "colony.mp4").exists()
    else:
        assert len(list((out / "figures" / "colony_frames").glob("frame_*.png"))) == 7
    code, _, err = run_cli(capsys, "analyze", planted_file, "--temporal", "--out", out)
    assert_one_line_error(code, err, "exists", "--overwrite")


def test_movie_goes_through_ffmpeg_writer(tmp_path, planted, monkeypatch):
    """The MP4 path records one frame per analysed frame through matplotlib's FFMpegWriter."""
    import matplotlib.animation as animation
    from sessile.viz.temporal import write_colony_movie

    grabbed = []

    class FakeWriter:
        def __init__(self, fps):
            self.fps = fps

        def saving(self, fig, path, dpi):
            import contextlib

            self.fig = fig
            open(path, "wb").close()
            return contextlib.nullcontext()

        def grab_frame(self):
            grabbed.append(self.fig.axes[0].get_title())

    monkeypatch.setattr(animation, "FFMpegWriter", FakeWriter)
    monkeypatch.setattr("sessile.viz.temporal.ffmpeg_available", lambda: True)
    res = tm.temporal_domains(planted[:3], omega=0.5, mapping="signum", ct=0.9)
    paths = write_colony_movie(res, planted[:3], tmp_path, movie=True)
    assert paths == [tmp_path / "colony.mp4"] and paths[0].exists()
    assert grabbed == [f"frame {k}, t = {0.1 * k:.3g}" for k in range(3)]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["colony.mp4"]  # the temporary name is gone
    # an encoding that fails half-way leaves neither a truncated movie nor the temporary file
    FakeWriter.grab_frame = lambda self: (_ for _ in ()).throw(RuntimeError("ffmpeg died"))
    with pytest.raises(RuntimeError, match="ffmpeg died"):
        write_colony_movie(res, planted[:3], tmp_path / "failed", movie=True)
    assert list((tmp_path / "failed").iterdir()) == []


def test_png_frames_without_ffmpeg(tmp_path, planted, monkeypatch):
    """Without ffmpeg the colony over time is one PNG per analysed frame; asking for the MP4
    then is a one-line error that names ffmpeg."""
    from sessile.viz.temporal import write_colony_movie

    monkeypatch.setattr("sessile.viz.temporal.ffmpeg_available", lambda: False)
    res = tm.temporal_domains(planted[:3], omega=0.5, mapping="signum", ct=0.9)
    paths = write_colony_movie(res, planted[:3], tmp_path)
    assert [p.name for p in paths] == [f"frame_{k:05d}.png" for k in range(3)]
    assert all(p.parent == tmp_path / "colony_frames" and p.stat().st_size > 1000 for p in paths)
    assert not (tmp_path / "colony.mp4").exists()
    with pytest.raises(InputError, match="movie: an MP4 needs ffmpeg"):
        write_colony_movie(res, planted[:3], tmp_path / "b", movie=True)
    with pytest.raises(InputError, match="fps.*0"):
        write_colony_movie(res, planted[:3], tmp_path / "c", fps=0)


def test_3d_frames_keep_each_cell_in_its_domain_colour():
    """plot_colony draws 3D cells far to near; each capsule must still get its own domain's
    colour (a stand-in result gives the labels)."""
    from types import SimpleNamespace

    from matplotlib.figure import Figure
    from sessile.viz.temporal import _draw_frame

    z = np.array([2.0, 0.5, 1.0, 0.5])
    colony = Colony(x=np.column_stack([np.arange(4.0) * 3, np.zeros(4), z]), u=np.tile([1.0, 0.0, 0.0], (4, 1)),
                    length=np.full(4, 2.0), id=np.arange(4))
    labels = np.array([0, 1, 2, 3])
    result = SimpleNamespace(frame_labels=lambda t: labels, data=SimpleNamespace(frames=np.array([0]),
                                                                                times=np.array([0.0])))
    colours = np.array([[1.0, 0, 0, 1], [0, 1.0, 0, 1], [0, 0, 1.0, 1], [1.0, 1.0, 0, 1]])
    ax = Figure().add_subplot()
    _draw_frame(ax, result, colony, 0, colours, (np.array([-2.0, -2.0]), np.array([12.0, 2.0])))
    coll = ax.collections[-1]
    drawn_x = np.array([p.vertices[:, 0].mean() for p in coll.get_paths()])
    drawn_cell = np.rint(drawn_x / 3).astype(int)  # which cell each capsule is, by its x
    assert drawn_cell.tolist() == [1, 3, 2, 0]  # far (low z) first, ties in order
    np.testing.assert_array_equal(coll.get_facecolor(), colours[labels[drawn_cell]])


def test_real_ffmpeg_movie_has_every_frame_in_its_domain_colours(tmp_path, planted):
    """The MP4 through the installed ffmpeg: decoded back (ffmpeg, raw RGB), it has one
    600 x 600 frame per analysed frame, and each domain of the first frame covers part of the
    picture in its stable colour."""
    import shutil
    import subprocess

    from matplotlib import rcParams
    from sessile.viz.temporal import MOVIE_DPI, MOVIE_FIGSIZE, domain_colours, ffmpeg_available, write_colony_movie

    if not ffmpeg_available():
        pytest.skip("ffmpeg is not installed")
    res = tm.temporal_domains(planted, omega=0.5, mapping="signum", ct=0.9)
    (path,) = write_colony_movie(res, planted, tmp_path, fps=4)
    assert path == tmp_path / "colony.mp4" and sorted(p.name for p in tmp_path.iterdir()) == ["colony.mp4"]
    ffmpeg = shutil.which(rcParams["animation.ffmpeg_path"]) or rcParams["animation.ffmpeg_path"]
    raw = subprocess.run([ffmpeg, "-v", "error", "-i", str(path), "-f", "rawvideo", "-pix_fmt", "rgb24", "-"],
                         capture_output=True, check=True).stdout
    w, h = (int(round(v * MOVIE_DPI)) for v in MOVIE_FIGSIZE)
    assert len(raw) == N_FRAMES * h * w * 3
    frames = np.frombuffer(raw, dtype=np.uint8).reshape(N_FRAMES, h, w, 3).astype(float)
    colours = domain_colours(res)[:, :3] * 255
    for d in np.unique(res.frame_labels(0)):
        near = np.all(np.abs(frames[0] - colours[d]) < 30, axis=-1)
        assert near.mean() > 0.05, d  # a quarter of the cells, lossy-encoded
    assert not np.array_equal(frames[0], frames[-1])  # the merge and the split change the picture


def test_imported_time_lapse(tmp_path, capsys):
    """A tracked CellProfiler time-lapse (the bundled K-12 frames) goes through the same path;
    its TrackObjects divisions couple daughters to mothers."""
    from sessile.io.experimental import example_k12_path

    h5 = tmp_path / "k12.h5"
    code, _, err = run_cli(capsys, "import", "cellprofiler", example_k12_path(), "--frames", "all", "--out", h5)
    assert code == 0, err
    out = tmp_path / "out"
    code, _, err = run_cli(capsys, "analyze", h5, "--temporal", "--no-figures", "--out", out, "-q")
    assert code == 0, err
    table = pd.read_csv(out / "temporal.csv")
    assert sorted(table["frame"].unique()) == [0, 1, 2, 3]
    events = pd.read_csv(out / "events.csv")
    assert events["born"].sum() > 0  # daughters found through the lineage, inside their mothers' domains
    frames = pd.read_csv(out / "frames.csv")
    assert frames["persistence"].iloc[1:].between(0.5, 1.0).all()


def test_domain_colours_are_stable_and_differ_across_contacts(planted):
    from sessile.viz.temporal import alluvial_figure, domain_colours

    res = tm.temporal_domains(planted, omega=0.5, mapping="signum", ct=0.9)
    colours = domain_colours(res)
    assert colours.shape == (int(res.labels.max()) + 1, 4)
    s = res.supra
    a, b = res.labels[s.intra_i], res.labels[s.intra_j]
    cross = a != b
    assert cross.any() and not np.any(np.all(colours[a[cross]] == colours[b[cross]], axis=1))
    fig = alluvial_figure(res)
    ribbons, bars = fig.axes[0].collections
    assert len(bars.get_paths()) == sum(np.unique(res.frame_labels(t)).size for t in range(N_FRAMES))
    # one ribbon per (source, target) pair of domains with a descendant in common
    assert len(ribbons.get_paths()) == sum(
        len(jaccard_pairs(res.frame_labels(t - 1), res.frame_labels(t),
                          np.where(s.ancestor[s.offsets[t]:s.offsets[t + 1]] >= 0,
                                   s.ancestor[s.offsets[t]:s.offsets[t + 1]] - s.offsets[t - 1], -1)))
        for t in range(1, N_FRAMES))
