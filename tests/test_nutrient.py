"""Nutrient-limited growth (docs/model.md, "Nutrient-limited growth"): the Monod factor, the
deposit of the cells' uptake, the explicit diffusion against an analytic mode decay and a scipy
steady state, off = today's runs bit for bit, exact resume in 2D and 3D, CUDA (simulator) equal
to the CPU, the growing rim, and the bad inputs."""
from __future__ import annotations

import math
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from sessile import Simulation, load_config
from sessile.config import ConfigError
from sessile.engine import nutrient as field
from sessile.errors import InputError
from sessile.io.trajectory import Trajectory
from sessile.physics import bodies, growth
from sessile.physics.nutrient import monod_factor, nutrient_growth_factor
from sessile.writers import TrajectoryOutput

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

# a small, fast field: lambda = sqrt(D / q) = 5 d, h = 1 d, tau limit 1/(4 * 400) = 6.25e-4
NUTRIENT = {"kind": "monod", "box": 64.0, "diffusion": 400.0, "uptake": 16.0, "spacing": 1.0, "every": 5}


# ---------------------------------------------------------------- the Monod factor
@pytest.mark.parametrize("c, k, expected", [(0.1, 0.1, 0.5), (1.0, 0.25, 0.8), (0.0, 0.3, 0.0), (-1e-17, 0.3, 0.0),
                                            (3.0, 1.0, 0.75)])
def test_the_monod_factor_takes_its_documented_values(c, k, expected):
    assert monod_factor(c, k) == pytest.approx(expected, rel=1e-15, abs=0)


def test_without_a_field_the_growth_factor_is_the_pressure_laws_bit_for_bit():
    g = 1.0 + 2 * math.log(2) * 1e-3
    for law in (growth.NO_LAW, (1.0, 300.0, 2.0), (3.0, 50.0, 4.0)):
        for p in (0.0, 12.5, 400.0):
            assert nutrient_growth_factor(g, p, law, 1.0) == growth.growth_factor(g, p, law)


def test_with_a_field_the_rate_is_scaled_by_both_factors():
    g = 1.0 + 0.01
    law = (1.0, 100.0, 2.0)  # linear: f(25) = 0.75
    assert nutrient_growth_factor(g, 25.0, law, 0.4) == pytest.approx(1.0 + 0.01 * 0.75 * 0.4, rel=1e-14)
    assert nutrient_growth_factor(g, 0.0, growth.NO_LAW, 0.5) == pytest.approx(1.005, rel=1e-14)


# ---------------------------------------------------------------- deposit
def test_the_deposit_conserves_the_cells_area_and_volume():
    rng = np.random.default_rng(4)
    n = 200
    length = rng.uniform(1.0, 7.0, n)
    theta = rng.uniform(0, 2 * np.pi, n)
    for dim in (2, 3):
        x = np.zeros((n, dim))
        x[:, :2] = rng.uniform(-20, 20, (n, 2))
        u = np.zeros((n, dim))
        u[:, 0], u[:, 1] = np.cos(theta), np.sin(theta)
        phi = np.zeros((65, 65))
        h = 0.7
        outside = field.deposit(n, x, u, length, 1.0, dim, -32 * h, h, phi)
        assert outside == 0
        body = bodies.area if dim == 2 else bodies.volume
        total = sum(body(float(l_), 1.0) for l_ in length)
        assert phi.sum() * h * h == pytest.approx(total, rel=1e-13)


def test_a_rod_deposits_along_its_axis_with_bilinear_weights():
    """A horizontal rod of length 3 (axis 2 d) on h = 1: k = 3 pieces of area/3 centred at
    x = -2/3, 0, 2/3 on the line y = 0.5 (between two node rows)."""
    phi = np.zeros((9, 9))
    field.deposit(1, np.array([[0.0, 0.5]]), np.array([[1.0, 0.0]]), np.array([3.0]), 1.0, 2, -4.0, 1.0, phi)
    piece = bodies.area(3.0, 1.0) / 3
    expected = np.zeros((9, 9))
    for s in (-2 / 3, 0.0, 2 / 3):
        gx, gy = s + 4.0, 4.5
        j, i = int(np.floor(gx)), int(np.floor(gy))
        fx, fy = gx - j, gy - i
        expected[i, j] += piece * (1 - fx) * (1 - fy)
        expected[i, j + 1] += piece * fx * (1 - fy)
        expected[i + 1, j] += piece * (1 - fx) * fy
        expected[i + 1, j + 1] += piece * fx * fy
    np.testing.assert_allclose(phi, expected, rtol=0, atol=1e-15)


