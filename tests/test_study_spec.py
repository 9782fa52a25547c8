"""The study file is checked completely before anything runs: every refusal is one
``sessile: error:`` line with exit status 2 and nothing written into --out; and (hypothesis)
any study the loader accepts builds its task graph, and every grow task's Simulation and
every real colony's import go through."""
from __future__ import annotations

import copy
import tomllib
from datetime import timedelta

import numpy as np
import pytest
import tomli_w
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from cli_helpers import assert_one_line_error, run_cli
from sessile.config import MAX_SEED, Config
from sessile.errors import InputError
from sessile.study.spec import MAX_GENERATION, STUDY_RUN_FIELDS, load_study
from study_files import TINY

BASE = tomllib.loads(TINY)


def _merge(base: dict, top: dict) -> dict:
    out = copy.deepcopy(base)
    for k, v in top.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = _merge(out[k], v)
        else:
            out[k] = v
    return out


def _clean(d):
    """TOML has no null: a None value leaves the key out (its default applies)."""
    if isinstance(d, dict):
        return {k: _clean(v) for k, v in d.items() if v is not None}
    if isinstance(d, list):
        return [_clean(x) for x in d]
    return d


def _study(tmp_path, edit: dict, name: str = "study.toml"):
    path = tmp_path / name
    path.write_text(tomli_w.dumps(_clean(_merge(BASE, edit))))
    return path


def _refused(tmp_path, capsys, path, *fragments, extra=()):
    """``sessile study PATH --out OUT`` exits 2 with one line holding the fragments; OUT is not made."""
    out = tmp_path / "out"
    code, _, err = run_cli(capsys, "study", path, "--out", out, "--workers", "1", "-q", *extra)
    assert_one_line_error(code, err, *fragments)
    assert not out.exists(), "the refused study created --out"


def _mask_file(path, n_frames: int = 1):
    """A label-mask TIFF of 8 touching rods (4 x 12 px each, 2 rows of 4), one page per frame."""
    import tifffile

    frames = []
    for _ in range(n_frames):
        img = np.zeros((40, 80), np.uint16)
        label = 1
        for row in (8, 14):
            for col in (6, 22, 38, 54):
                img[row:row + 5, col:col + 14] = label
                label += 1
        frames.append(img)
    tifffile.imwrite(path, np.stack(frames) if n_frames > 1 else frames[0])
    return path


# ----------------------------------------------------------------------------- [model.*]
@pytest.mark.parametrize("edit, fragments", [
    ({"model": {"walls": {"kind": "channel", "width": 1.0}}}, ("walls.width = 1",)),
    ({"model": {"walls": {"kind": "channel", "width": 1.05}}}, ("walls.width = 1.05", "intersects the seed")),
    ({"model": {"walls": {"kind": "well", "radius": 1.2}}}, ("walls.radius = 1.2",)),
    ({"model": {"walls": {"kind": "channel", "width": 10.0, "top": 3.0}}}, ("walls.top = 3", "run.dimensions = 3")),
    ({"model": {"walls": {"kind": "substrate"}}}, ("walls.kind = 'substrate'", "run.dimensions = 3")),
    ({"model": {"run": {"dimensions": 3}}}, ("run.dimensions = 3", "walls.kind = 'none'")),
    ({"model": {"run": {"dimensions": 3}, "walls": {"kind": "substrate"},
                "physics": {"dynamics": "overdamped", "friction_length": 1.0}}},
     ("physics.dynamics = 'overdamped'", "run.dimensions = 3")),
    ({"model": {"run": {"backend": "cuda"}}}, ("run.backend = 'cuda'",)),
    ({"model": {"growth": {"split_min": 0.8}}}, ("growth.split_min = 0.8",)),
    ({"model": {"growth": {"split_min": 3.0, "split_mean": 2.5}}}, ("growth",)),
    ({"model": {"physics": {"stiffness": 1e300}}}, ("physics.stiffness = 1e+300",)),
    ({"model": {"seed": {"kind": "file", "file": "no-such-seed.h5"}}}, ("seed.file", "no-such-seed.h5")),
    ({"model": {"run": {"threads": 1000}}}, ("run.threads", "1000")),
])
def test_model_settings_get_the_simulate_checks(tmp_path, capsys, edit, fragments):
    _refused(tmp_path, capsys, _study(tmp_path, edit), *fragments)


