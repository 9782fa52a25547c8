import random

import igraph
import networkx as nx
import numpy as np
import pytest

from reference.naive_network import naive_quality
from sessile.analysis.detection.communities import (
    Partition, connected_components, detect_communities, normalised_quality, optimise, signed_quality,
)
from sessile.analysis.network.contacts import ContactNetwork, contact_network
from sessile.analysis.detection.louvain import louvain, relabel
from sessile.analysis.network.mappings import get_mapping
from sessile.analysis.synthetic import planted_domains, random_rods
from sessile.errors import InputError


@pytest.fixture(scope="module")
def noisy_planted():
    colony, labels = planted_domains(n_side=6, patch_size=8.0, angle_noise=0.15, seed=1)
    return contact_network(colony), labels


@pytest.fixture(scope="module")
def clean_planted():
    colony, labels = planted_domains(n_side=4, patch_size=8.0, angle_noise=0.03, seed=5)
    return contact_network(colony), labels


@pytest.fixture(scope="module")
def disordered():
    return contact_network(random_rods(1500, box=35.0, seed=2))


def _network(n, edges, angle=None):
    e = np.array(edges, dtype=np.int64).reshape(-1, 2)
    angle = np.ones(len(e)) if angle is None else np.asarray(angle, dtype=float)
    return ContactNetwork(n=n, i=e[:, 0], j=e[:, 1], angle=angle, distance=np.ones(len(e)))


def nmi(a, b):
    return igraph.compare_communities(list(a), list(b), method="nmi")


# ---------------------------------------------------------------- Heaviside = components
@pytest.mark.parametrize("ct", [0.9, 0.96, 0.99])
@pytest.mark.parametrize("algorithm", ["leiden", "louvain"])
def test_heaviside_optimum_equals_connected_components(noisy_planted, disordered, ct, algorithm):
    for net in (noisy_planted[0], disordered):
        w = get_mapping("heaviside")(net.angle, ct)
        components = connected_components(net, w)
        assert components.max() > 5
        parts = optimise(net, w, repeats=3, seed=11, algorithm=algorithm, components_if_nonnegative=False)
        assert {p.algorithm for p in parts} == {algorithm}
        for part in parts:
            # Canonical labels (order of first appearance): identical partitions are equal arrays.
            np.testing.assert_array_equal(part.membership, components)
            assert nmi(part.membership, components) == pytest.approx(1.0)


def test_connected_components_match_networkx(disordered):
    w = get_mapping("heaviside")(disordered.angle, 0.9)
    g = nx.Graph()
    g.add_nodes_from(range(disordered.n))
    keep = w > 0
    g.add_edges_from(zip(disordered.i[keep].tolist(), disordered.j[keep].tolist()))
    expected = np.empty(disordered.n, dtype=np.int64)
    for k, comp in enumerate(nx.connected_components(g)):
        expected[list(comp)] = k
    assert nmi(connected_components(disordered, w), expected) == pytest.approx(1.0)


@pytest.mark.parametrize("algorithm", ["auto", "leiden", "louvain", "components"])
def test_heaviside_uses_components_and_has_quality_one(noisy_planted, algorithm):
    parts = detect_communities(noisy_planted[0], "heaviside", 0.96, repeats=4, seed=3, algorithm=algorithm)
    assert [p.algorithm for p in parts] == ["components"] * 4
    assert [p.seed for p in parts] == [3, 4, 5, 6] and [p.repeat for p in parts] == [0, 1, 2, 3]
    assert all(p.quality == pytest.approx(1.0) for p in parts)


# ---------------------------------------------------------------- planted domains
@pytest.mark.parametrize("mapping", ["signum", "linear", "sigmoid"])
@pytest.mark.parametrize("algorithm", ["leiden", "louvain"])
def test_planted_domains_are_recovered(clean_planted, mapping, algorithm):
    net, labels = clean_planted
    parts = detect_communities(net, mapping, 0.9, repeats=3, algorithm=algorithm)
    assert parts[0].algorithm == algorithm
    for p in parts:
        assert nmi(p.membership, labels) > 0.97
        assert p.n_domains == labels.max() + 1


def test_planted_domains_are_recovered_in_noisy_colony(noisy_planted):
    net, labels = noisy_planted
    for p in detect_communities(net, "linear", 0.8, repeats=3):
        assert nmi(p.membership, labels) > 0.9


# ---------------------------------------------------------------- Louvain vs Leiden
@pytest.mark.parametrize("mapping,ct", [("signum", 0.7), ("linear", 0.96), ("sigmoid", 0.9), ("linear", 0.5)])
def test_louvain_quality_is_within_a_few_percent_of_leiden(noisy_planted, disordered, mapping, ct):
    for net in (noisy_planted[0], disordered):
        q_leiden = max(p.quality for p in detect_communities(net, mapping, ct, repeats=3, algorithm="leiden"))
        q_louvain = max(p.quality for p in detect_communities(net, mapping, ct, repeats=3, algorithm="louvain"))
        assert q_louvain > 0
        assert q_louvain >= q_leiden - 0.03 * abs(q_leiden)


