"""Kernel warm-up: a plain 2D run loads only the kernels it runs; walls and overdamped runs add theirs."""
import subprocess
import sys

PROBE = r"""
import sys
from sessile import load_config
from sessile.engine.cpu import kernels
from sessile.simulation import Simulation
kind = sys.argv[1]
over = {"run": {"threads": 1}}
if kind == "channel":
    over["walls"] = {"kind": "channel", "width": 12.0}
elif kind == "overdamped":
    over["physics"] = {"dynamics": "overdamped"}
Simulation(load_config(overrides=over))
loaded = lambda k: bool(k.signatures)
print(loaded(kernels.forces), loaded(kernels.forces_walls), loaded(kernels.forces_overdamped))
"""


def _loaded(kind):
    out = subprocess.run([sys.executable, "-c", PROBE, kind], capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr
    return out.stdout.split()


def test_a_plain_run_loads_only_the_plain_kernels():
    assert _loaded("plain") == ["True", "False", "False"]


def test_walls_and_overdamped_runs_load_their_kernels_before_the_run():
    assert _loaded("channel") == ["True", "True", "False"]
    assert _loaded("overdamped") == ["True", "False", "True"]