def test_cuda_refused_without_a_gpu(tmp_path, capsys):
    """This machine has no GPU, so backend = "cuda" must be refused here (with one, it runs)."""
    from sessile.engine.backend import cuda_unusable

    if cuda_unusable() is None:
        pytest.skip("a usable GPU: backend = 'cuda' is valid here")
    _refused(tmp_path, capsys, _study(tmp_path, {"model": {"run": {"backend": "cuda"}}}),
             "run.backend = 'cuda' is not available")


def test_seed_file_checked_like_simulate(tmp_path, capsys):
    """A seed file that exists is read at load: one of the other dimension is refused."""
    from sessile.io.trajectory import write_colony
    from sessile.study.tasks import import_real

    col = import_real({"file": "bundled:k12", "frame": 88, "importer": "auto", "diameter_px": None})
    seed = tmp_path / "seed2d.h5"
    write_colony(seed, col)
    edit = {"model": {"seed": {"kind": "file", "file": str(seed)}, "run": {"dimensions": 3},
                      "walls": {"kind": "substrate"}}}
    _refused(tmp_path, capsys, _study(tmp_path, edit), "seed.file", "2D colony")
    load_study(_study(tmp_path, {"model": {"seed": {"kind": "file", "file": str(seed)}}}, "ok.toml"))


@pytest.mark.parametrize("key", sorted(STUDY_RUN_FIELDS))
def test_model_run_fields_the_study_sets_are_refused(tmp_path, capsys, key):
    value = 7 if key in ("seed", "until_cells", "max_steps") else 0.25
    _refused(tmp_path, capsys, _study(tmp_path, {"model": {"run": {key: value}}}), f"run.{key}",
             "set by the study")


def test_config_toml_records_the_base_seed(tmp_path):
    spec = load_study(_study(tmp_path, {}))
    cfg = spec.model_config_for()
    assert cfg.run.seed == 3 and cfg.run.until_cells is None
    assert spec.colony_config(cfg, 1).run.seed == 4


# ----------------------------------------------------------------------------- frames, seeds, margins
@pytest.mark.parametrize("edit, fragments", [
    ({"frames": {"series_step": 1e-12}}, ("frames.series_step", "rounds to 0")),
    ({"frames": {"series_step": 0.2}}, ("frames.series_step", "multiple of 0.5")),
    ({"frames": {"generations": [-1.0, 6.0]}}, ("frames.generations", "-1", "outside [0, 20]")),
    ({"frames": {"snapshots": [-0.5]}}, ("frames.snapshots", "-0.5")),
    ({"frames": {"nmi_generation": 20.5}}, ("frames.nmi_generation", "20.5")),
    ({"frames": {"series_from": 1e300}}, ("frames.series_from", "1e+300")),
    ({"frames": {"generations": [5.0, 21.0], "snapshots": [21.0]}, "ensemble": {"until_generation": None}},
     ("frames.generations", "21")),
    ({"ensemble": {"until_generation": 20.5}}, ("ensemble.until_generation", "20.5")),
    ({"ensemble": {"until_generation": 1e-12}}, ("ensemble.until_generation", "rounds to generation 0")),
    ({"ensemble": {"until_generation": -2.0}}, ("ensemble.until_generation", "-2")),
    ({"ensemble": {"seed": MAX_SEED}}, ("ensemble", f"seed = {MAX_SEED}", "colonies = 2")),
    ({"ensemble": {"seed": MAX_SEED + 1}}, ("ensemble.seed",)),
    ({"analysis": {"seed": MAX_SEED}}, (f"analysis.seed = {MAX_SEED}", "sweep.repeats = 2")),
    ({"analysis": {"seed": MAX_SEED - 5}, "sweep": {"repeats": 2, "resamples": 7}}, ("sweep.resamples = 7",)),
    ({"analysis": {"bulk_margin": 1e300}}, ("analysis.bulk_margin", "1e+300")),
    ({"analysis": {"bulk_margin": 5e4}}, ("analysis.bulk_margin = 50000", "N = 128")),
])
def test_study_fields_refused(tmp_path, capsys, edit, fragments):
    _refused(tmp_path, capsys, _study(tmp_path, edit), *fragments)


def test_largest_seeds_and_margins_that_fit_are_accepted(tmp_path):
    spec = load_study(_study(tmp_path, {"ensemble": {"seed": MAX_SEED - 1},
                                        "analysis": {"seed": MAX_SEED - 1, "bulk_margin": 1e4}}))
    cfg = spec.model_config_for()
    assert spec.colony_config(cfg, 1).run.seed == MAX_SEED
    assert spec.until_generation == 6.0 and spec.series_generations == [5.0, 5.5, 6.0]


