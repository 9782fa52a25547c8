"""The CUDA backend (sessile.engine.cuda), run under numba-cuda's simulator.

CI has no GPU. The simulator (NUMBA_ENABLE_CUDASIM=1) runs the same kernels as Python,
one Python thread per GPU thread, and must be switched on before numba is imported, so
the runs happen in subprocesses (tests/cuda_sim_runs.py and the GPU bench, four at once;
about 30-60 s on two cores) and the tests here assert on what they wrote. Sizes are tiny
(20-100 rods). On a machine with a GPU, ``SESSILE_CUDA_DEVICE_TESTS=1 python -m pytest
tests/test_cuda_backend.py`` runs the same checks on the hardware.
"""
from __future__ import annotations

import importlib.util
import json
import logging
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from sessile.errors import InputError

pytestmark = pytest.mark.skipif(importlib.util.find_spec("numba_cuda") is None,
                                reason="numba-cuda is not installed (pip install -e '.[test]')")

SCRIPT = Path(__file__).with_name("cuda_sim_runs.py")
#: SESSILE_CUDA_DEVICE_TESTS=1: run the same checks on a real GPU instead of the simulator
ON_DEVICE = os.environ.get("SESSILE_CUDA_DEVICE_TESTS") == "1"
ALL = ("x", "u", "theta", "length", "v", "omega", "force", "torque", "l_split", "id", "parent", "birth_time")
#: launch geometry of the second determinism run (threads per block, blocks): the default
#: under the simulator is 1 x 1, so this one exercises the block reductions, the chunked scan
#: and the atomic placement of the cell list across threads and blocks
GEOMETRY = (2, 2)


def _env(**extra) -> dict:
    env = {k: v for k, v in os.environ.items() if not k.startswith("SESSILE_CUDA_")}
    if ON_DEVICE:
        env.pop("NUMBA_ENABLE_CUDASIM", None)
        env["SESSILE_CUDA_DEVICE_TESTS"] = "1"
    else:
        env["NUMBA_ENABLE_CUDASIM"] = "1"
    env.update(**extra)
    return env


BENCH = [str(Path(__file__).resolve().parents[1] / "benchmarks" / "bench_engine.py"), "--backend", "cuda",
         "--sizes", "20", "--grow", "3", "--steps", "2", "--threads", "1", "--cpu-grow-limit", "3"]


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> Path:
    """Start every simulator run at once (they are single-threaded Python) and wait for all."""
    out = tmp_path_factory.mktemp("cuda_sim")
    jobs = [
        ([str(SCRIPT), str(out), "warmup", "forces", "trajectory", "resume"], _env()),
        ([str(SCRIPT), str(out), "nevermiss", "determinism"], _env()),
        ([str(SCRIPT), str(out), "geometry"],
         _env(SESSILE_CUDA_THREADS=str(GEOMETRY[0]), SESSILE_CUDA_BLOCKS=str(GEOMETRY[1]))),
        (BENCH, _env()),
    ]
    procs = [subprocess.Popen([sys.executable, *args], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                              text=True) for args, env in jobs]
    failures = []
    for (args, _), p in zip(jobs, procs):
        try:
            stdout, stderr = p.communicate(timeout=900)
        except subprocess.TimeoutExpired:
            p.kill()
            stdout, stderr = p.communicate()
        if p.returncode != 0:
            failures.append(f"{args[1:]}: exit {p.returncode}\n{stderr[-3000:]}")
        elif args is BENCH:
            (out / "bench.txt").write_text(stdout)
        else:
            print(args[2:], json.loads(stdout.strip().splitlines()[-1]))
    assert not failures, "\n".join(failures)
    return out


def _load(runs: Path, name: str):
    return np.load(runs / f"{name}.npz")


def test_warm_up_runs(runs):
    """The warm-up a GPU run starts with (allocate, load, build, forces, a step, division,
    snapshot) runs through, once per process."""
    r = _load(runs, "warmup")
    assert float(r["spent"]) > 0.0 and float(r["again"]) == 0.0


