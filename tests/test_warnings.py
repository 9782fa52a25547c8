"""A successful run prints no bare Python warnings (numpy's, matplotlib's: lines such as
``/path/x.py:12: RuntimeWarning: ...`` with the source line below); what it has to say goes
through the ``sessile`` logger, one line each with the ``sessile:`` prefix, and a note about
the input (g(r) and C2(r) of a colony without bulk) once per command.

The commands run as the user runs them, in a subprocess with Python's default warning
filters (pytest's own capture would hide what the terminal shows), on tiny inputs.
"""
from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

#: A Python warning as the warnings module prints it.
BARE = re.compile(r"\.py:\d+: \w*Warning")
#: The no-bulk notes of g(r) and C2(r).
GR_NOTE = re.compile(r"^sessile: WARNING: g\(r\): no cell lies more than [\d.e+]+ d inside the colony edge "
                     r"\(R = [\d.e+]+ d\)$")
C2_NOTE = re.compile(r"^sessile: WARNING: C2\(r\): no cell lies more than [\d.e+]+ d inside the colony edge$")


#: The one line a process logs while it compiles a kernel family the first time (a cold cache).
COMPILING = re.compile(r"^sessile: WARNING: compiling .+ \(first run only\)\.\.\.$")


def _sessile(*args, cwd: Path) -> str:
    """Run ``sessile args``; assert success, no bare warning, and that every stderr line is
    a ``sessile:`` line; returns stderr."""
    res = subprocess.run([sys.executable, "-m", "sessile", *map(str, args)], cwd=cwd, capture_output=True,
                         text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    assert not BARE.search(res.stderr), res.stderr
    assert all(line.startswith("sessile: ") for line in res.stderr.splitlines()), res.stderr
    return res.stderr


def _notes(err: str, pattern: re.Pattern) -> int:
    return sum(bool(pattern.match(line)) for line in err.splitlines())


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """A 30-cell run of the default model, a frame every 0.5 (about 20 frames)."""
    folder = tmp_path_factory.mktemp("warnings")
    err = _sessile("simulate", "--out", "run.h5", "--until-cells", "30", "--frame-interval", "0.5", "--seed", "1",
                   "-q", cwd=folder)
    assert all(COMPILING.match(line) for line in err.splitlines()), err
    return folder, folder / "run.h5"


@pytest.mark.parametrize("extra", [[], ["--workers", "2", "--mapping", "linear,heaviside,signum",
                                        "--ct", "0.5,0.9", "--repeats", "2", "--resamples", "2", "--pdf", "--csv"]],
                         ids=["defaults", "sweep-in-a-pool"])
def test_analyze_of_a_colony_without_bulk_notes_g_r_once(tmp_path, planted_colony_file, extra):
    """A 2 x 2 planted colony (92 cells) has no cell 2 <l_split> inside its edge: g(r) and
    C2(r) each say so once, through the logger."""
    err = _sessile("analyze", planted_colony_file, "--out", tmp_path / "a", "-q", *extra, cwd=tmp_path)
    assert _notes(err, GR_NOTE) == 1 and _notes(err, C2_NOTE) == 1, err
    assert len([line for line in err.splitlines() if not COMPILING.match(line)]) == 2, err


def test_analyze_of_the_k12_import(tmp_path, k12_h5):
    _sessile("analyze", k12_h5, "--out", tmp_path / "a", "-q", cwd=tmp_path)


def test_analyze_temporal(run, tmp_path):
    _, h5 = run
    _sessile("analyze", h5, "--out", tmp_path / "t", "--temporal", "--omega", "0,0.01", "-q", cwd=tmp_path)


def test_render_and_movie(run, tmp_path):
    _, h5 = run
    _sessile("render", h5, "--out", tmp_path / "c.png", "--movie", tmp_path / "c.gif", "--every", "4",
             cwd=tmp_path)
    _sessile("render", h5, "--out", tmp_path / "first.png", "--frame", "0", cwd=tmp_path)  # one cell


def test_synth_segment_import_masks(run, tmp_path):
    _, h5 = run
    _sessile("synth", h5, "--out", tmp_path / "syn", cwd=tmp_path)
    _sessile("segment", tmp_path / "syn" / "image.tif", "--out", tmp_path / "seg.tif", cwd=tmp_path)
    _sessile("import", "masks", tmp_path / "seg.tif", "--out", tmp_path / "m.h5", cwd=tmp_path)
    _sessile("import", "masks", tmp_path / "syn" / "masks.tif", "--out", tmp_path / "truth.h5", cwd=tmp_path)


def test_roundtrip_of_a_small_frame_notes_g_r_once(run, tmp_path):
    """The round trip analyses three colonies (the truth, its masks, the segmented one), none
    with bulk at frame 2: each note is shown once."""
    _, h5 = run
    err = _sessile("roundtrip", h5, "--out", tmp_path / "rt", "--frame", "2", cwd=tmp_path)
    assert _notes(err, GR_NOTE) == 1 and _notes(err, C2_NOTE) == 1, err


@pytest.mark.slow
def test_calibrate_with_a_tiny_budget(tmp_path, planted_colony_file):
    _sessile("calibrate", planted_colony_file, "--fit", "drag", "--out", tmp_path / "cal", "--budget", "4",
             "--seeds", "2", "--workers", "2", "--preset", "thesis", cwd=tmp_path)
