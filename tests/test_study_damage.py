"""A damaged study folder is never trusted and never a dead end.

``--redraw`` over a damaged table, consensus archive, timings file, products record or
colony file refuses with one line naming the file (exit 2) and leaves claims.csv, the
figures and the report as they were; a rerun checks every reused task result and product
by size and hash and rebuilds what is damaged or missing, to the same tables and claims;
``--redraw`` takes the study's lock and writes claims.csv byte for byte as the run did; a
run prints its workers' notes once, with the ``sessile:`` prefix, and no bare warnings.

One small study (one colony to generation 5, the bundled real colony's two frames) is run
once per module and copied for each damage case.
"""
from __future__ import annotations

import hashlib
import json
import logging
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

from cli_helpers import assert_one_line_error, run_cli
from sessile.study import Study
from sessile.study.store import Store
from sessile.study.tables import COLUMNS, TABLES, EXTRA_TABLES, read_table, write_tables

# bulk_margin 20 d exceeds the radius of the simulated colony (about 13 d at generation 5),
# so its g(r) and C2(r) have no bulk cells: the note every such frame logs must appear once
STUDY = """
[model]
preset = "thesis"
[model.physics]
drag = 2.0
[ensemble]
colonies = 1
seed = 3
until_generation = 5.0
[frames]
generations = [5.0]
nmi_generation = 5.0
snapshots = [5.0]
series_from = 4.5
series_step = 0.5
[sweep]
mappings = ["linear"]
ct = [0.2, 0.96]
repeats = 2
resamples = 0
resample_ct = []
consensus_ct = 0.2
[series]
mappings = ["linear"]
ct = [0.96]
repeats = 1
[analysis]
bulk_margin = 20.0
"""


def _blake(path: Path) -> dict:
    data = path.read_bytes()
    return {"size": len(data), "blake2b": hashlib.blake2b(data, digest_size=16).hexdigest()}


def _kept(folder: Path) -> dict:
    """Bytes of what a refused --redraw must leave alone."""
    files = [folder / "claims.csv", folder / "report.html", *sorted((folder / "figures").iterdir())]
    return {p.relative_to(folder).as_posix(): p.read_bytes() for p in files}