def test_forces_equal_cpu(runs):
    """A jammed, overlapping state (48 random rods in a 9 d box, overlaps up to 1 d, random
    velocities and spins): the Verlet lists are identical, and forces and torques agree to
    round-off (1e-12 of the largest), as do the largest overlap and contact frequency."""
    r = _load(runs, "forces")
    assert np.array_equal(r["cpu_rows"], r["cuda_rows"])
    assert (r["cuda_rows"] >= 0).sum() > 200  # a dense list
    assert int(r["cuda_capacity"]) > 16  # the state grew from 16 slots on load
    for key in ("force", "torque"):
        cpu, gpu = r[f"cpu_{key}"], r[f"cuda_{key}"]
        scale = np.abs(cpu).max()
        assert scale > 1e3
        np.testing.assert_allclose(gpu, cpu, rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(r["cuda_stats"], r["cpu_stats"], rtol=1e-12)
    assert r["cpu_stats"][0] > 0.5  # badly overlapping


def test_blow_up_extent_is_reduced_on_the_device(runs):
    """The blow-up check's two numbers (fastest tip speed, largest distance from the
    centroid), reduced on the device, equal the CPU's to round-off, with the default launch
    geometry and with 2 x 2 (block maxima and atomics across blocks), and NaN where the CPU
    gives NaN (a NaN velocity; then a NaN position as well)."""
    r = _load(runs, "forces")
    cpu = r["cpu_extent"]
    assert cpu.shape == (3, 2) and np.all(cpu[0] > 0) and np.isnan(cpu[1, 0]) and np.isfinite(cpu[1, 1])
    assert np.isnan(cpu[2]).all()
    for gpu in (r["cuda_extent"], np.load(runs / f"extent_{GEOMETRY[0]}x{GEOMETRY[1]}.npy")):
        np.testing.assert_array_equal(np.isnan(gpu), np.isnan(cpu))
        np.testing.assert_allclose(gpu[0], cpu[0], rtol=1e-12)
        np.testing.assert_allclose(gpu[1, 1], cpu[1, 1], rtol=1e-12)


def test_remove_equals_cpu(runs):
    """Removing rods (the channel's exits; here four slots of the jammed state) compacts the
    survivors in order and rebuilds the list, exactly as on the CPU."""
    r = _load(runs, "forces")
    assert np.array_equal(r["cuda_removed"], r["cpu_removed"]) and r["cuda_removed"].size == 4
    assert r["cuda_leaving"].size == 0
    assert r["cuda_after_id"].size == r["cuda_force"].shape[0] - 4
    for key in (*ALL, "count"):
        np.testing.assert_allclose(r[f"cuda_after_{key}"], r[f"cpu_after_{key}"], rtol=0,
                                   atol=1e-12 * max(1.0, np.abs(r[f"cpu_after_{key}"]).max()), err_msg=key)


def test_trajectory_agrees_with_cpu(runs):
    """200 steps (dt = 1e-3, sub-steps 'auto') of a packed, growing colony of 22 rods that
    doubles to 44, on the CPU backend (1 thread) and the CUDA backend.

    Tolerance. Division times depend on the lengths alone, which both backends grow by the
    same multiplication l <- growth * l, so N(t), the ids and the parents must agree exactly
    at every checkpoint. Positions and angles go through the contact forces, where a backend
    may round differently (the order of a row's sum; on a real GPU, fused multiply-adds). A
    dense contact network is chaotic: a difference of 1 ulp (~1e-16 d) grows by orders of
    magnitude over a few hundred stiff sub-steps. So positions and angles are compared tightly
    early (1e-12 at steps 1 and 10, where no amplification has built up) and more loosely
    later (1e-9 at 50, 1e-6 at 100 and 200, still far below anything physical: 1e-6 d). Under
    the simulator, with no fused multiply-add and the same summation order as the 1-thread
    CPU kernels, they currently agree bit for bit.
    """
    r = _load(runs, "trajectory")
    tolerance = {1: 1e-12, 10: 1e-12, 50: 1e-9, 100: 1e-6, 200: 1e-6}
    assert r["cpu_200_id"].size >= 1.5 * r["cpu_1_id"].size  # it divided
    assert float(r["cuda_substeps"]) == float(r["cpu_substeps"])
    for k, tol in tolerance.items():
        for key in ("id", "parent"):
            assert np.array_equal(r[f"cpu_{k}_{key}"], r[f"cuda_{k}_{key}"]), (k, key)
        for key in ("x", "theta", "length", "v", "omega"):
            scale = tol * (10.0 if key in ("v", "omega") else 1.0) * max(1.0, np.abs(r[f"cpu_{k}_{key}"]).max())
            np.testing.assert_allclose(r[f"cuda_{k}_{key}"], r[f"cpu_{k}_{key}"], rtol=0, atol=scale,
                                       err_msg=f"step {k}, {key}")


def test_never_misses_a_contact(runs):
    """160 steps of a squeezed, dividing colony with four rods shot through it at 30 d/sqrt(d/g):
    after every step every pair in contact (axis distance < d, brute force over all pairs) is
    in the list, rows are ascending and symmetric, and the list was rebuilt many times."""
    r = _load(runs, "nevermiss")
    assert int(r["steps"]) == 160
    assert int(r["missed"]) == 0
    assert int(r["checked"]) > 200
    assert int(r["asym"]) == 0 and int(r["unsorted"]) == 0
    assert int(r["rebuilds"]) >= 5
    assert r["n"][-1] > r["n"][0]  # divisions happened, rows were inherited


def test_resume_is_exact(runs):
    """2k = 60 steps straight equal k steps, a resume from the written frame, and k more, bit
    for bit, with divisions before and after the resume point."""
    r = _load(runs, "resume")
    assert int(r["step_a"]) == int(r["step_c"]) == 60
    assert int(r["n_start"]) < int(r["n_mid"]) < r["a_id"].size
    for key in ALL:
        assert np.array_equal(r[f"a_{key}"], r[f"c_{key}"]), key


def test_deterministic_and_independent_of_launch_geometry(runs):
    """The same run twice is bit-identical (after 15 and 80 steps, with list rebuilds and
    divisions), and so is a run with another launch geometry (2 threads x 2 blocks instead
    of 1 x 1): no result depends on thread timing, block size or grid size."""
    d = _load(runs, "determinism")
    g = _load(runs, f"geometry_{GEOMETRY[0]}x{GEOMETRY[1]}")
    assert (int(d["threads"]), int(d["blocks"])) != GEOMETRY
    assert (int(g["threads"]), int(g["blocks"])) == GEOMETRY
    assert d["0_80_id"].size > d["0_15_id"].size and int(d["0_rebuilds"]) >= 3
    for key in ALL:
        for k in (15, 80):
            assert np.array_equal(d[f"0_{k}_{key}"], d[f"1_{k}_{key}"]), (k, key)
        assert np.array_equal(d[f"0_15_{key}"], g[f"0_15_{key}"]), key


def test_gpu_bench_runs_end_to_end(runs):
    """``bench_engine.py --backend cuda`` at tiny sizes under the simulator: CUDA and CPU rows
    for the step benchmark and for growth, the table, and the simulator named as the device."""
    text = (runs / "bench.txt").read_text()
    assert ("; GPU " if ON_DEVICE else "CUDA simulator (NUMBA_ENABLE_CUDASIM=1): NOT GPU figures") \
        in text.splitlines()[0]
    rows = [json.loads(line) for line in text.splitlines() if line.startswith("{")]
    assert sorted((r["bench"], r["backend"]) for r in rows) == [("grow", "cpu"), ("grow", "cuda"),
                                                                ("steps", "cpu"), ("steps", "cuda")]
    for r in rows:
        assert r["particle_steps_per_s"] > 0 and r["cells"] >= 3
        if r["bench"] == "grow":
            assert r["cells"] >= r["target"] and "stopped" not in r
            assert set(r["share"]) >= {"drift", "list", "forces", "division", "other"}
    cuda_steps = next(r for r in rows if r["bench"] == "steps" and r["backend"] == "cuda")
    cpu_steps = next(r for r in rows if r["bench"] == "steps" and r["backend"] == "cpu")
    assert cuda_steps["cells"] == cpu_steps["cells"] and cuda_steps["mean_neighbours"] == cpu_steps["mean_neighbours"]
    assert "# bench  backend  threads" in text


# ---------------------------------------------------------------------- errors and selection
def _physics():
    from sessile import load_config

    return load_config().physics


def test_cuda_unavailable_is_one_line():
    """Without a GPU and without the simulator, asking for CUDA names the reason in one line."""
    from numba import config

    if config.ENABLE_CUDASIM:
        pytest.skip("this process runs the simulator")
    from numba import cuda

    if cuda.is_available():
        pytest.skip("a GPU is present")
    from sessile.engine.backend import get_backend

    with pytest.raises(InputError, match="run.backend = 'cuda' is not available: numba.cuda reports no usable GPU") as e:
        get_backend("cuda", physics=_physics(), skin=0.8)
    assert "\n" not in str(e.value)


def test_auto_picks_cpu_without_gpu_and_says_so_once(monkeypatch, caplog):
    from sessile.engine import backend as backend_mod

    if backend_mod.real_gpu():
        pytest.skip("a GPU is present")
    monkeypatch.setattr(backend_mod, "_auto_logged", False)
    with caplog.at_level(logging.INFO, logger="sessile.engine.backend"):
        for _ in range(2):
            assert backend_mod.get_backend("auto", physics=_physics(), skin=0.8, threads=1).name == "cpu"
    lines = [r.getMessage() for r in caplog.records if "backend 'auto'" in r.getMessage()]
    assert lines == ["backend 'auto': using the CPU backend (no usable GPU)"]


def test_cuda_threads_setting_is_refused():
    from sessile.engine.cuda.backend import CUDABackend

    with pytest.raises(InputError, match=r"^run.threads = 2: the CUDA backend runs no CPU threads"):
        CUDABackend(_physics(), skin=0.8, threads=2)


@pytest.mark.parametrize("setting, limit", [(("SESSILE_CUDA_THREADS", "3"), 512),
                                            # 1024 threads of up to 104 registers exceed a multiprocessor's 65,536
                                            (("SESSILE_CUDA_THREADS", "1024"), 512),
                                            (("SESSILE_CUDA_BLOCKS", str(2 ** 31)), 2 ** 30)])
def test_bad_launch_geometry_is_one_line(setting, limit):
    name, raw = setting
    p = subprocess.run([sys.executable, "-c", "import sessile.engine.cuda.device"], env=_env(**{name: raw}),
                       capture_output=True, text=True, timeout=120)
    assert p.returncode != 0
    assert f"{name} = '{raw}': must be a power of two >= 1 and at most {limit}" in p.stderr


def test_import_sessile_does_not_import_numba_cuda():
    code = ("import sys, sessile, sessile.simulation, sessile.engine.backend\n"
            "from sessile import load_config\n"
            "from sessile.simulation import Simulation\n"
            "Simulation(load_config(overrides={'run': {'threads': 1}})).run(steps=2, progress=False)\n"
            "print('numba.cuda' in sys.modules)")
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_ENABLE_CUDASIM"}
    p = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr[-2000:]
    assert p.stdout.strip().splitlines()[-1] == "False"


@pytest.mark.parametrize("field, value, message", [
    ("dynamics", "overdamped", "physics.dynamics = 'overdamped': the CUDA backend runs the inertial model only"),
    ("walls", "channel", "walls.kind = 'channel': the CUDA backend has no walls"),
])
def test_unsupported_model_is_refused(field, value, message):
    from types import SimpleNamespace

    from sessile.engine.cuda.backend import CUDABackend

    physics = SimpleNamespace(**_physics().model_dump())
    setattr(physics, field, SimpleNamespace(kind=value) if field == "walls" else value)
    with pytest.raises(InputError, match="^" + message) as e:
        CUDABackend(physics, skin=0.8)
    assert "\n" not in str(e.value)


def _sessile(*args, env):
    return subprocess.run([sys.executable, "-m", "sessile", *args], env=env, capture_output=True, text=True,
                          timeout=600)


def test_cli_simulate_and_resume_under_the_simulator(tmp_path):
    """``NUMBA_ENABLE_CUDASIM=1 sessile simulate --backend cuda`` runs (slowly) and resumes."""
    out = tmp_path / "run.h5"
    p = _sessile("simulate", "--backend", "cuda", "--steps", "30", "--frame-interval", "0.01", "-o", str(out), "-q",
                 env=_env())
    assert p.returncode == 0, p.stderr[-2000:]
    assert "N = 2 cells at t = 0.03 (step 30" in p.stdout
    p = _sessile("simulate", "--resume", str(out), "--backend", "cuda", "--steps", "20", "-q", env=_env())
    assert p.returncode == 0, p.stderr[-2000:]
    assert "(step 50" in p.stdout
    from sessile.io.trajectory import Trajectory

    with Trajectory(out) as traj:
        assert len(traj) == 6  # t = 0, 0.01, 0.02, 0.03 and, resumed, 0.04, 0.05
        assert json.loads(traj.config_json)["run"]["backend"] == "cuda"


def test_cli_auto_says_which_backend_it_chose(tmp_path):
    """``sessile simulate --backend auto`` tells the user, in one line, which backend it runs."""
    from numba import cuda

    if cuda.is_available():
        pytest.skip("a GPU is present")
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_ENABLE_CUDASIM"}
    p = _sessile("simulate", "--backend", "auto", "--steps", "5", "-o", str(tmp_path / "x.h5"), "-q", env=env)
    assert p.returncode == 0, p.stderr[-2000:]
    lines = [line for line in p.stderr.splitlines() if "backend" in line]
    assert lines == ["sessile: INFO: backend 'auto': using the CPU backend (no usable GPU)"]


def test_cli_cuda_without_gpu_is_one_line(tmp_path):
    from numba import cuda

    if cuda.is_available():
        pytest.skip("a GPU is present")
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_ENABLE_CUDASIM"}
    p = _sessile("simulate", "--backend", "cuda", "--steps", "5", "-o", str(tmp_path / "x.h5"), "-q", env=env)
    assert p.returncode == 2
    lines = [line for line in p.stderr.splitlines() if line.strip()]
    assert lines == ["sessile: error: run.backend = 'cuda' is not available: numba.cuda reports no usable GPU "
                     "(no CUDA driver or device; NUMBA_ENABLE_CUDASIM=1 runs the simulator)"]