def test_bulk_margin_bound_is_what_the_analysis_can_hold():
    """The bound's reason: the g(r)/C2 shells reach out to the margin. At the bound of a tiny
    study (MAX_SPREAD = 1e4 d) the analysis of the K-12 frame finishes, each bulk empty."""
    from sessile.checks import MAX_SPREAD
    from sessile.study.tasks import import_real, analyse_snapshot

    col = import_real({"file": "bundled:k12", "frame": 88, "importer": "auto", "diameter_px": None})
    common = {"contact_distance": 1.2, "algorithm": "leiden", "bulk_margin": MAX_SPREAD, "seed": 0, "edge_width": 2.0}
    opts = {"analysis": "series", "mappings": ["linear"], "ct": [0.96], "repeats": 1, "colony_level": True,
            "c2_rmax": 30.0}
    out = analyse_snapshot(col, {"source": "real", "colony": "k", "frame": 0, "rate": None}, common, opts)
    assert int(out["tables"]["frames"]["n_bulk"].iloc[0]) == 0


# ----------------------------------------------------------------------------- [[real]]
def test_duplicate_real_labels_refused(tmp_path, capsys):
    twice = {"real": [{"file": "bundled:k12", "frame": 88}, {"file": "bundled:k12", "frame": 88}]}
    _refused(tmp_path, capsys, _study(tmp_path, twice), "real[1]", "k12_f88", "real[0]")
    named = {"real": [{"file": "bundled:k12", "frame": 88, "label": "a"},
                      {"file": "bundled:k12", "frame": 89, "label": "a"}]}
    _refused(tmp_path, capsys, _study(tmp_path, named, "b.toml"), "label 'a'")


@pytest.mark.parametrize("real, fragments", [
    ({"file": "nowhere.csv"}, ("real[0]", "nowhere.csv not found")),
    ({"file": "bundled:k12", "frame": 7}, ("real[0]", "frame 7 not found")),
    ({"file": "bundled:k12", "frame": 88, "diameter_px": 0.01}, ("real[0]", "diameter_px 0.01")),
    ({"file": "bundled:k12", "frame": 88, "diameter_px": 1e300}, ("real[0]", "diameter_px 1e+300")),
    ({"file": "bundled:k12", "frame": 88, "diameter_px": -3.0}, ("real.0.diameter_px",)),
    ({"file": "bundled:k12", "frame": 88, "importer": "sessile"}, ("real[0]", "not an HDF5 file")),
    ({"file": "bundled:k12", "frame": 88, "importer": "masks"}, ("real[0]", "not a label image")),
    ({"file": "garbage.csv"}, ("real[0]", "garbage.csv")),
    ({"file": "masks.tif", "frame": 3}, ("real[0]", "frame 3")),
    ({"file": "masks.tif", "importer": "cellprofiler"}, ("real[0]", "masks.tif")),
    ({"file": "colony.h5", "diameter_px": 8.0}, ("real[0]", "diameter_px = 8")),
    ({"file": "colony.h5", "frame": 5}, ("real[0]", "colony.h5")),
])
def test_real_files_checked_at_load(tmp_path, capsys, real, fragments):
    from sessile.io.trajectory import write_colony
    from sessile.study.tasks import import_real

    (tmp_path / "garbage.csv").write_text("a,b\n1,2\n")
    _mask_file(tmp_path / "masks.tif")
    write_colony(tmp_path / "colony.h5",
                 import_real({"file": "bundled:k12", "frame": 88, "importer": "auto", "diameter_px": None}))
    _refused(tmp_path, capsys, _study(tmp_path, {"real": [real]}), *fragments)


def test_mask_real_colony_is_imported_as_by_the_masks_importer(tmp_path):
    """A label-mask file is a [[real]] colony ('auto' picks the masks importer), imported as
    ``sessile.io.masks.import_masks`` imports it."""
    from sessile.io.masks import import_masks
    from sessile.study.tasks import import_real

    path = _mask_file(tmp_path / "masks.tif", n_frames=2)
    spec = load_study(_study(tmp_path, {"real": [{"file": "masks.tif", "frame": 0, "diameter_px": 5.0}]}))
    assert spec.real[0].resolved_label() == "masks_f0"
    got = import_real({"file": str(path), "frame": 0, "importer": "auto", "diameter_px": 5.0})
    want = import_masks(path, diameter_px=5.0).timelapse.colonies[0]
    assert got.n == want.n == 8
    np.testing.assert_array_equal(got.x, want.x)
    np.testing.assert_array_equal(got.length, want.length)
    # the rods are 14 px by 5 px: with d = 5 px, 14 / 5 = 2.8 d long about (Feret extent + 1 px)
    np.testing.assert_allclose(got.length, 14.0 / 5.0, atol=0.25)


