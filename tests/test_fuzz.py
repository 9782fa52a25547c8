"""Property-based tests (hypothesis) of the CSV importer, the config loader and the trajectory
reader: every input either works or fails with a SessileError (exit status 2 on the command
line), never anything else, and a valid input round-trips.

CI runs a bounded, derandomised profile. ``pytest -m fuzz`` runs the long one (minutes)."""
from __future__ import annotations

import json
import os
import shutil
import tempfile
from pathlib import Path

import h5py
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from sessile.checks import load_config_checked
from sessile.commands.info import check_trajectory
from sessile.config import ConfigError
from sessile.errors import SessileError
from sessile.io.experimental import read_csv_colony
from sessile.io.export import write_csv
from sessile.io.trajectory import Trajectory, TrajectoryWriter

from io_helpers import assert_colony_equal, synthetic_colony

QUICK = settings(derandomize=True, max_examples=40, deadline=None,
                 suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
LONG = settings(derandomize=False, max_examples=3000, deadline=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])

@pytest.fixture(autouse=True)
def _fuzz_only_when_asked(request):
    """The long profile runs only with ``-m fuzz``."""
    if request.node.get_closest_marker("fuzz") and "fuzz" not in (request.config.getoption("markexpr") or ""):
        pytest.skip("long fuzz profile: run with -m fuzz")


_cells = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-10**20, 10**20),
                   st.text(max_size=6), st.just(""))
_columns = st.lists(st.sampled_from(["x", "y", "z", "length", "angle", "ux", "uy", "uz", "id", "parent_id",
                                     "frame", "t", "n_cells", "other"]), min_size=1, max_size=9, unique=True)


@st.composite
def csv_tables(draw):
    cols = draw(_columns)
    rows = draw(st.lists(st.lists(_cells, min_size=len(cols), max_size=len(cols)), max_size=6))
    text = ",".join(cols) + "\n" + "".join(",".join(str(v) for v in r) + "\n" for r in rows)
    if draw(st.booleans()):
        text = text[: draw(st.integers(0, len(text)))]
    return text


def _check_csv(text):
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "c.csv"
        path.write_text(text)
        try:
            colony = read_csv_colony(path)
        except SessileError:
            return
        assert np.all(np.isfinite(colony.x)) and np.all(colony.length > 0)


@QUICK
@given(csv_tables())
def test_csv_importer_works_or_fails_with_sessile_error(text):
    _check_csv(text)


@QUICK
@given(st.integers(1, 8), st.integers(0, 2**31), st.sampled_from([2, 3]))
def test_csv_export_round_trips(n, seed, dim):
    col = synthetic_colony(n, dim=dim, seed=seed, t=0.5)
    col.u[:] = col.u / np.linalg.norm(col.u, axis=1)[:, None]
    with tempfile.TemporaryDirectory() as tmp:
        path = write_csv([(3, col)], Path(tmp) / "c.csv")
        back = read_csv_colony(path)
    np.testing.assert_array_equal(back.x, col.x)
    np.testing.assert_array_equal(back.length, col.length)
    np.testing.assert_array_equal(back.id, col.id)
    np.testing.assert_allclose(back.u, col.u, rtol=0, atol=1e-15)


_toml_values = st.one_of(st.booleans(), st.integers(-10**30, 10**30), st.floats(), st.text(max_size=5),
                         st.lists(st.integers(-3, 3), max_size=3))
_keys = {"physics": ["stiffness", "density", "drag", "diameter", "bogus"],
         "growth": ["rate", "split_mean", "split_min", "split_max", "fraction_min"],
         "run": ["dt", "substeps", "seed", "until_cells", "threads"],
         "analysis": ["ct", "mappings", "repeats"], "seed": ["kind", "length", "file"]}


@st.composite
def toml_texts(draw):
    lines = []
    for section in draw(st.lists(st.sampled_from(sorted(_keys)), max_size=3, unique=True)):
        lines.append(f"[{section}]")
        for key in draw(st.lists(st.sampled_from(_keys[section]), max_size=3, unique=True)):
            value = draw(_toml_values)
            lines.append(f"{key} = {json.dumps(value) if not isinstance(value, float) or np.isfinite(value) else 'nan'}")
    text = "\n".join(lines) + "\n"
    if draw(st.integers(0, 5)) == 0:
        text = draw(st.binary(max_size=40)).decode("latin-1")
    return text


