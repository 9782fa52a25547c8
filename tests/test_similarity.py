import igraph
import numpy as np
import pytest

from sessile.analysis.detection.communities import detect_communities
from sessile.analysis.network.contacts import contact_network
from sessile.analysis.detection.similarity import consensus_matrix, consensus_order, entropy, mutual_information, nmi
from sessile.analysis.synthetic import planted_domains
from sessile.errors import InputError


def test_nmi_analytic_cases():
    # b refines a: MI = H(a) = ln 2, H(b) = ln 4, NMI = 2 ln2 / 3 ln2.
    assert nmi([0, 0, 1, 1], [0, 1, 2, 3]) == pytest.approx(2 / 3)
    assert nmi([0, 0, 1, 1], [0, 1, 0, 1]) == pytest.approx(0.0, abs=1e-15)  # independent
    assert nmi([0, 0, 0, 0], [0, 1, 0, 1]) == pytest.approx(0.0)
    assert nmi([3, 3, 3], [7, 7, 7]) == 1.0  # two trivial partitions
    assert nmi([0, 1, 2, 3], [9, 8, 7, 6]) == pytest.approx(1.0)  # identical up to labels
    assert entropy([0, 1, 2, 3, 4]) == pytest.approx(np.log(5))
    assert mutual_information([0, 0, 1, 1], [0, 1, 2, 3]) == pytest.approx(np.log(2))


@pytest.mark.parametrize("seed", range(5))
def test_nmi_matches_igraph(seed):
    rng = np.random.default_rng(seed)
    n = 500
    a = rng.integers(0, rng.integers(1, 40), n)
    b = np.where(rng.random(n) < 0.6, a, rng.integers(0, 25, n))
    expected = igraph.compare_communities(a.tolist(), b.tolist(), method="nmi")
    assert nmi(a, b) == pytest.approx(expected, abs=1e-12)
    assert nmi(b, a) == pytest.approx(nmi(a, b), abs=1e-14)


def test_nmi_matches_igraph_on_detected_domains():
    colony, planted = planted_domains(n_side=4, angle_noise=0.15, seed=2)
    parts = detect_communities(contact_network(colony), "linear", 0.96, repeats=3)
    for p in parts:
        expected = igraph.compare_communities(p.membership.tolist(), planted.tolist(), method="nmi")
        assert nmi(p.membership, planted) == pytest.approx(expected, abs=1e-12)


def test_nmi_bad_input():
    with pytest.raises(InputError, match="differ in size"):
        nmi([0, 1], [0, 1, 2])
    with pytest.raises(InputError, match="integers"):
        nmi([0.5, 1.0], [0, 1])


def _naive_consensus(memberships):
    m = np.asarray(memberships)
    return np.mean(m[:, :, None] == m[:, None, :], axis=0)


def test_consensus_matrix_is_the_co_assignment_fraction():
    rng = np.random.default_rng(0)
    memberships = rng.integers(0, 6, (7, 60))
    expected = _naive_consensus(memberships)
    got = consensus_matrix(memberships)
    np.testing.assert_allclose(got.toarray(), expected, atol=1e-12)
    dense = consensus_matrix(memberships, dense=True)
    assert dense.dtype == np.float32
    np.testing.assert_allclose(dense, expected, atol=1e-6)
    np.testing.assert_allclose(np.diag(dense), 1.0)


def test_consensus_matrix_accepts_partitions():
    colony, _ = planted_domains(n_side=3, angle_noise=0.15, seed=4)
    parts = detect_communities(contact_network(colony), "signum", 0.96, repeats=4)
    expected = _naive_consensus([p.membership for p in parts])
    np.testing.assert_allclose(consensus_matrix(parts).toarray(), expected, atol=1e-12)


def test_consensus_order_gathers_blocks():
    rng = np.random.default_rng(1)
    blocks = np.repeat(np.arange(5), [8, 3, 12, 6, 1])
    perm = rng.permutation(blocks.size)
    labels = blocks[perm]
    matrix = consensus_matrix([labels, labels])
    order = consensus_order(matrix)
    assert sorted(order.tolist()) == list(range(blocks.size))
    ordered = labels[order]
    # Each block occupies one contiguous run in the new order.
    runs = ordered[np.r_[True, ordered[1:] != ordered[:-1]]]
    assert len(runs) == 5 and len(set(runs.tolist())) == 5
    np.testing.assert_array_equal(consensus_order(matrix.toarray()), order)


def test_consensus_bad_input():
    with pytest.raises(InputError, match="memberships"):
        consensus_matrix([])
    with pytest.raises(InputError, match="differ in size"):
        consensus_matrix([[0, 1], [0, 1, 1]])
    with pytest.raises(InputError, match="square"):
        consensus_order(np.zeros((2, 3)))