# ----------------------------------------------------------------------------- --scheduler
@pytest.mark.parametrize("address, fragment", [
    ("tcp://[::1:8786", "Invalid IPv6 URL"),
    ("tcp://[fe80::1", "Invalid IPv6 URL"),
    ("tcp://::1:8786", "tcp://::1:8786"),
    ("tls://127.0.0.1:8786", "scheme 'tls'"),
    ("inproc://x", "scheme 'inproc'"),
    ("tcp://127.0.0.1", "needs a host and a port"),
    ("tcp://:8786", "needs a host and a port"),
    ("tcp://127.0.0.1:0", "port 0"),
    ("tcp://127.0.0.1:99999", "out of range"),
    ("tcp://h:80/path", "more than a host and a port"),
    ("tcp://bad_host:80", "neither an IP address nor a host name"),
    ("tcp://[1.2.3.4]:80", "tcp://[1.2.3.4]:80"),
    ("127.0.0.1:8786", "is not an address"),
    ("", "empty address"),
    ("tcp://127.0.0.1:9", "no dask scheduler answers"),
])
def test_bad_scheduler_refused_before_out(tmp_path, capsys, address, fragment):
    _refused(tmp_path, capsys, _study(tmp_path, {}), "--scheduler", fragment, extra=("--scheduler", address))


def test_good_scheduler_addresses_parse():
    from sessile.study.executor import check_scheduler

    assert check_scheduler("local") is None
    assert check_scheduler("tcp://[::1]:8786") == ("::1", 8786)
    assert check_scheduler(" tcp://node-7.cluster.example:8786 ") == ("node-7.cluster.example", 8786)
    assert check_scheduler("tcp://10.0.0.2:1") == ("10.0.0.2", 1)


# ----------------------------------------------------------------------------- hypothesis
_GEN = st.sampled_from([-1.0, 0.0, 0.5, 5.0, 5.5, 6.0, 7.0, MAX_GENERATION, 20.5, 5.3, 1e300])
_EDITS = {
    "ensemble": st.fixed_dictionaries({}, optional={
        "colonies": st.sampled_from([1, 2, 3, 0, 10_001]),
        "seed": st.sampled_from([0, 3, MAX_SEED - 2, MAX_SEED, MAX_SEED + 1, -1]),
        "until_generation": st.sampled_from([None, 5.0, 6.0, 7.0, 6.3, 1e-12, 0.0, 20.5]),
    }),
    "frames": st.fixed_dictionaries({}, optional={
        "generations": st.lists(_GEN, min_size=0, max_size=3),
        "nmi_generation": _GEN,
        "snapshots": st.lists(_GEN, min_size=1, max_size=2),
        "series_from": _GEN,
        "series_step": st.sampled_from([0.5, 1.0, 1e-12, 0.2, 0.0, -0.5, 1e300]),
    }),
    "sweep": st.fixed_dictionaries({}, optional={
        "repeats": st.sampled_from([1, 2, 0, 1001]),
        "resamples": st.sampled_from([0, 2, 1001]),
        "ct": st.sampled_from([[0.2, 0.96], [1.5], [], "0.1:0.9:0.4", "0:1:1e-12"]),
    }),
    "analysis": st.fixed_dictionaries({}, optional={
        "seed": st.sampled_from([0, MAX_SEED - 1, MAX_SEED]),
        "bulk_margin": st.sampled_from([None, 0.0, 2.0, 1e4, 5e4, 1e300, -1.0]),
        "contact_distance": st.sampled_from([1.2, 0.0, 2.0]),
    }),
    "model": st.fixed_dictionaries({}, optional={
        "walls": st.sampled_from([{}, {"kind": "channel", "width": 0.5}, {"kind": "channel", "width": 1.05},
                                  {"kind": "channel", "width": 6.0}, {"kind": "channel", "width": 6.0, "length": 40.0},
                                  {"kind": "well", "radius": 0.8}, {"kind": "well", "radius": 8.0},
                                  {"kind": "substrate"}, {"kind": "substrate", "top": 3.0},
                                  {"kind": "substrate", "top": 0.5}]),
        "run": st.sampled_from([{}, {"dimensions": 3}, {"backend": "cuda"}, {"backend": "auto"}, {"threads": 1000},
                                {"threads": 1}, {"seed": 1}, {"until_cells": 10}, {"frame_interval": 0.1},
                                {"dt": 0.05, "substeps": 1}, {"substeps": 5000}]),
        "physics": st.sampled_from([{}, {"drag": 2.0}, {"stiffness": 1e300}, {"dynamics": "overdamped"},
                                    {"drag": -1.0}]),
        "growth": st.sampled_from([{}, {"split_min": 0.8}, {"split_mean": 2.5}, {"split_min": 2.8, "split_max": 2.9,
                                                                                  "split_mean": 2.85}]),
        "seed": st.sampled_from([{}, {"kind": "one"}, {"kind": "file", "file": "missing.h5"}]),
    }),
    "real": st.lists(st.sampled_from([
        {"file": "bundled:k12", "frame": 88}, {"file": "bundled:k12", "frame": 89},
        {"file": "bundled:k12", "frame": 7}, {"file": "bundled:k12", "frame": 88, "diameter_px": 0.01},
        {"file": "bundled:k12", "frame": 89, "diameter_px": 7.0}, {"file": "nowhere.csv"},
        {"file": "bundled:k12", "frame": 88, "importer": "sessile"},
    ]), min_size=0, max_size=3),
}