# ---------------------------------------------------------------- diffusion
def test_a_fourier_mode_decays_as_the_heat_equation_says():
    """No uptake, c = 1 + A sin(pi x'/L) sin(pi y'/L) (x' from the edge, zero on it): each FTCS
    step multiplies the mode by g = 1 - 8 r sin^2(pi h / 2L) exactly (r = tau D / h^2), and the
    continuum decays as exp(-2 D (pi/L)^2 t), which g^steps approaches to O(h^2)."""
    m, h, d = 40, 0.5, 2.0
    ell = m * h
    s = np.sin(np.pi * np.arange(m + 1) / m)
    c = 1.0 + 0.3 * np.outer(s, s)
    tau = 0.9 * h * h / (4 * d)
    steps = 400
    field.diffuse(c, np.zeros_like(c), steps, tau, d, h, 1.0, 0.1, np.empty_like(c))
    r = tau * d / (h * h)
    discrete = (1.0 - 8.0 * r * np.sin(np.pi * h / (2 * ell)) ** 2) ** steps
    np.testing.assert_allclose(c - 1.0, 0.3 * discrete * np.outer(s, s), rtol=0, atol=1e-13)
    continuum = math.exp(-2.0 * d * (np.pi / ell) ** 2 * steps * tau)
    assert discrete == pytest.approx(continuum, rel=2e-3)


def test_the_steady_state_with_first_order_uptake_matches_a_scipy_solve():
    """With K >> c the uptake is first order, q/K phi c: the field relaxed by many explicit steps
    equals scipy's sparse solve of D lap_h c = (q/K) phi c with c = 1 on the edge."""
    m, h, d, k = 30, 1.0, 1.0, 1e6
    q = 0.05 * k
    rng = np.random.default_rng(1)
    phi = np.zeros((m + 1, m + 1))
    phi[1:-1, 1:-1] = rng.uniform(0.0, 1.0, (m - 1, m - 1))
    c = np.ones_like(phi)
    field.diffuse(c, phi, 20000, 0.24, d, h, q, k, np.empty_like(c))
    n = m - 1
    lap = sp.kron(sp.eye(n), sp.diags([1.0, -2.0, 1.0], [-1, 0, 1], (n, n))) + \
        sp.kron(sp.diags([1.0, -2.0, 1.0], [-1, 0, 1], (n, n)), sp.eye(n))
    a = d * lap / h ** 2 - sp.diags((q / k) * phi[1:-1, 1:-1].ravel())
    edge = np.zeros((n, n))
    edge[0, :] += 1
    edge[-1, :] += 1
    edge[:, 0] += 1
    edge[:, -1] += 1
    ref = spla.spsolve(a.tocsc(), -d * edge.ravel() / h ** 2).reshape(n, n)
    assert ref.min() < 0.6  # the uptake is felt
    np.testing.assert_allclose(c[1:-1, 1:-1], ref, rtol=0, atol=2e-6)


def test_the_field_stays_positive_under_strong_uptake():
    c = np.ones((21, 21))
    phi = np.full_like(c, 5.0)
    field.diffuse(c, phi, 50, 1e-3, 1.0, 1.0, 1e4, 1e-3, np.empty_like(c))
    assert c.min() >= 0.0 and c[10, 10] < 1e-6


def test_sampling_interpolates_bilinearly_then_applies_monod():
    c = np.add.outer(np.arange(5.0), 10 * np.arange(5.0)) / 50.0  # c = (i + 10 j) / 50, linear
    out = np.empty(2)
    pos = np.array([[0.5, 0.25], [-1.0, 1.5]])  # origin -2, h = 1: (gx, gy) = (2.5, 2.25), (1, 3.5)
    field.sample(2, pos, -2.0, 1.0, c, 0.2, out)
    values = np.array([(2.25 + 25.0) / 50, (3.5 + 10.0) / 50])
    np.testing.assert_allclose(out, values / (0.2 + values), rtol=1e-14)


# ---------------------------------------------------------------- the engine
def _record(cfg, path, steps):
    sim = Simulation(cfg)
    sim.attach(TrajectoryOutput(path, interval=0.05))
    sim.run(steps=steps, progress=False)
    return sim


def test_off_by_default_and_in_every_preset():
    from sessile.config import PRESETS

    for name in PRESETS:
        assert load_config(preset=name).nutrient.kind == "none"


