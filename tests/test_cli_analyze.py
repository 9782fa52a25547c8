"""`sessile analyze`: the --ct syntax, outputs on the shipped K-12 colony, and one-line errors."""
from __future__ import annotations

import subprocess
import sys

import h5py
import numpy as np
import pandas as pd
import pytest

from cli_helpers import assert_one_line_error, run_cli
from sessile.analysis.synthetic import planted_domains
from sessile.colony import Colony
from sessile.analysis.network.mappings import parse_ct
from sessile.commands.analyze import analyze_file, parse_mappings, resolve_config
from sessile.config import AnalysisConfig, ConfigError
from sessile.errors import InputError
from sessile.reporting.report import read_domains_h5
from sessile.io.trajectory import read_colony, write_colony


# --------------------------------------------------------------------------- --ct and --mapping
@pytest.mark.parametrize("text, expected", [
    ("0.96", [0.96]),
    ("0.8, 0.9,0.96", [0.8, 0.9, 0.96]),
    ("0.5:0.99:0.05", [0.5, 0.55, 0.6, 0.65, 0.7, 0.75, 0.8, 0.85, 0.9, 0.95]),
    ("0.5:1:0.25", [0.5, 0.75, 1.0]),
    ("0.7:0.9:0.1", [0.7, 0.8, 0.9]),
    ("0.3:0.3:0.1", [0.3]),
    ("0:0.2:0.1,0.96,0.1", [0.0, 0.1, 0.2, 0.96]),
])
def test_parse_ct_values_lists_and_inclusive_sweeps(text, expected):
    assert parse_ct(text) == expected


@pytest.mark.parametrize("text, fragment", [
    ("1.5", "1.5 (from '1.5') is outside [0, 1]"),
    ("-0.1", "outside [0, 1]"),
    ("0.5:1.2:0.1", "1.2 (from '0.5:1.2:0.1') is outside [0, 1]"),
    ("0.9:0.5:0.1", "stop 0.5 is below its start 0.9"),
    ("0.5:0.9:0", "step must be positive"),
    ("0.5:0.9", "a sweep is start:stop:step"),
    ("abc", "value 'abc' is not a number"),
    ("0.5,,0.6", "empty entry"),
    ("nan", "not a finite number"),
])
def test_parse_ct_rejects_bad_values(text, fragment):
    with pytest.raises(InputError, match="--ct: ") as info:
        parse_ct(text)
    assert fragment in str(info.value)


def test_parse_mappings_and_config_layers(tmp_path):
    assert parse_mappings("Linear, signum,linear") == ["linear", "signum"]
    with pytest.raises(InputError, match="--mapping: unknown mapping 'foo'; valid names: heaviside, linear"):
        parse_mappings("linear,foo")
    assert resolve_config().mappings == ["linear"] and resolve_config().ct == [0.96]
    path = tmp_path / "a.toml"
    path.write_text("[analysis]\nct = [0.7, 0.8]\nrepeats = 4\n")
    cfg = resolve_config(path, repeats=2, seed=None)
    assert cfg.ct == [0.7, 0.8] and cfg.repeats == 2 and cfg.seed == 0 and cfg.mappings == ["linear"]
    with pytest.raises(ConfigError, match="repeats"):
        resolve_config(repeats=0)


# --------------------------------------------------------------------------- runs
def test_analyze_k12_writes_long_form_domains_summary_and_figures(k12_h5, tmp_path, capsys):
    out = tmp_path / "res"
    code, stdout, err = run_cli(capsys, "analyze", k12_h5, "--mapping", "linear,heaviside", "--ct", "0.9,0.96",
                                "--repeats", "2", "--out", out, "--quiet", "--csv", "--pdf")
    assert code == 0, err
    assert stdout == ""
    n = read_colony(k12_h5).n
    domains = pd.read_csv(out / "domains.csv")
    assert len(domains) == n * 2 * 2 * 2
    assert set(domains["mapping"]) == {"linear", "heaviside"} and set(domains["ct"]) == {0.9, 0.96}
    summary = pd.read_csv(out / "summary.csv")
    assert len(summary) == 4 and (summary["N"] == n).all()
    assert 2.5 < summary["contact_number_mean"].iloc[0] < 4.5   # a real colony: about 3 contacts per cell
    for stem in ("colony_orientation", "colony_domains_linear_ct0.96", "consensus_heaviside_ct0.96", "g_r",
                 "c2_r", "s_r", "eta_r", "contact_angle", "summary_S_sigma", "summary_silhouette",
                 "summary_domain_size"):
        assert (out / "figures" / f"{stem}.png").is_file() and (out / "figures" / f"{stem}.pdf").is_file()
    # the written config reproduces the run
    again = tmp_path / "again"
    code, stdout, err = run_cli(capsys, "analyze", k12_h5, "--config", out / "config.toml", "--out", again)
    assert code == 0, err
    assert "2 mapping(s) x 2 c_t x 2 repeats" in stdout
    assert not (again / "domains.csv").exists() and not list((again / "figures").glob("*.pdf"))
    pd.testing.assert_frame_equal(read_domains_h5(again / "domains.h5"), domains, check_dtype=False)


