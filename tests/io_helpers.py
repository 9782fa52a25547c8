"""Synthetic colonies for the trajectory and export tests (no simulator needed)."""
from __future__ import annotations

import numpy as np

from sessile.colony import Colony
from sessile.writers import WriterBase


def synthetic_colony(n: int = 20, dim: int = 2, seed: int = 0, t: float = 0.0, step: int = 0,
                     first_id: int = 0) -> Colony:
    """A Colony with random positions, axes, lengths and a plausible lineage (float64 noise
    in every array, so bit-exact round trips are tested on arbitrary bit patterns)."""
    rng = np.random.default_rng(seed)
    u = rng.normal(size=(n, dim))
    ids = np.arange(first_id, first_id + n, dtype=np.int64)
    parent = np.where(rng.random(n) < 0.2, -1, rng.integers(0, max(first_id, 1), size=n))
    return Colony(
        x=rng.normal(scale=10.0, size=(n, dim)), u=u, length=rng.uniform(1.5, 4.0, size=n),
        id=ids, parent=parent, l_split=rng.uniform(3.5, 4.5, size=n), v=rng.normal(size=(n, dim)),
        omega=rng.normal(size=(n, 1 if dim == 2 else 3)), birth_time=rng.uniform(0, t + 1.0, size=n),
        t=t, step=step,
    )


def assert_colony_equal(a: Colony, b: Colony) -> None:
    """Bit-exact equality of every Colony array (NaN == NaN) and of t, step, diameter."""
    for name in ("id", "parent", "x", "u", "length", "l_split", "v", "omega", "birth_time"):
        x, y = getattr(a, name), getattr(b, name)
        assert x.dtype == y.dtype and x.shape == y.shape, name
        assert x.tobytes() == y.tobytes(), f"{name} differs"
    assert (a.t, a.step, a.diameter, a.dim) == (b.t, b.step, b.diameter, b.dim)


class FrameRecorder(WriterBase):
    """A writer (the Simulation writer protocol) that keeps every frame's ids and centres,
    ``frames[step] = {id: x}``, and the channel's exit events ``exits = [(id, t), ...]``."""

    def __init__(self, interval):
        super().__init__(interval)
        self.frames = {}
        self.exits = []

    def add_exits(self, ids, time):
        self.exits.extend(zip(np.asarray(ids).tolist(), np.asarray(time).tolist()))

    def write(self, sim):
        a = sim.backend.snapshot(sim.state, ("id", "x"))
        self.frames[sim.step] = dict(zip(a["id"].tolist(), a["x"].tolist()))


def assert_exits_at_the_open_ends(rec: FrameRecorder, dt: float, half: float, near: float, last_step: int) -> None:
    """Every exit a FrameRecorder saw happened at a step boundary, removed the cell from that
    step's frame on (sampled every 97 steps to ``last_step``), and was either a cell within
    ``near`` of an open end |x| = ``half`` one step before, or a daughter its mother's
    division placed beyond the end in that step; most are the former."""
    crossed = 0
    for cell, t in rec.exits:
        step = round(t / dt)
        assert abs(t - step * dt) <= 1e-12
        before, after = rec.frames[step - 1], rec.frames[step]
        assert cell not in after
        if cell in before:
            assert half - near < abs(before[cell][0]) <= half
            crossed += 1
        else:
            assert cell > max(before)
        assert all(cell not in rec.frames[k] for k in range(step, last_step + 1, 97) if k in rec.frames)
    assert crossed > 0.5 * len(rec.exits)


def assert_same_engine_state(sim_a, sim_b) -> None:
    """Two Simulations hold bit-identical engine states (every array of the backend's snapshot)."""
    a, b = sim_a.backend.snapshot(sim_a.state), sim_b.backend.snapshot(sim_b.state)
    assert a.keys() == b.keys()
    for name in a:
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)