def test_off_the_run_is_the_run_without_the_section(tmp_path):
    """nutrient.kind = 'none' with other field values changes no bit of a run (the Monod factor
    is exactly 1), and stores neither Monod factors nor a field."""
    base = {"run": {"seed": 5, "threads": 2}}
    a = _record(load_config(None, base), tmp_path / "a.h5", 400)
    b = _record(load_config(None, {**base, "nutrient": {"kind": "none", "uptake": 3.0, "every": 2}}),
                tmp_path / "b.h5", 400)
    sa, sb = a.backend.snapshot(a.state), b.backend.snapshot(b.state)
    for name in sa:
        assert np.array_equal(sa[name], sb[name]), name
    assert np.all(sa["monod"] == 1.0)
    with Trajectory(tmp_path / "b.h5") as t:
        assert "monod" not in t.extra_names
        assert field.STATE_KEY not in t.state(-1)


@pytest.mark.parametrize("dims", [2, 3])
def test_resume_with_a_nutrient_field_is_exact(tmp_path, dims):
    over = {"run": {"seed": 2, "threads": 2}, "nutrient": dict(NUTRIENT, every=7)}
    if dims == 3:
        over.update(run={"seed": 2, "threads": 2, "dimensions": 3}, walls={"kind": "substrate"})
    cfg = load_config(None, over)
    full = _record(cfg, tmp_path / "full.h5", 1800)
    _record(cfg, tmp_path / "part.h5", 911)  # the last frame (at 911) is between two updates
    with Trajectory(tmp_path / "part.h5") as t:
        assert "monod" in t.extra_names
        assert field.field_of(t.state(-1)).shape == full.nutrient.c.shape
    resumed = Simulation.from_trajectory(tmp_path / "part.h5")
    resumed.run(steps=1800 - 911, progress=False)
    a = full.backend.snapshot(full.state)
    b = resumed.backend.snapshot(resumed.state)
    assert full.n >= 4 and a["monod"].max() < 1.0
    for name in a:
        assert np.array_equal(a[name], b[name]), name
    assert np.array_equal(full.nutrient.c, resumed.nutrient.c)


def test_the_growth_follows_the_monod_factor_in_3d():
    """A 3D colony on the substrate takes up from the column below it: the field drops under it,
    and its cells grow by alpha m per unit time (the length after one step, exactly)."""
    cfg = load_config(None, {"run": {"seed": 1, "threads": 2, "dimensions": 3}, "walls": {"kind": "substrate"},
                             "nutrient": NUTRIENT})
    sim = Simulation(cfg)
    sim.run(steps=900, progress=False)
    assert sim.n >= 4 and sim.nutrient.c.min() < 0.9
    before = sim.backend.snapshot(sim.state, ("length", "monod"))
    sim.stepper.advance()  # one step without the driver's division or field update
    after = sim.backend.snapshot(sim.state, ("length",))
    sub = sim.stepper.last_substeps
    g = 1.0 + cfg.growth.rate * cfg.run.dt / sub
    expected = before["length"].copy()
    for _ in range(sub):
        expected = expected * (1.0 + (g - 1.0) * before["monod"])
    np.testing.assert_allclose(after["length"], expected, rtol=1e-14)


def test_a_growing_rim_emerges():
    """With a penetration depth of 5 d the inner cells of a colony of ~600 starve: the mean
    Monod factor of the outer fifth (by distance from the centroid) is many times the inner
    half's."""
    cfg = load_config(None, {"run": {"seed": 3, "threads": 2},
                             "nutrient": dict(NUTRIENT, box=160.0, half_saturation=0.05)})
    sim = Simulation(cfg)
    sim.run(until_cells=600, progress=False)
    a = sim.backend.snapshot(sim.state, ("x", "monod"))
    r = np.hypot(*(a["x"] - a["x"].mean(axis=0)).T)
    radius = r.max()
    inner = a["monod"][r < 0.5 * radius].mean()
    outer = a["monod"][r >= 0.8 * radius].mean()
    assert outer > 5.0 * inner
    assert inner < 0.1