def test_analyze_file_is_the_python_entry_point(tmp_path):
    colony, labels = planted_domains(n_side=2, patch_size=6.0, angle_noise=0.02, seed=0)
    write_colony(tmp_path / "c.h5", colony)
    res = analyze_file(tmp_path / "c.h5", tmp_path / "out", config=AnalysisConfig(ct=[0.9], repeats=2), quiet=True)
    assert set(res.summary["mapping"]) == {"heaviside", "signum", "linear"}
    assert (res.summary["n_domains_mean"] == 4).all()
    assert res.source["input"].endswith("c.h5") and (tmp_path / "out" / "summary.csv").is_file()


# --------------------------------------------------------------------------- bad input
@pytest.fixture
def nan_file(tmp_path):
    colony, _ = planted_domains(n_side=2, patch_size=4.0, seed=0)
    x = colony.x.copy()
    x[3, 0] = np.nan
    path = tmp_path / "nan.h5"
    write_colony(path, Colony(x=x, u=colony.u, length=colony.length))
    return path


def _bad_cases(k12_h5, tmp_path, nan_file):
    garbage = tmp_path / "garbage.h5"
    garbage.write_bytes(b"\x00not hdf5 at all" * 10)
    foreign = tmp_path / "foreign.h5"
    with h5py.File(foreign, "w") as f:
        f["data"] = np.arange(3)
    csv = tmp_path / "cells.csv"
    csv.write_text("x,y,length,angle\n0,0,3,0\n")
    bad_toml = tmp_path / "bad.toml"
    bad_toml.write_text('[analysis]\nmappings = ["linear", "bogus"]\n')
    bad_ct_toml = tmp_path / "bad_ct.toml"
    bad_ct_toml.write_text("[analysis]\nct = [0.5, 1.5]\n")
    a_file = tmp_path / "a_file"
    a_file.write_text("x")
    return [
        ([k12_h5, "--mapping", "linear,foo"], ["--mapping: unknown mapping 'foo'", "valid names"]),
        ([k12_h5, "--ct", "1.5"], ["--ct: threshold contact angle 1.5", "outside [0, 1]"]),
        ([k12_h5, "--ct", "0.5:1.1:0.1"], ["--ct:", "1.1", "outside [0, 1]"]),
        ([k12_h5, "--frame", "5"], ["frame 5 does not exist", "k12.h5"]),
        ([tmp_path / "missing.h5"], ["missing.h5: input file not found"]),
        ([garbage], ["garbage.h5", "not an HDF5 file"]),
        ([foreign], ["foreign.h5", "not a sessile trajectory"]),
        ([csv], ["cells.csv", "sessile import csv"]),
        ([nan_file], ["Colony.x: non-finite value at cell index 3"]),
        ([k12_h5, "--config", bad_toml], ["mapping: unknown mapping 'bogus'"]),
        ([k12_h5, "--config", bad_ct_toml], ["bad_ct.toml", "ct"]),
        ([k12_h5, "--config", tmp_path / "nope.toml"], ["nope.toml: config file not found"]),
        ([k12_h5, "--algorithm", "genlouvain"], ["--algorithm: expected leiden or louvain"]),
        ([k12_h5, "--repeats", "0"], ["repeats"]),
        ([k12_h5, "--contact-distance", "-1"], ["contact_distance"]),
    ], a_file


def test_bad_input_gives_one_line_and_exit_status_2(k12_h5, tmp_path, nan_file, capsys):
    cases, a_file = _bad_cases(k12_h5, tmp_path, nan_file)
    for args, fragments in cases:
        code, _, err = run_cli(capsys, "analyze", *args, "--out", tmp_path / "o", "--quiet")
        assert_one_line_error(code, err, *fragments)
    code, _, err = run_cli(capsys, "analyze", k12_h5, "--out", a_file, "--quiet")
    assert_one_line_error(code, err, "--out:", "is not a folder")


def test_console_script_exit_status_for_a_bad_ct(k12_h5, tmp_path):
    proc = subprocess.run([sys.executable, "-m", "sessile", "analyze", str(k12_h5), "--ct", "0.2:0.5:0.1,2",
                           "--out", str(tmp_path / "o")], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == ["sessile: error: --ct: threshold contact angle 2 (from '2') "
                                                "is outside [0, 1]"]