def _best_single_move_gain(n, i, j, w, membership):
    """Brute force: largest increase of Q from moving one node to any community or a new one."""
    J = np.zeros((n, n))
    J[i, j] = w
    J[j, i] = w
    labels = np.unique(membership)
    best = 0.0
    for v in range(n):
        link = {c: J[v, membership == c].sum() for c in labels}
        stay = link[membership[v]]  # J[v, v] = 0
        for c in labels:
            best = max(best, 2 * (link[c] - stay))
        best = max(best, -2 * stay)  # to a new community
    return best


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_louvain_result_is_a_local_optimum_with_connected_communities(seed):
    net = contact_network(random_rods(120, box=10.0, seed=seed))
    w = get_mapping("linear")(net.angle, 0.8)
    m = louvain(net.n, net.i, net.j, w, seed=seed)
    assert _best_single_move_gain(net.n, net.i, net.j, w, m) <= 1e-9
    g = igraph.Graph(n=net.n, edges=np.column_stack([net.i, net.j])[w != 0])
    for c in range(m.max() + 1):
        assert g.induced_subgraph(np.flatnonzero(m == c)).is_connected()


def test_louvain_on_analytic_graphs():
    # Two positive triangles joined by a negative edge: two communities.
    net = _network(6, [(0, 1), (1, 2), (0, 2), (3, 4), (4, 5), (3, 5), (2, 3)])
    w = np.array([1, 1, 1, 1, 1, 1, -1.0])
    for algorithm in ("louvain", "leiden"):
        m = optimise(net, w, repeats=2, algorithm=algorithm)[0].membership
        assert optimise(net, w, algorithm=algorithm)[0].algorithm == algorithm
        np.testing.assert_array_equal(m, [0, 0, 0, 1, 1, 1])
    # All-negative graph: singletons.
    net = _network(4, [(0, 1), (1, 2), (2, 3)])
    np.testing.assert_array_equal(louvain(4, net.i, net.j, -np.ones(3)), [0, 1, 2, 3])
    # A positive chain beats a weaker negative link: one community, Q = (6 - 1)/(6 + 1).
    net = _network(3, [(0, 1), (1, 2), (0, 2)])
    w = np.array([1.5, 1.5, -0.5])
    part = optimise(net, w, repeats=1, algorithm="louvain")[0]
    np.testing.assert_array_equal(part.membership, [0, 0, 0])
    assert part.quality == pytest.approx(5 / 7)


# ---------------------------------------------------------------- quality, seeds, results
def test_normalised_quality_matches_dense_reference(disordered):
    w = get_mapping("linear")(disordered.angle, 0.7)
    sub = disordered.n
    for m in (np.zeros(sub, dtype=int), np.arange(sub), np.random.default_rng(0).integers(0, 20, sub),
              detect_communities(disordered, "linear", 0.7, repeats=1)[0].membership):
        q, norm = naive_quality(sub, disordered.i, disordered.j, w, m)
        assert signed_quality(disordered, w, m) == pytest.approx((q, norm))
        assert normalised_quality(disordered, w, m) == pytest.approx(q / norm)


def test_repeats_are_reproducible_and_leave_global_random_state_alone(noisy_planted):
    net = noisy_planted[0]
    random.seed(123)
    before = random.random()
    random.seed(123)
    a = detect_communities(net, "linear", 0.96, repeats=3, seed=7)
    assert random.random() == before
    b = detect_communities(net, "linear", 0.96, repeats=3, seed=7)
    for pa, pb in zip(a, b):
        np.testing.assert_array_equal(pa.membership, pb.membership)
        assert pa.quality == pb.quality
    assert [p.seed for p in a] == [7, 8, 9]
    c = detect_communities(net, "linear", 0.96, repeats=3, seed=7, algorithm="louvain")
    d = detect_communities(net, "linear", 0.96, repeats=3, seed=7, algorithm="louvain")
    for pc, pd in zip(c, d):
        np.testing.assert_array_equal(pc.membership, pd.membership)
    # Different seeds give different partitions at this degenerate threshold.
    assert len({tuple(p.membership) for p in a + c}) > 1


def test_partition_labels_and_sizes(noisy_planted):
    p = detect_communities(noisy_planted[0], "signum", 0.9, repeats=1)[0]
    assert isinstance(p, Partition) and p.membership.dtype == np.int64
    assert set(np.unique(p.membership)) == set(range(p.n_domains))
    assert p.sizes.sum() == noisy_planted[0].n and p.sizes.min() >= 1
    np.testing.assert_array_equal(relabel([5, 5, 2, 9, 2]), [0, 0, 1, 2, 1])


def test_network_without_edges():
    net = _network(3, [])
    for algorithm in ("auto", "leiden", "louvain"):
        p = optimise(net, np.zeros(0), repeats=1, algorithm=algorithm, components_if_nonnegative=False)[0]
        np.testing.assert_array_equal(p.membership, [0, 1, 2])
        assert p.quality == 0.0


def test_bad_input_names_the_problem(noisy_planted):
    net = noisy_planted[0]
    with pytest.raises(InputError, match="algorithm.*genlouvain"):
        detect_communities(net, "linear", 0.9, algorithm="genlouvain")
    with pytest.raises(InputError, match="components"):
        detect_communities(net, "linear", 0.9, algorithm="components")
    with pytest.raises(InputError, match="repeats"):
        detect_communities(net, "linear", 0.9, repeats=0)
    with pytest.raises(InputError, match="ct.*1.2"):
        detect_communities(net, "linear", 1.2)
    with pytest.raises(InputError, match="mapping.*nope"):
        detect_communities(net, "nope", 0.9)
    with pytest.raises(InputError, match="weights"):
        optimise(net, np.ones(3))