# ---------------------------------------------------------------- CUDA (simulator)
def test_cuda_under_the_simulator_matches_the_cpu(tmp_path):
    """The same seeded run with a nutrient field for 120 steps (field updates every 5) on the
    CPU (1 thread) and the CUDA backend under numba's simulator: lengths and Monod factors
    bit for bit (division depends on the lengths alone), positions to 1e-9 d."""
    script = textwrap.dedent(f"""
        import numpy as np
        from sessile import Simulation, load_config
        out = {{}}
        for backend in ("cpu", "cuda"):
            over = {{"run": {{"seed": 4, "backend": backend}}, "nutrient": {NUTRIENT!r}}}
            if backend == "cpu":
                over["run"]["threads"] = 1
            sim = Simulation(load_config(None, over))
            sim.run(steps=120, progress=False)
            a = sim.backend.snapshot(sim.state, ("x", "length", "monod", "id"))
            for k, v in a.items():
                out[backend + "_" + k] = v
            out[backend + "_c"] = sim.nutrient.c
        np.savez({str(tmp_path / "out.npz")!r}, **out)
    """)
    env = {k: v for k, v in os.environ.items() if not k.startswith("SESSILE_CUDA_")}
    env["NUMBA_ENABLE_CUDASIM"] = "1"
    proc = subprocess.run([sys.executable, "-c", script], env=env, cwd=ROOT, capture_output=True, text=True,
                          timeout=900)
    assert proc.returncode == 0, proc.stderr[-2000:]
    r = np.load(tmp_path / "out.npz")
    assert np.array_equal(r["cpu_id"], r["cuda_id"])
    assert r["cpu_monod"].max() < 1.0
    for key in ("length", "monod", "c"):
        assert np.array_equal(r[f"cpu_{key}"], r[f"cuda_{key}"]), key
    np.testing.assert_allclose(r["cuda_x"], r["cpu_x"], rtol=0, atol=1e-9)


# ---------------------------------------------------------------- bad input
@pytest.mark.parametrize("values, field_name", [
    ({"spacing": 4.0}, "nutrient"),          # lambda = sqrt(400/16) = 5: spacing must be <= 2.5
    ({"half_saturation": 0.0}, "nutrient.half_saturation"),
    ({"diffusion": -1.0}, "nutrient.diffusion"),
    ({"every": 0}, "nutrient.every"),
    ({"kind": "glucose"}, "nutrient.kind"),
])
def test_bad_nutrient_fields_are_one_line_errors(values, field_name):
    with pytest.raises(ConfigError) as err:
        load_config(None, {"nutrient": dict(NUTRIENT, **values)})
    text = str(err.value)
    assert "\n" not in text and field_name in text


def test_a_too_coarse_grid_names_the_bound():
    with pytest.raises(ConfigError, match=r"spacing = 4 d is too coarse .* \(spacing <= 2\.5\)"):
        load_config(None, {"nutrient": dict(NUTRIENT, spacing=4.0)})


def test_an_unstable_diffusion_step_is_refused_in_one_line():
    cfg = load_config(None, {"nutrient": dict(NUTRIENT, substeps=2)})  # tau = 2.5e-3 > 6.25e-4
    with pytest.raises(InputError) as err:
        Simulation(cfg)
    text = str(err.value)
    assert "\n" not in text and "nutrient.substeps = 2" in text and "use substeps >= 8" in text
    assert field.diffusion_steps(cfg.nutrient.model_copy(update={"substeps": 8}), cfg.run.dt) == 8
    assert field.diffusion_steps(cfg.nutrient.model_copy(update={"substeps": "auto"}), cfg.run.dt) == 8


def test_a_colony_that_reaches_the_reservoir_is_refused():
    cfg = load_config(None, {"run": {"seed": 1, "threads": 2}, "nutrient": dict(NUTRIENT, box=6.0, spacing=1.0)})
    with pytest.raises(InputError, match=r"nutrient\.box = 6: the colony .* enlarge nutrient\.box"):
        sim = Simulation(cfg)
        sim.run(steps=3000, progress=False)


def test_the_cli_exits_2_on_an_unstable_diffusion_step(tmp_path):
    cfg = tmp_path / "c.toml"
    cfg.write_text("[nutrient]\nkind = 'monod'\nbox = 64.0\ndiffusion = 400.0\nuptake = 16.0\nsubsteps = 1\n")
    proc = subprocess.run([sys.executable, "-m", "sessile", "simulate", str(cfg), "--out",
                           str(tmp_path / "o.h5"), "--until-cells", "8"], cwd=ROOT, capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 2
    lines = [line for line in proc.stderr.strip().splitlines() if line.strip()]
    assert len(lines) == 1 and "nutrient.substeps = 1" in lines[0], proc.stderr
