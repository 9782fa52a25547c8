"""3D runs end to end: config -> simulate -> trajectory -> resume, crash safety, the
refusals, and the downstream commands on a 3D trajectory. Tiny colonies (<= 40 cells)."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from sessile.colony import Colony
from sessile.config import load_config
from sessile.io.trajectory import Trajectory, write_colony
from sessile.simulation import Simulation

from cli_helpers import assert_one_line_error, run_cli

BASE = '[run]\ndimensions = 3\nseed = 3\nthreads = 1\nframe_interval = 0.1\n[walls]\nkind = "substrate"\n'


def _config(tmp_path, text=BASE, name="c3.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def _frame_arrays(path, k=-1) -> dict:
    with Trajectory(path) as traj:
        col = traj.frame(k)
        out = {f: getattr(col, f) for f in ("x", "u", "length", "v", "omega", "id", "parent", "l_split")}
        out.update({f"extra_{n}": traj.extra(k, n) for n in traj.extra_names})
        out["state"] = traj.state(k)
        out["t"], out["step"] = col.t, col.step
    return out


def test_3d_simulate_writes_3d_frames_and_resumes_bit_exact(tmp_path, capsys):
    cfg = _config(tmp_path, BASE + "top = 4.0\n")
    straight, split = tmp_path / "straight.h5", tmp_path / "split.h5"
    code, out, err = run_cli(capsys, "simulate", cfg, "-o", straight, "--steps", "900", "-q")
    assert code == 0, err
    assert "first layer" in out or "first extrusion" in out
    code, _, err = run_cli(capsys, "simulate", cfg, "-o", split, "--steps", "400", "-q")
    assert code == 0, err
    code, _, err = run_cli(capsys, "simulate", "--resume", split, "--steps", "500", "-q")
    assert code == 0, err
    with Trajectory(straight) as traj:
        assert traj.dim == 3 and traj.format_version == 3
        assert set(traj.extra_names) == {"force", "torque", "q", "pressure"}  # the default's growth law
        col = traj.frame(-1)
        assert col.x.shape == (col.n, 3) and col.omega.shape == (col.n, 3) and col.n > 2
        q = traj.extra(-1, "q")
        assert q.shape == (col.n, 4) and np.allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-12)
        assert traj.extra(-1, "force").shape == (col.n, 3) and traj.extra(-1, "torque").shape == (col.n, 3)
        # cells lie on the substrate, below the top, and the axis is R(q) e_z
        assert np.all(col.x[:, 2] > 0.4) and np.all(col.x[:, 2] < 3.6)
        q0, q1, q2, q3 = q.T
        axis = np.column_stack([2 * (q1 * q3 + q0 * q2), 2 * (q2 * q3 - q0 * q1), 1 - 2 * (q1 ** 2 + q2 ** 2)])
        assert np.allclose(axis, col.u, atol=1e-12)
        first = traj.frame(0)
        # seeds flat at the resting height d/2 - (m g / 2 k_n)^(2/3)
        cfg_obj = load_config(cfg)
        m = np.pi / 4 * (3.0 - 1.0) + np.pi / 6  # bodies.mass of l = 3, d = 1, rho = 1
        assert np.allclose(first.x[:, 2], 0.5 - (m / (2 * cfg_obj.physics.stiffness)) ** (2 / 3), rtol=0, atol=1e-12)
        assert np.all(np.abs(first.u[:, 2]) < 1e-15)  # flat (u = R(q) e_z, rounded)
    a, b = _frame_arrays(straight), _frame_arrays(split)
    assert a["step"] == b["step"] == 900
    for key, value in a.items():
        if isinstance(value, np.ndarray):
            assert np.array_equal(value, b[key]), key
    assert a["state"] == b["state"]
    code, out, _ = run_cli(capsys, "info", split)
    assert code == 0 and "3D" in out and "first extrusion" in out
    code, out, _ = run_cli(capsys, "info", "--check", split)
    assert code == 0 and "what a resume needs" in out


def test_first_extrusion_is_recorded_and_reported(tmp_path, capsys):
    """A seed file with one cell resting on two others: the run records the extrusion at its
    first check (step 10), keeps it across a resume, and `sessile info` reports it."""
    z = 0.5 - 1e-4
    seed = Colony(x=[[0.0, -0.5, z], [0.0, 0.5, z], [0.0, 0.0, z + 0.87]], u=[[1.0, 0, 0]] * 3,
                  length=[3.0, 3.0, 3.0], l_split=[5.0, 5.0, 5.0])
    write_colony(tmp_path / "stack.h5", seed)
    cfg = _config(tmp_path, BASE + f'[seed]\nkind = "file"\nfile = "{tmp_path / "stack.h5"}"\n')
    out_path = tmp_path / "run.h5"
    code, out, err = run_cli(capsys, "simulate", cfg, "-o", out_path, "--steps", "20", "-q")
    assert code == 0, err
    assert "first extrusion at N = 3" in out and "step 10" in out
    code, out, err = run_cli(capsys, "info", "--json", out_path)
    import json

    assert json.loads(out)["first_extrusion"]["n"] == 3
    sim = Simulation.resume(out_path)
    assert sim.first_extrusion["step"] == 10


BAD = {
    "overdamped": ('[run]\ndimensions = 3\n[physics]\ndynamics = "overdamped"\n[walls]\nkind = "substrate"\n',
                   "physics.dynamics = 'overdamped'"),
    "cuda": ('[run]\ndimensions = 3\nbackend = "cuda"\n[walls]\nkind = "substrate"\n', "run.backend = 'cuda'"),
    "substrate_2d": ('[walls]\nkind = "substrate"\n', "walls.kind = 'substrate'"),
    "low_top": ('[run]\ndimensions = 3\n[walls]\nkind = "substrate"\ntop = 0.9\n', "walls.top = 0.9"),
    "falling": ('[run]\ndimensions = 3\n', "physics.gravity = 1"),
    "dimensions": ('[run]\ndimensions = 4\n', "run.dimensions"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_3d_bad_input_is_one_line_exit_2(tmp_path, capsys, case):
    text, fragment = BAD[case]
    out = tmp_path / "out.h5"
    code, _, err = run_cli(capsys, "simulate", _config(tmp_path, text), "-o", out, "--steps", "5", "-q")
    assert_one_line_error(code, err, fragment)
    assert not out.exists()


@pytest.mark.parametrize("z, top, fragment", [(0.2, None, "walls.kind = 'substrate'"), (2.2, 2.5, "walls.top = 2.5")])
def test_3d_seed_file_crossing_a_wall_is_refused(tmp_path, capsys, z, top, fragment):
    seed = Colony(x=[[0.0, 0.0, 0.5 - 1e-4], [0.0, 2.0, z]], u=[[1.0, 0, 0]] * 2, length=[3.0, 3.0])
    write_colony(tmp_path / "seed.h5", seed)
    text = BASE + (f"top = {top}\n" if top else "") + f'[seed]\nkind = "file"\nfile = "{tmp_path / "seed.h5"}"\n'
    code, _, err = run_cli(capsys, "simulate", _config(tmp_path, text), "-o", tmp_path / "o.h5", "--steps", "5", "-q")
    assert_one_line_error(code, err, fragment)


def test_3d_seed_file_of_2d_colony_is_refused(tmp_path, capsys):
    write_colony(tmp_path / "flat.h5", Colony(x=[[0.0, 0.0]], u=[[1.0, 0.0]], length=[3.0]))
    text = BASE + f'[seed]\nkind = "file"\nfile = "{tmp_path / "flat.h5"}"\n'
    code, _, err = run_cli(capsys, "simulate", _config(tmp_path, text), "-o", tmp_path / "o.h5", "--steps", "5", "-q")
    assert_one_line_error(code, err, "2D")


CHILD = r"""
import sys
from sessile.config import load_config
from sessile.simulation import Simulation
from sessile.writers import TrajectoryOutput
sim = Simulation(load_config(sys.argv[1]))
sim.attach(TrajectoryOutput(sys.argv[2], interval=0.02))
sim.run(steps=10**7, progress=False)
"""


def test_killed_3d_run_leaves_readable_frames_that_resume_exactly(tmp_path):
    cfg = _config(tmp_path)
    path = tmp_path / "killed.h5"
    child = subprocess.Popen([sys.executable, "-c", CHILD, str(cfg), str(path)], stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 300.0  # the loop ends at 6 frames; a cold cache compiles first
        frames = 0
        while time.monotonic() < deadline and frames < 6:
            time.sleep(0.05)
            if child.poll() is not None:
                pytest.fail(f"the 3D run stopped: {child.stderr.read()}")
            if path.exists():
                try:
                    with Trajectory(path) as traj:
                        frames = len(traj)
                except Exception:  # noqa: BLE001 - the file is being published
                    frames = 0
        assert frames >= 6, "the child wrote no frames in time"
    finally:
        os.kill(child.pid, signal.SIGKILL)
        child.communicate()
    assert child.returncode == -signal.SIGKILL
    with Trajectory(path) as traj:
        n = len(traj)
        assert n >= 6 and traj.dim == 3
        for k in range(n):
            col = traj.frame(k)
            assert col.x.shape[1] == 3 and traj.extra(k, "q").shape == (col.n, 4)
        last_step = traj.frame(-1).step
    resumed = Simulation.resume(path)
    resumed.run(steps=150, progress=False)
    straight = Simulation(load_config(cfg))
    straight.run(steps=last_step + 150, progress=False)
    a, b = resumed.colony(), straight.colony()
    for f in ("x", "u", "v", "omega", "length", "id"):
        assert np.array_equal(getattr(a, f), getattr(b, f)), f


# ----------------------------------------------------------------------------- downstream
@pytest.fixture(scope="module")
def run3d(tmp_path_factory):
    """A 3D trajectory of ~30 cells on a substrate (seed 3), one cell lifted out of the first layer
    in the last frame (via a seed file would change the growth; the lift is written by hand)."""
    from sessile.writers import TrajectoryOutput

    tmp = tmp_path_factory.mktemp("run3d")
    cfg = _config(tmp)
    path = tmp / "run.h5"
    sim = Simulation(load_config(cfg))
    sim.attach(TrajectoryOutput(path, interval=0.25))
    sim.run(until_cells=30, progress=False)
    return path


def test_csv_export_has_z_and_uz_and_round_trips_through_import(run3d, tmp_path, capsys):
    import pandas as pd

    csv = tmp_path / "run.csv"
    code, _, err = run_cli(capsys, "export", run3d, "--format", "csv", "--out", csv)
    assert code == 0, err
    table = pd.read_csv(csv)
    assert list(table.columns) == ["frame", "t", "n_cells", "id", "parent_id", "x", "y", "z", "ux", "uy", "uz",
                                   "length"]
    with Trajectory(run3d) as traj:
        last = traj.frame(-1)
        n_frames = len(traj)
    rows = table[table["frame"] == n_frames - 1]
    assert np.array_equal(rows["z"].to_numpy(), last.x[:, 2]) and np.array_equal(rows["uz"].to_numpy(), last.u[:, 2])
    imported = tmp_path / "imported.h5"
    code, _, err = run_cli(capsys, "import", "csv", csv, "--frame", n_frames - 1, "--out", imported)
    assert code == 0, err
    with Trajectory(imported) as traj:
        col = traj.frame(-1)
        assert traj.dim == 3
    assert np.array_equal(col.x, last.x) and np.array_equal(col.id, last.id)
    assert np.allclose(col.u, last.u, rtol=0, atol=1e-15) and np.array_equal(col.length, last.length)


def test_extxyz_orientation_puts_ovito_body_z_along_the_3d_axis(run3d, tmp_path, capsys):
    from scipy.spatial.transform import Rotation

    out = tmp_path / "run.extxyz"
    code, _, err = run_cli(capsys, "export", run3d, "--format", "extxyz", "--frame", -1, "--out", out)
    assert code == 0, err
    lines = out.read_text().splitlines()
    n = int(lines[0])
    assert "dimension=3" in lines[1]
    data = np.array([ln.split()[1:11] for ln in lines[2:2 + n]], dtype=float)
    with Trajectory(run3d) as traj:
        col, q = traj.frame(-1), traj.extra(-1, "q")
    assert np.array_equal(data[:, :3], col.x)
    # OVITO's Orientation (x, y, z, w) rotates its body z (the spherocylinder axis) onto u, and
    # so does the engine's scalar-first q as (q1, q2, q3, q0): the same axis (they may differ
    # by a spin about it, which a spherocylinder does not show)
    exported = Rotation.from_quat(data[:, 3:7]).apply([0.0, 0.0, 1.0])
    engine = Rotation.from_quat(np.column_stack([q[:, 1:], q[:, 0]])).apply([0.0, 0.0, 1.0])
    assert np.allclose(exported, col.u, atol=1e-12) and np.allclose(engine, col.u, atol=1e-12)
    assert np.allclose(data[:, 9], col.length - 1.0)


def test_vtp_export_carries_3d_points(run3d, tmp_path, capsys):
    out = tmp_path / "run.vtp"
    code, _, err = run_cli(capsys, "export", run3d, "--format", "vtp", "--frame", -1, "--out", out)
    assert code == 0, err
    from sessile.io.export import write_vtp

    with Trajectory(run3d) as traj:
        col = traj.frame(-1)
    write_vtp(col, tmp_path / "direct.vtp")
    assert (tmp_path / "direct.vtp").read_text() == out.read_text()


def test_3d_ovito_reads_positions_and_spherocylinder_axes(run3d, tmp_path):
    pytest.importorskip("ovito.io")
    os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
    import ovito.io
    from scipy.spatial.transform import Rotation

    from sessile.io.export import write_extxyz

    with Trajectory(run3d) as traj:
        col = traj.frame(-1)
    path = write_extxyz([(0, col)], tmp_path / "c3.extxyz")
    particles = ovito.io.import_file(str(path)).compute().particles
    np.testing.assert_allclose(np.asarray(particles["Position"]), col.x, atol=1e-6)
    axes = Rotation.from_quat(np.asarray(particles["Orientation"])).apply([0.0, 0.0, 1.0])
    np.testing.assert_allclose(axes, col.u, atol=1e-6)


def test_render_draws_top_view_by_height_and_side_view(run3d, tmp_path, capsys):
    from matplotlib.figure import Figure

    from sessile.viz.colony import plot_colony

    out = tmp_path / "run.png"
    code, _, err = run_cli(capsys, "render", run3d, "--out", out)
    assert code == 0, err and out.stat().st_size > 0
    movie = tmp_path / "run.gif"
    code, _, err = run_cli(capsys, "render", run3d, "--movie", movie, "--every", 4, "--out", tmp_path / "b.png")
    assert code == 0 and movie.stat().st_size > 0, err
    with Trajectory(run3d) as traj:
        col = traj.frame(-1)
    top = plot_colony(col, color_by="height", view="top", ax=Figure().add_subplot())
    side = plot_colony(col, color_by="height", view="side", ax=Figure().add_subplot())
    assert top.get_ylabel() == "y [d]" and side.get_ylabel() == "z [d]"
    # the side view spans the heights (capsules of diameter 1, tilted by u_z), the top view the y extent
    lo, hi = side.get_ylim()
    pad = 0.02 * (side.get_xlim()[1] - side.get_xlim()[0])  # plot_colony's margin, about 2 %
    reach = np.abs(col.u[:, 2]) * (col.length - 1.0) / 2 + 0.5  # highest/lowest point above/below the centre
    bottom, top_edge = (col.x[:, 2] - reach).min(), (col.x[:, 2] + reach).max()
    assert lo < bottom < lo + 1.1 * pad and hi - 1.1 * pad < top_edge < hi
    assert top.get_ylim()[1] - top.get_ylim()[0] > 3.0
    # colours are the centre heights, drawn lowest first
    heights = np.asarray(top.collections[-1].get_array())
    assert np.array_equal(heights, np.sort(col.x[:, 2]))
    with pytest.raises(Exception, match="side view is 3D only"):
        plot_colony(Colony(x=[[0.0, 0.0]], u=[[1.0, 0.0]], length=[2.0]), view="side")


def test_analyze_reports_the_layer_fraction(tmp_path, capsys):
    """A hand-made 3D colony: a flat layer of 6 cells and 2 cells resting on it (axis at z ~ 1.37)."""
    from sessile.analysis.measures.layers import layer_fraction, out_of_first_layer

    z0 = 0.5 - 1e-4
    x = [[4.0 * i - 10.0, y, z0] for i in range(3) for y in (-0.55, 0.55)] + [[-6.0, 0.0, 1.37], [2.0, 0.0, 1.37]]
    u = [[1.0, 0.0, 0.0]] * 8
    col = Colony(x=x, u=u, length=[3.5] * 8)
    assert layer_fraction(col) == 0.25
    tilted = Colony(x=[[0.0, 0.0, 1.5], [0.0, 3.0, 1.5]], u=[[0.0, 0.8, 0.6], [1.0, 0.0, 0.0]], length=[2.0, 2.0])
    # lowest axis point 1.5 - 0.5 * 0.6 = 1.2 > 1 (out); the flat one at 1.5 (out)
    assert out_of_first_layer(tilted.x, tilted.u, tilted.length).tolist() == [True, True]
    lower = Colony(x=[[0.0, 0.0, 1.2]], u=[[0.0, 0.6, 0.8]], length=[2.0])  # 1.2 - 0.4 = 0.8: in
    assert layer_fraction(lower) == 0.0
    path = tmp_path / "layers.h5"
    write_colony(path, col)
    code, out, err = run_cli(capsys, "analyze", path, "--out", tmp_path / "an", "--repeats", 1, "--no-figures")
    assert code == 0, err
    assert "2 of 8 cells out of the first layer" in out
    import pandas as pd

    summary = pd.read_csv(tmp_path / "an" / "summary.csv")
    assert summary["fraction_out_of_first_layer"].iloc[0] == 0.25
    with pytest.raises(Exception, match="3D colony"):
        layer_fraction(Colony(x=[[0.0, 0.0]], u=[[1.0, 0.0]], length=[2.0]))


def test_study_spec_passes_3d_model_and_grow_task_runs(tmp_path):
    from sessile.study.spec import load_study
    from sessile.study.tasks import run_grow

    study = tmp_path / "s.toml"
    study.write_text('[model]\npreset = "thesis"\n[model.run]\ndimensions = 3\nthreads = 1\n'
                     '[model.walls]\nkind = "substrate"\ntop = 3.0\n[ensemble]\ncolonies = 1\nuntil_generation = 3.0\n'
                     '[frames]\ngenerations = [3.0]\nnmi_generation = 3.0\nsnapshots = [3.0]\nseries_from = 2.0\n')
    spec = load_study(study)
    cfg = spec.model_config_for(tmp_path)
    assert cfg.run.dimensions == 3 and cfg.walls.kind == "substrate" and cfg.walls.top == 3.0
    record = run_grow(str(tmp_path / "out"), "k3d", {"colony": 0, "config": cfg.to_json()})
    assert record["frames"][-1]["N"] > 2
    with Trajectory(tmp_path / "out" / "tasks" / "grow" / "k3d.h5") as traj:
        assert traj.dim == 3 and "q" in traj.extra_names


def test_3d_auto_substeps_and_blow_up_detection(tmp_path):
    """At dt = 4e-3 (seed 1) the substrate and cell contacts need ~1.5 sub-steps: "auto" takes
    them and the run goes on; one sub-step blows up, which stops the run with every good frame
    kept. ("auto" also survives dt >= 5e-3 through its floor: tests/test_simulation.py.)"""
    from sessile.errors import BlowUpError
    from sessile.writers import TrajectoryOutput

    cfg = _config(tmp_path)
    auto = Simulation(load_config(cfg, {"run": {"dt": 4e-3, "seed": 1}}))
    auto.run(steps=600, progress=False)
    assert auto.mean_substeps > 1.3 and auto.n > 30
    one = Simulation(load_config(cfg, {"run": {"dt": 4e-3, "seed": 1, "substeps": 1}}))
    path = tmp_path / "blown.h5"
    one.attach(TrajectoryOutput(path, interval=0.4))
    with pytest.raises(BlowUpError, match="blow-up at step"):
        one.run(steps=600, progress=False)
    with Trajectory(path) as traj:
        assert len(traj) >= 2 and traj.dim == 3
        assert traj.frame(-1).step < one.step + 1
        assert np.all(np.isfinite(traj.frame(-1).x))


def test_get_backend_gives_the_3d_engine_on_the_cpu_only():
    from types import SimpleNamespace

    from sessile.engine.backend import get_backend
    from sessile.engine.cpu3d.backend import CPU3DBackend
    from sessile.errors import InputError

    physics = load_config(None, {"run": {"dimensions": 3}, "walls": {"kind": "substrate", "top": 3.0}}).engine_physics()
    assert physics.gravity == 1.0 and physics.walls.top == 3.0
    for name in ("cpu", "auto"):
        backend = get_backend(name, physics=physics, skin=0.8, threads=1, dimensions=3)
        assert isinstance(backend, CPU3DBackend) and backend.walls.shape == (2, 7) and backend.field[0] == 1.0
    with pytest.raises(InputError, match="run.backend = 'cuda' with run.dimensions = 3"):
        get_backend("cuda", physics=physics, skin=0.8, dimensions=3)
    with pytest.raises(InputError, match="run.dimensions"):
        get_backend("cpu", physics=SimpleNamespace(), skin=0.8, dimensions=4)
