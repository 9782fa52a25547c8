"""Layout of sessile.analysis (issue 10): families, old names as aliases, one colony check, no viz."""
import importlib
import subprocess
import sys

import numpy as np
import pytest

from sessile.colony import Colony
from sessile.errors import InputError

MOVED = {"contacts": "network", "mappings": "network", "communities": "detection", "louvain": "detection",
         "similarity": "detection", "resampling": "detection", "order": "measures", "structure": "measures",
         "packing": "measures", "domains": "measures"}


@pytest.mark.parametrize("name, family", sorted(MOVED.items()))
def test_old_module_names_are_the_moved_modules(name, family):
    old = importlib.import_module(f"sessile.analysis.{name}")
    new = importlib.import_module(f"sessile.analysis.{family}.{name}")
    assert old is new
    assert getattr(importlib.import_module("sessile.analysis"), name) is new


def test_no_analysis_module_imports_viz():
    code = ("import importlib, pkgutil, sys, sessile.analysis as a\n"
            "for m in pkgutil.walk_packages(a.__path__, 'sessile.analysis.'):\n"
            "    importlib.import_module(m.name)\n"
            "print(sorted(m for m in sys.modules if m.startswith('sessile.viz')))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def test_one_colony_check_for_contacts_measures_and_pipeline():
    from sessile.analysis.geometry import checked_colony
    from sessile.analysis.network.contacts import contact_network
    from sessile.analysis.measures.order import radial_nematic_order
    from sessile.analysis.measures.packing import packing_fraction
    from sessile.analysis.pipeline import analyze_colony

    bad = np.array([[0.0, 0.0], [np.nan, 1.0]])
    colony = Colony(x=[[0.0, 0.0], [1.0, 0.0]], u=[[1.0, 0.0], [1.0, 0.0]], length=[2.0, 2.0])
    with pytest.raises(InputError) as direct:
        checked_colony(Colony(x=bad, u=colony.u, length=colony.length))
    for func in (contact_network, radial_nematic_order, packing_fraction, analyze_colony):
        with pytest.raises(InputError) as caught:
            func(Colony(x=bad, u=colony.u, length=colony.length))
        assert str(caught.value) == str(direct.value)
        with pytest.raises(InputError, match="colony: expected a sessile Colony, got list"):
            func([[0.0, 0.0]])
    empty = Colony(x=np.empty((0, 2)), u=np.empty((0, 2)), length=np.empty(0))
    assert contact_network(empty).n_edges == 0  # an empty colony has an empty network
    for func in (radial_nematic_order, packing_fraction):
        with pytest.raises(InputError, match="colony: no cells"):
            func(empty)


def test_network_check_names_the_field():
    from sessile.analysis.detection.communities import detect_communities

    with pytest.raises(InputError, match="network: expected a ContactNetwork, got dict"):
        detect_communities({}, "linear", 0.9)