def _tables(folder: Path) -> dict:
    return {p.name: p.read_bytes() for p in sorted((folder / "tables").iterdir())}


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    """(folder, stderr) of the study run once by the command line, as a user runs it."""
    tmp = tmp_path_factory.mktemp("damage")
    (tmp / "study.toml").write_text(STUDY)
    out = tmp / "out"
    res = subprocess.run([sys.executable, "-m", "sessile", "study", str(tmp / "study.toml"), "--out", str(out),
                          "--workers", "2", "--no-pdf", "-q"], capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr
    return out, res.stderr


@pytest.fixture
def copy(finished, tmp_path):
    folder = tmp_path / "study"
    shutil.copytree(finished[0], folder)
    return folder


# ------------------------------------------------------------------ warnings
def test_run_prints_each_note_once_with_the_prefix_and_no_bare_warnings(finished):
    _, err = finished
    lines = [line for line in err.splitlines() if line.strip()]
    assert lines, "the study should have noted that its small colony has no bulk cells"
    for line in lines:
        assert line.startswith("sessile: "), err
        assert not re.search(r"\.py:\d+: \w*Warning", line), err
    g = [line for line in lines if "g(r): no cell lies more than 20 d inside the colony edge" in line]
    assert len(g) == 1 and g[0].startswith("sessile: WARNING: g(r): "), err
    assert sum("C2(r): no cell lies more than" in line for line in lines) == 1, err
    assert len(lines) == len(set(lines)), err


# ------------------------------------------------------------------ what a run writes
def test_task_records_and_products_list_each_file_size_and_hash(finished):
    out, _ = finished
    records = sorted((out / "tasks").glob("*/*.json"))
    # grow, two series frames, one sweep, two real colonies, and one match: both real colonies
    # are closest in N to the colony's last frame
    assert len(records) == 7
    for path in records:
        record = json.loads(path.read_text())
        want = {".h5"} if path.parent.name == "grow" else {".pkl"} if path.parent.name == "analyse" else {".h5", ".pkl"}
        assert set(record["payloads"]) == want, path
        for suffix, stamp in record["payloads"].items():
            assert stamp == _blake(path.with_suffix(suffix)), (path, suffix)
    marker = json.loads((out / "products.json").read_text())
    assert marker["pdf"] is False
    expected = {f"tables/{n}.csv" for n in TABLES + EXTRA_TABLES} | {"tables/consensus.npz", "timings.json",
                                                                      "claims.csv", "report.html"}
    expected |= {f"figures/{p.name}" for p in (out / "figures").iterdir()}
    assert set(marker["files"]) == expected
    for rel, stamp in marker["files"].items():
        assert stamp == _blake(out / rel), rel


def test_every_table_holds_its_documented_columns_and_no_bare_header(finished):
    out, _ = finished
    for name in TABLES + EXTRA_TABLES:
        path = out / "tables" / f"{name}.csv"
        text = path.read_text()
        if text == "\n":
            continue  # a table without rows
        header = text.splitlines()[0].split(",")
        assert set(COLUMNS[name]) <= set(header), (name, set(COLUMNS[name]) - set(header))
        assert len(text.splitlines()) > 1, name


def test_a_table_without_rows_is_written_as_an_empty_line_and_read_back_empty(tmp_path):
    empty = pd.DataFrame({"real": pd.Series([], dtype=str), "N": pd.Series([], dtype=int)})
    write_tables(tmp_path, {"reals": empty}, {})
    assert (tmp_path / "tables" / "reals.csv").read_bytes() == b"\n"
    got = read_table(tmp_path / "tables" / "reals.csv", "reals")
    assert got.empty and list(got.columns) == []


def test_tables_read_back_every_float_exactly(tmp_path):
    import numpy as np

    rng = np.random.default_rng(5)
    values = rng.normal(size=2000) * 10.0 ** rng.integers(-200, 200, 2000)
    values[:3] = [0.1 + 0.2, 1 / 3, 2.0 / np.pi]
    growth = pd.DataFrame({"colony": 0, "t": values, "generation": values / 7, "N": np.arange(2000)})
    write_tables(tmp_path, {"growth": growth}, {})
    got = read_table(tmp_path / "tables" / "growth.csv", "growth")
    assert (got["t"].to_numpy() == values).all() and (got["generation"].to_numpy() == values / 7).all()


# ------------------------------------------------------------------ --redraw refuses
def _cut(path: Path, keep: float = 0.5) -> None:
    data = path.read_bytes()
    n = int(len(data) * keep)
    if data[n - 1:n] == b"\n":  # cut inside a line
        n -= 1
    path.write_bytes(data[:n])


def _header_only(path: Path) -> None:
    path.write_text(path.read_text().splitlines()[0] + "\n")


def _rename_column(path: Path, old: str, new: str) -> None:
    head, rest = path.read_text().split("\n", 1)
    cols = head.split(",")
    assert old in cols
    path.write_text(",".join(new if c == old else c for c in cols) + "\n" + rest)


def _undecodable(path: Path) -> None:
    data = bytearray(path.read_bytes())
    data[len(data) // 2: len(data) // 2 + 4] = b"\xff\xfe\xfa\xfb"
    path.write_bytes(bytes(data))


DAMAGE = {
    "missing table": ("tables/partitions.csv", lambda p: p.unlink(), "missing"),
    "truncated table": ("tables/frames.csv", _cut, "truncated"),
    "empty table file": ("tables/growth.csv", lambda p: p.write_bytes(b""), "empty"),
    "header-only table": ("tables/repeats.csv", _header_only, "a header without rows"),
    "wrong columns": ("tables/profiles.csv", lambda p: _rename_column(p, "generation", "gen"), "lacks the column"),
    "undecodable table": ("tables/nmi.csv", _undecodable, "not UTF-8"),
    "corrupt consensus.npz": ("tables/consensus.npz", _cut, "not a readable .npz"),
    "corrupt timings.json": ("timings.json", lambda p: p.write_text('{"wall": 1.0,'), "not readable JSON"),
}


@pytest.mark.parametrize("hashes", ["listed", "rehashed"])
@pytest.mark.parametrize("case", list(DAMAGE))
def test_redraw_over_a_damaged_file_names_it_and_keeps_the_products(copy, capsys, case, hashes):
    """"listed": products.json still lists the good file's hash, so the hash check finds the
    damage; "rehashed": products.json is made to list the damaged file, so only the check of
    its content can."""
    rel, damage, reason = DAMAGE[case]
    kept = _kept(copy)
    damage(copy / rel)
    if hashes == "rehashed":
        marker = json.loads((copy / "products.json").read_text())
        if (copy / rel).exists():
            marker["files"][rel] = _blake(copy / rel)
        else:
            del marker["files"][rel]
        (copy / "products.json").write_text(json.dumps(marker))
    code, _, err = run_cli(capsys, "study", copy, "--redraw", "--no-pdf")
    fragments = [str(copy / rel)] + ([reason] if hashes == "rehashed" or reason == "missing" else [])
    assert_one_line_error(code, err, *fragments)
    assert _kept(copy) == kept


def _edit_products(copy: Path, edit) -> None:
    path = copy / "products.json"
    marker = json.loads(path.read_text())
    edit(marker)
    path.write_text(json.dumps(marker))


@pytest.mark.parametrize("case", ["garbage", "wrong shape", "missing", "another study", "another table hash",
                                  "damaged trajectory", "damaged real colony"])
def test_redraw_over_a_products_record_or_colony_that_no_longer_matches(copy, capsys, case):
    kept = _kept(copy)
    named = copy / "products.json"
    if case == "garbage":
        named.write_bytes(b"\x00\x01 not json")
    elif case == "wrong shape":
        named.write_text("[1, 2, 3]")
    elif case == "missing":
        named.unlink()
    elif case == "another study":
        # the study file edited after the run: its tables are not those of this study
        path = copy / "study.toml"
        path.write_text(path.read_text().replace("repeats = 2", "repeats = 3", 1))
    elif case == "another table hash":
        _edit_products(copy, lambda m: m["files"]["tables/growth.csv"].update(blake2b="0" * 32))
        named = copy / "tables" / "growth.csv"
    else:
        kind = "grow" if case == "damaged trajectory" else "real"
        named = sorted((copy / "tasks" / kind).glob("*.h5"))[0]
        _cut(named, 0.9)
    code, _, err = run_cli(capsys, "study", copy, "--redraw", "--no-pdf")
    assert_one_line_error(code, err, str(named))
    assert _kept(copy) == kept


def test_redraw_takes_the_study_lock(copy, capsys):
    kept = _kept(copy)
    with Store(copy).lock():
        code, _, err = run_cli(capsys, "study", copy, "--redraw", "--no-pdf")
    assert_one_line_error(code, err, "another sessile study is running in this folder")
    assert _kept(copy) == kept


# ------------------------------------------------------------------ --redraw succeeds
def test_redraw_writes_claims_exactly_as_the_run_and_keeps_the_products_current(finished, copy, capsys):
    out, _ = finished
    (copy / "claims.csv").write_text("damaged\n")           # a product, not an input: redrawn
    (copy / "figures" / "fig5_02_growth_synchrony.png").unlink()
    code, stdout, err = run_cli(capsys, "study", copy, "--redraw", "--no-pdf")
    assert code == 0, err
    assert (copy / "claims.csv").read_bytes() == (out / "claims.csv").read_bytes()
    assert (copy / "figures" / "fig5_02_growth_synchrony.png").is_file()
    assert _tables(copy) == _tables(out)
    # products.json now lists the redrawn files, so a rerun reuses every product
    study = Study.from_toml(copy / "study.toml")
    again = study.run(copy, workers=1, progress=False, pdf=False)
    assert again.ok and again.computed == [] and again.products_cached
    pd.testing.assert_frame_equal(study.results["claims"], pd.read_csv(out / "claims.csv"))


# ------------------------------------------------------------------ a rerun rebuilds
def test_rerun_recomputes_damaged_tasks_and_products_to_the_same_result(finished, copy, caplog):
    out, _ = finished
    damaged = {}
    grow = sorted((copy / "tasks" / "grow").glob("*.h5"))[0]
    _cut(grow, 0.8)                                                    # a truncated trajectory
    damaged[grow.stem] = "grow"
    pkl = sorted((copy / "tasks" / "analyse").glob("*.pkl"))[0]
    pkl.unlink()                                                       # a deleted analysis
    damaged[pkl.stem] = "analyse"
    rec = sorted((copy / "tasks" / "real").glob("*.json"))[0]
    rec.write_text('{"kind": "real"')                                  # a task record cut short
    damaged[rec.stem] = "real"
    (copy / "tables" / "partitions.csv").unlink()                      # a deleted table
    _cut(copy / "tables" / "frames.csv")                               # a truncated table
    (copy / "figures" / "fig5_06_radial_distribution.png").unlink()    # a deleted figure
    with caplog.at_level(logging.WARNING, logger="sessile"):
        run = Study.from_toml(copy / "study.toml").run(copy, workers=1, progress=False, pdf=False)
    assert run.ok, run.failed
    assert {run.keys[name] for name in run.computed} == set(damaged)
    assert not run.products_cached
    text = caplog.text
    for path in (grow, pkl, rec):
        assert str(path) in text, text
    assert "frames.csv" in text or "partitions.csv" in text
    # the same tables and claims as the undamaged run, byte for byte
    assert _tables(copy) == _tables(out)
    assert (copy / "claims.csv").read_bytes() == (out / "claims.csv").read_bytes()
    assert (copy / "figures" / "fig5_06_radial_distribution.png").is_file()
    # and every record and product is intact again
    store = Store(copy)
    for key, kind in damaged.items():
        assert store.verify(kind, key) is None
    marker = json.loads((copy / "products.json").read_text())
    assert all(stamp == _blake(copy / rel) for rel, stamp in marker["files"].items())


# ------------------------------------------------------------------ the store's check
def _record(store: Store, kind: str, key: str, payloads: dict, *, legacy: bool = False) -> None:
    for suffix, data in payloads.items():
        store.payload_path(kind, key, suffix).parent.mkdir(parents=True, exist_ok=True)
        store.payload_path(kind, key, suffix).write_bytes(data)
    store.write_record(kind, key, {"kind": kind, "key": key})
    if legacy:  # as written before records listed their payloads
        path = store.record_path(kind, key)
        record = json.loads(path.read_text())
        del record["payloads"]
        path.write_text(json.dumps(record))


def test_store_verify_finds_each_kind_of_damage(tmp_path, caplog):
    import pickle

    store = Store(tmp_path)
    good = pickle.dumps({"tables": {}})
    _record(store, "analyse", "a" * 20, {".pkl": good})
    assert store.verify("analyse", "a" * 20) is None and store.done("analyse", "a" * 20)
    # same size, other content
    store.payload_path("analyse", "a" * 20, ".pkl").write_bytes(bytes(reversed(good)))
    assert "its content changed" in store.verify("analyse", "a" * 20)
    with caplog.at_level(logging.WARNING, logger="sessile"):
        assert not store.done("analyse", "a" * 20)
    assert "computing it again" in caplog.text
    store.payload_path("analyse", "a" * 20, ".pkl").unlink()
    assert store.verify("analyse", "a" * 20).endswith("missing since its task wrote it")
    # a record of another key, and one that is not JSON
    _record(store, "analyse", "b" * 20, {".pkl": good})
    text = store.record_path("analyse", "b" * 20).read_text().replace("b" * 20, "c" * 20)
    store.record_path("analyse", "b" * 20).write_text(text)
    assert "not the record of task" in store.verify("analyse", "b" * 20)
    store.record_path("analyse", "b" * 20).write_bytes(b"\xff{")
    assert "not a readable task record" in store.verify("analyse", "b" * 20)
    # a record without payload hashes: its payloads must load
    _record(store, "analyse", "d" * 20, {".pkl": good}, legacy=True)
    assert store.verify("analyse", "d" * 20) is None
    store.payload_path("analyse", "d" * 20, ".pkl").write_bytes(good[: len(good) // 2])
    assert "cannot be loaded" in store.verify("analyse", "d" * 20)
    # a record that lists none of the payloads its kind writes
    _record(store, "real", "e" * 20, {".pkl": good})
    assert "wrong payload files" in store.verify("real", "e" * 20)
