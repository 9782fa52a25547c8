"""Leiden with LEIDEN_ITERATIONS (2) against Leiden iterated to convergence (n_iterations=-1).

The pipeline's default stops Leiden after a fixed number of iterations (chosen
by measured quality). The stated tolerance, on the planted colonies and on K-12, for the
signed mappings at several c_t, over 10 repeats each:

- the mean normalised Q of the default runs lies within 0.5 % (relative) of the mean
  normalised Q of converged runs;
- the mean NMI between default and converged runs is at least the mean NMI between pairs
  of converged runs minus 0.01 (the converged runs disagree among themselves too).
"""
import numpy as np
import pytest

from sessile.analysis.detection.communities import LEIDEN_ITERATIONS, detect_communities
from sessile.analysis.network.contacts import contact_network
from sessile.analysis.detection.similarity import nmi
from sessile.analysis.synthetic import planted_domains
from sessile.errors import InputError

Q_TOLERANCE = 0.005
NMI_TOLERANCE = 0.01


@pytest.fixture(scope="module")
def networks():
    from sessile.io.cellprofiler import read_cellprofiler
    from sessile.io.experimental import example_k12_path

    planted, _ = planted_domains(n_side=4, patch_size=8.0, angle_noise=0.15, seed=0)
    noisy, _ = planted_domains(n_side=4, patch_size=8.0, angle_noise=0.3, seed=1)
    k12 = read_cellprofiler(example_k12_path())
    return {"planted": contact_network(planted), "planted_noisy": contact_network(noisy), "k12": contact_network(k12)}


def _compare(net, mapping, ct, repeats=10):
    default = detect_communities(net, mapping, ct, repeats=repeats)
    converged = detect_communities(net, mapping, ct, repeats=repeats, n_iterations=-1)
    q_default = np.mean([p.quality for p in default])
    q_converged = np.mean([p.quality for p in converged])
    cross = np.mean([nmi(a.membership, b.membership) for a in default for b in converged])
    within = np.mean([nmi(converged[a].membership, converged[b].membership)
                      for a in range(repeats) for b in range(a + 1, repeats)])
    return q_default, q_converged, cross, within


@pytest.mark.parametrize("colony", ["planted", "planted_noisy", "k12"])
@pytest.mark.parametrize("mapping, ct", [("signum", 0.9), ("signum", 0.96), ("linear", 0.9), ("linear", 0.96),
                                         ("linear", 0.99)])
def test_default_iterations_match_converged_quality(networks, colony, mapping, ct):
    assert LEIDEN_ITERATIONS >= 1
    q_default, q_converged, cross, within = _compare(networks[colony], mapping, ct)
    assert q_default >= q_converged - Q_TOLERANCE * abs(q_converged), (q_default, q_converged)
    assert cross >= within - NMI_TOLERANCE, (cross, within)


def test_n_iterations_is_checked(networks):
    with pytest.raises(InputError, match="n_iterations"):
        detect_communities(networks["k12"], "linear", 0.9, repeats=1, n_iterations=0)
