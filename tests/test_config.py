"""Config presets: 'thesis' is the literal §2.3 model, 'default' the fitted one; precedence."""
import math
import subprocess
import sys

import pytest

from cli_helpers import assert_one_line_error, run_cli
from sessile.config import (PRESETS, THESIS_GROWTH, THESIS_PHYSICS, Config, ConfigError, dump_toml, load_config,
                            preset_config)


def test_thesis_preset_is_the_literal_section_2_3_model():
    cfg = preset_config("thesis")
    assert cfg.physics.drag == 0.04 and cfg.physics.stiffness == 2e6
    assert cfg.physics.damping_normal == 220.0 and cfg.physics.damping_tangential == 220.0
    assert cfg.physics.friction_cell == 0.1 and cfg.physics.friction_wall == 0.8
    g = cfg.growth
    assert (g.split_mean, g.split_std, g.split_min, g.split_max) == (4.0, 0.3, 3.0, 5.0)
    assert (g.fraction_min, g.fraction_max) == (0.45, 0.55) and g.rate == pytest.approx(2 * math.log(2))
    assert cfg.run.dt == 1e-3 and cfg.seed.length == 3.0
    assert Config.preset("thesis") == cfg


def test_default_preset_is_the_field_defaults():
    assert PRESETS["default"] == {}
    assert preset_config("default") == Config() == load_config()


def test_thesis_preset_covers_every_physics_and_growth_field():
    assert set(THESIS_PHYSICS) == set(Config.model_fields["physics"].annotation.model_fields)
    assert set(THESIS_GROWTH) == set(Config.model_fields["growth"].annotation.model_fields)


def test_file_and_overrides_go_over_the_preset(tmp_path):
    f = tmp_path / "c.toml"
    f.write_text("[physics]\ndrag = 2.5\n")
    cfg = load_config(f, {"growth": {"split_std": 0.2}}, preset="thesis")
    assert cfg.physics.drag == 2.5 and cfg.growth.split_std == 0.2 and cfg.growth.split_mean == 4.0


def test_a_file_may_name_its_preset_and_the_argument_wins(tmp_path):
    f = tmp_path / "c.toml"
    f.write_text('preset = "thesis"\n[run]\nseed = 4\n')
    assert load_config(f).physics.drag == 0.04 and load_config(f).run.seed == 4
    assert load_config(f, preset="default").physics.drag == Config().physics.drag


def test_unknown_presets_are_one_line_errors(tmp_path, capsys):
    with pytest.raises(ConfigError, match="unknown preset 'nope'"):
        load_config(preset="nope")
    f = tmp_path / "c.toml"
    f.write_text('preset = "nope"\n')
    with pytest.raises(ConfigError, match="c.toml: preset: unknown preset 'nope'"):
        load_config(f)
    code, _, err = run_cli(capsys, "config", "default", "--preset", "nope")
    assert_one_line_error(code, err, "unknown preset 'nope'")


def test_dump_of_a_preset_loads_back(tmp_path):
    for name in PRESETS:
        f = tmp_path / f"{name}.toml"
        f.write_text(dump_toml(preset_config(name)))
        assert load_config(f) == preset_config(name)
        # a dumped file is complete: the preset under it does not matter
        assert load_config(f, preset="thesis") == preset_config(name)


def test_config_default_cli_prints_the_preset(capsys):
    code, out, _ = run_cli(capsys, "config", "default", "--preset", "thesis")
    assert code == 0 and "drag = 0.04" in out and "split_mean = 4.0" in out
    code, out, _ = run_cli(capsys, "config", "default")
    assert code == 0 and f"drag = {Config().physics.drag!r}" in out


def test_simulate_preset_flag_reaches_the_run(tmp_path):
    import json

    from sessile.io.trajectory import Trajectory

    out = tmp_path / "t.h5"
    r = subprocess.run([sys.executable, "-m", "sessile", "simulate", "--preset", "thesis", "--until-cells", "8",
                        "--out", str(out), "--quiet"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    with Trajectory(out) as traj:
        stored = json.loads(traj.config_json)
    assert stored["physics"]["drag"] == 0.04 and stored["growth"]["split_max"] == 5.0