# the optional sections: valid and refused values of each, and absent (no key)
_EDITS["temporal"] = st.fixed_dictionaries({}, optional={
    "omega": st.sampled_from([[0.0, 0.0075], [0.01], [], [-1.0], [0.0, 1e300]]),
    "ct": st.sampled_from([0.96, 0.5, 1.5, -0.1]),
    "mapping": st.sampled_from(["linear", "signum", "nope"]),
    "from_generation": _GEN,
    "until_generation": _GEN,
    "step": st.sampled_from([0.5, 1.0, 0.0, 0.3]),
    "threshold": st.sampled_from([0.3, 1.0, 0.0, 1.5]),
})
_EDITS["imaging"] = st.fixed_dictionaries({}, optional={
    "method": st.sampled_from(["classical", "omnipose", "watershed"]),
    "modality": st.sampled_from(["phase", "fluorescence", "xray"]),
    "pixel_size_um": st.sampled_from([0.065, 0.13, 0.5, 0.0, -1.0]),
    "oversample": st.sampled_from([1, 2, 0, 9]),
    "seed": st.sampled_from([0, MAX_SEED, -1]),
})


def _check_accepted(spec, tmp_path):
    """What the tasks will do with an accepted study, short of growing: the graph is built,
    each grow task's Config reads back from its JSON and builds its Simulation (the checks of
    Simulation.__init__), every real colony is imported, every analysis gets its AnalysisConfig."""
    from sessile.simulation import Simulation
    from sessile.study.graph import build_graph
    from sessile.study.tasks import analysis_config, import_real

    nodes = build_graph(spec)
    grows = [n for n in nodes.values() if n.kind == "grow"]
    assert len(grows) == spec.ensemble.colonies
    for node in grows[:2]:
        cfg = Config.from_json(node.make({})["config"])
        assert cfg.run.until_time > 0 and cfg.run.frame_interval > 0
        Simulation(cfg)
    for node in nodes.values():
        if node.kind == "real":
            params = node.make({})
            assert import_real(params).n >= 2
            analysis_config(params["common"], params["opts"])
    gens = spec.series_generations
    assert gens and all(0 <= g <= MAX_GENERATION for g in gens)
    assert all(0 <= g <= spec.until_generation for g in spec.frames.generations + spec.frames.snapshots)


@pytest.fixture(scope="module")
def warm():
    """Compile the 2D and 3D kernels once, outside the examples' deadline."""
    from sessile.simulation import Simulation

    Simulation(Config.model_validate({}))
    Simulation(Config.model_validate({"run": {"dimensions": 3}, "walls": {"kind": "substrate"}}))


@settings(max_examples=100, derandomize=True, deadline=timedelta(seconds=20), database=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(edit=st.fixed_dictionaries({}, optional=_EDITS))
def test_any_accepted_study_runs_and_any_refusal_is_one_line(tmp_path, capsys, warm, edit):
    path = _study(tmp_path, edit)
    try:
        spec = load_study(path)
    except InputError as exc:
        text = str(exc)
        assert "\n" not in text and "Traceback" not in text and len(text) < 1000, text
        out = tmp_path / "out"
        code, _, err = run_cli(capsys, "study", path, "--out", out, "--workers", "1", "-q")
        assert_one_line_error(code, err, text[:60])
        assert not out.exists()
        event("refused")
        return
    event("accepted")
    _check_accepted(spec, tmp_path)
