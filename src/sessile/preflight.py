"""The checks a run of a config passes before its first step, made without a backend, so
nothing is compiled or started: what a study file runs for each of its colonies before any
task starts (:meth:`sessile.study.spec.StudySpec`), and what :class:`~sessile.simulation.Simulation`
would refuse at its start. Each raises :class:`~sessile.errors.InputError` with one line
naming the field."""
from __future__ import annotations

import numpy as np

from .checks import check_start_spread, check_walls_clear, validate_physics
from .errors import InputError
from .seeding import seed_colony
from .simulation import check_mappings, check_threads

__all__ = ["check_backend", "check_seed_fits", "check_startable"]


def check_backend(config) -> None:
    """Refuse (one :class:`InputError` line) a ``run.backend`` that cannot run ``config`` on this
    machine, without compiling anything: ``"cuda"`` without a usable GPU (the reason
    :func:`sessile.engine.backend.get_backend` gives), and, where a GPU is usable (``"cuda"``,
    or ``"auto"`` in 2D), what the CUDA backend refuses when it is built (threads, walls,
    overdamped dynamics). 3D on CUDA is refused by :func:`~sessile.checks.validate_physics`."""
    from .engine import backend as engine_backend

    name = config.run.backend
    if int(config.run.dimensions) == 3:
        return
    if name == "auto":
        name = "cuda" if engine_backend.real_gpu() else "cpu"
    if name != "cuda":
        return
    reason = engine_backend.cuda_unusable()
    if reason is not None:
        raise InputError("run.backend = 'cuda' is not available: " + reason)
    from .engine.cuda.backend import CUDABackend

    # built without its warm-up (no kernel is compiled): the constructor's refusals only
    CUDABackend(config.engine_physics(), skin=config.run.skin, threads=config.run.threads, _warm=False)


def check_seed_fits(config):
    """The starting colony (a :class:`~sessile.colony.Colony`) of ``config``: build it of ``config`` as :class:`~sessile.simulation.Simulation` does
    (:func:`sessile.seeding.seed_colony` with the generator of ``run.seed``) and refuse it, as the
    simulation would, when a wall cuts it (:func:`~sessile.checks.check_walls_clear`), or, for ``seed.kind =
    "file"``, when the file is missing, of the other dimension, not finite, or spread beyond
    :func:`~sessile.checks.check_start_spread` (``sessile simulate``'s check)."""
    try:
        colony = seed_colony(config, np.random.default_rng(config.run.seed), int(config.run.dimensions))
    except InputError as exc:
        if config.seed.kind != "file" or str(exc).startswith("seed.file"):
            raise
        raise InputError(f"config: seed.file: {exc}") from None
    where = "seed" if config.seed.kind != "file" else f"seed.file {config.seed.file}"
    check_walls_clear(colony.x, colony.u, colony.length, config, where)
    if config.seed.kind == "file":
        colony.validate_finite()
        check_start_spread(colony, config, where)
    return colony


def check_startable(config) -> None:
    """Every check a run of ``config`` passes before its first step, without a backend (so
    nothing is compiled or started): :func:`~sessile.checks.validate_physics` (split lengths, stiffness,
    walls, dimensions), ``run.threads`` and ``analysis.mappings`` (as
    :class:`~sessile.simulation.Simulation` checks them), :func:`check_backend` and
    :func:`check_seed_fits`. Raises :class:`InputError` with one line naming the field."""
    validate_physics(config)
    check_threads(config.run.threads)
    check_mappings(config)
    check_backend(config)
    check_seed_fits(config)