@QUICK
@given(toml_texts())
def test_config_loader_works_or_fails_with_one_line(text):
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "c.toml"
        path.write_text(text, encoding="latin-1")
        try:
            load_config_checked(path)
        except (ConfigError, SessileError) as exc:
            assert "\n" not in str(exc)


@pytest.fixture(scope="module")
def good_trajectory(tmp_path_factory):
    path = tmp_path_factory.mktemp("fuzz") / "good.h5"
    cols = [synthetic_colony(5 + k, seed=k, t=0.5 * k, step=k) for k in range(3)]
    with TrajectoryWriter(path, config_json='{"run": {"dt": 0.001}}', dim=2) as w:
        for c in cols:
            w.add_lineage(c.id, c.parent, c.birth_time)
            w.append_frame(c, state={"k": c.step})
    return path, cols


def _read_all(path):
    with Trajectory(path) as traj:
        for k in range(len(traj)):
            traj.frame(k)
            traj.state(k)
        traj.lineage()
        traj.config  # noqa: B018


def test_valid_trajectory_round_trips(good_trajectory):
    path, cols = good_trajectory
    with Trajectory(path) as traj:
        for k, c in enumerate(cols):
            assert_colony_equal(traj.frame(k), c)


_damage = st.one_of(
    st.tuples(st.just("flip"), st.floats(0, 1), st.integers(1, 255)),
    st.tuples(st.just("truncate"), st.floats(0, 1), st.just(0)),
    st.tuples(st.just("delete"), st.sampled_from(["cells/x", "cells/id", "lineage/id", "lineage", "frames/n",
                                                   "state/json", "extra", "frames/committed"]), st.just(0)),
    st.tuples(st.just("attr"), st.sampled_from(["config_json", "dim", "format", "sessile_version"]),
              st.sampled_from(["delete", "garbage"])),
    st.tuples(st.just("state"), st.just(0), st.just(0)),
    st.tuples(st.just("count"), st.integers(-5, 10**6), st.just(0)),
)


def _damaged_copy(src, tmp, damage):
    kind, where, value = damage
    path = Path(tmp) / "bad.h5"
    shutil.copy(src, path)
    if kind in ("flip", "truncate"):
        size = os.path.getsize(path)
        pos = min(int(where * size), size - 1)
        if kind == "flip":
            with open(path, "r+b") as fh:
                fh.seek(pos)
                b = fh.read(1)[0]
                fh.seek(pos)
                fh.write(bytes([b ^ value]))
        else:
            os.truncate(path, pos)
        return path
    with h5py.File(path, "r+") as f:
        if kind == "delete":
            del f[where]
        elif kind == "attr":
            if value == "delete":
                del f.attrs[where]
            else:
                f.attrs[where] = "\udcff{not json" if where == "config_json" else "garbage"
        elif kind == "state":
            f["state/json"][:4] = np.frombuffer(b"\xff\xfe\xfd\xfc", dtype=np.uint8)
        elif kind == "count":
            f["frames/committed"][0] = where
    return path


def _check_damaged(src, damage):
    with tempfile.TemporaryDirectory() as tmp:
        try:
            path = _damaged_copy(src, tmp, damage)
        except (OSError, KeyError, ValueError, UnicodeEncodeError):
            return  # h5py could not apply this damage
        try:
            _read_all(path)
        except SessileError as exc:
            assert "\n" not in str(exc)
        try:  # `sessile info --check`: a report (JSON-able) or one line, never anything else
            report = check_trajectory(path)
            json.dumps(report)
            assert report["ok"] == (len(report["recoverable"]) == report["n_frames"] and report["lineage"]["ok"])
        except SessileError as exc:
            assert "\n" not in str(exc)


@QUICK
@given(_damage)
def test_damaged_trajectory_reads_or_fails_with_sessile_error(good_trajectory, damage):
    _check_damaged(good_trajectory[0], damage)


@pytest.mark.fuzz
@LONG
@given(_damage)
def test_fuzz_long_damaged_trajectory(good_trajectory, damage):
    _check_damaged(good_trajectory[0], damage)


@pytest.mark.fuzz
@LONG
@given(csv_tables())
def test_fuzz_long_csv_importer(text):
    _check_csv(text)
