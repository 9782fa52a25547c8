"""Synthetic colonies for the trajectory and export tests (no simulator needed)."""
from __future__ import annotations

import numpy as np

from sessile.colony import Colony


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
