"""Layout of sessile.analysis: one name per module, the public API in __all__, one colony check, no viz."""
import importlib
import subprocess
import sys

import numpy as np
import pytest

from sessile.colony import Colony
from sessile.errors import InputError

def test_every_module_has_one_name():
    """No module of the package replaces itself in sys.modules with another (no alias layer)."""
    import pkgutil

    import sessile

    for info in pkgutil.walk_packages(sessile.__path__, "sessile."):
        if info.name.startswith("sessile.engine.cuda") or info.name == "sessile.__main__":
            continue  # cuda: its kernels compile on import (the CUDA tests cover it); __main__ runs the CLI
        module = importlib.import_module(info.name)
        assert module.__name__ == info.name, f"{info.name} is an alias of {module.__name__}"


def test_analysis_exports_its_public_api():
    import sessile.analysis as analysis

    assert len(analysis.__all__) == len(set(analysis.__all__))
    for name in analysis.__all__:
        value = getattr(analysis, name)
        home = importlib.import_module(analysis._HOMES[name], "sessile.analysis")
        assert getattr(home, name) is value
        assert name in getattr(home, "__all__", [name]), f"{name} is not in {home.__name__}.__all__"
        assert home.__name__.startswith("sessile.analysis.")
    with pytest.raises(AttributeError):
        analysis.analyze_colony  # the pipeline lives one layer up, in sessile.reporting


def test_importing_analysis_loads_no_reporting_or_viz():
    code = ("import sys, sessile.analysis as a\n"
            "[getattr(a, n) for n in a.__all__]\n"
            "print(sorted(m for m in sys.modules if m.startswith(('sessile.viz', 'sessile.reporting'))))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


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
    from sessile.reporting.pipeline import analyze_colony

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
