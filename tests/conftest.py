"""Fixtures shared by several test modules: small input files that take a few seconds to
make, built once per session (each xdist worker builds its own).

- ``k12_h5``: the shipped K-12 colony, frame 89, imported with ``sessile import
  cellprofiler`` (409 cells, d from the neighbour spacing);
- ``planted_colony_file``: a one-frame file of a 2 x 2 planted-domain colony;
- ``short_run``: a 3-frame trajectory of a real run (25 steps of the default model) with
  every array and the state a resume needs.

Helpers that are functions rather than fixtures live in ``cli_helpers.py``,
``io_helpers.py`` and ``bench_helpers.py``; slow independent references in ``reference/``.
"""
from __future__ import annotations

import pytest


@pytest.fixture(scope="session")
def k12_h5(tmp_path_factory):
    from sessile.cli import main
    from sessile.io.experimental import example_k12_path

    out = tmp_path_factory.mktemp("k12") / "k12.h5"
    try:
        main(["import", "cellprofiler", str(example_k12_path()), "--frame", "89", "--out", str(out)])
    except SystemExit as exc:
        assert exc.code in (0, None)
    return out


@pytest.fixture(scope="session")
def planted_colony_file(tmp_path_factory):
    from sessile.analysis.synthetic import planted_domains
    from sessile.io.trajectory import write_colony

    colony, _ = planted_domains(n_side=2, seed=3)
    path = tmp_path_factory.mktemp("planted") / "c.h5"
    write_colony(path, colony)
    return path


@pytest.fixture(scope="session")
def short_run(tmp_path_factory):
    from sessile import load_config
    from sessile.simulation import Simulation
    from sessile.writers import TrajectoryOutput

    path = tmp_path_factory.mktemp("run") / "good.h5"
    sim = Simulation(load_config(overrides={"run": {"frame_interval": 0.01}}))
    sim.attach(TrajectoryOutput(path, interval=0.01))
    sim.run(steps=25, progress=False)
    return path
