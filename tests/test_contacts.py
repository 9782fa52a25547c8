import numpy as np
import pytest

from reference.naive_network import naive_contact_edges, naive_segment_distances
from sessile.analysis.network.contacts import ContactNetwork, contact_network
from sessile.analysis.synthetic import planted_domains, random_rods
from sessile.colony import Colony
from sessile.errors import InputError


def _assert_same_edges(net, colony, contact_distance):
    i, j, angle, dist = naive_contact_edges(colony, contact_distance)
    np.testing.assert_array_equal(net.i, i)
    np.testing.assert_array_equal(net.j, j)
    np.testing.assert_allclose(net.angle, angle, atol=1e-12)
    np.testing.assert_allclose(net.distance, dist, atol=1e-9)


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_contact_network_matches_brute_force_on_dense_random_rods(dim, seed):
    colony = random_rods(300, box=12.0 if dim == 2 else 6.0, length=(1.0, 5.0), dim=dim, seed=seed)
    net = contact_network(colony, 1.2)
    assert net.n_edges > 300  # dense: many contacts per cell
    _assert_same_edges(net, colony, 1.2)


@pytest.mark.parametrize("delta", [0.5, 1.0, 1.2, 2.5])
def test_contact_network_matches_brute_force_for_any_threshold(delta):
    colony = random_rods(200, box=15.0, length=(1.0, 4.0), seed=7)
    _assert_same_edges(contact_network(colony, delta), colony, delta)


def test_parallel_side_by_side_rods_are_in_contact_at_their_spacing():
    # Three parallel rods of length 4 side by side at axis spacing 1.0 and 1.15, and a
    # fourth shifted along the axis so that it only overlaps partly; a fifth is 1.3 away.
    x = np.array([[0.0, 0.0], [0.0, 1.0], [0.0, 2.15], [2.5, 3.15], [0.0, -1.3]])
    u = np.tile([1.0, 0.0], (5, 1))
    colony = Colony(x=x, u=u, length=np.full(5, 4.0))
    net = contact_network(colony)
    assert list(zip(net.i.tolist(), net.j.tolist())) == [(0, 1), (1, 2), (2, 3)]
    np.testing.assert_allclose(net.distance, [1.0, 1.15, 1.0])
    np.testing.assert_allclose(net.angle, 1.0)
    _assert_same_edges(net, colony, 1.2)


def test_parallel_rods_in_a_dense_lattice_match_brute_force():
    colony, _ = planted_domains(n_side=2, patch_size=7.0, angle_noise=0.0, seed=3)
    net = contact_network(colony)
    _assert_same_edges(net, colony, 1.2)
    # Exactly parallel neighbours in a row and across rows.
    assert np.sum(net.angle > 1 - 1e-12) > colony.n


def test_collinear_rods_end_to_end():
    # Axis ends 1.1 apart along the same line: in contact; 1.3 apart: not.
    x = np.array([[0.0, 0.0], [4.1, 0.0], [8.4, 0.0]])
    colony = Colony(x=x, u=np.tile([1.0, 0.0], (3, 1)), length=np.full(3, 4.0))
    net = contact_network(colony)
    assert net.n_edges == 1 and (net.i[0], net.j[0]) == (0, 1)
    np.testing.assert_allclose(net.distance, [1.1])


def test_reference_distance_is_right_on_analytic_cases():
    # Crossing rods: distance 0; T-shape: distance from tip to the other axis.
    x = np.array([[0.0, 0.0], [0.0, 0.0], [0.0, 3.0]])
    u = np.array([[1.0, 0.0], [0.0, 1.0], [0.0, 1.0]])
    colony = Colony(x=x, u=u, length=np.array([3.0, 3.0, 3.0]))
    d = naive_segment_distances(colony)
    assert d[0, 1] == pytest.approx(0.0)
    assert d[0, 2] == pytest.approx(2.0)  # axis of rod 2 spans y in [2, 4]
    assert d[1, 2] == pytest.approx(1.0)  # collinear, ends at y = 1 and y = 2


def test_network_properties_and_graph():
    colony = random_rods(80, box=10.0, seed=4)
    net = contact_network(colony)
    assert isinstance(net, ContactNetwork)
    assert net.i.dtype == np.int64 and net.j.dtype == np.int64
    assert np.all(net.i < net.j)
    order = np.lexsort((net.j, net.i))
    np.testing.assert_array_equal(order, np.arange(net.n_edges))
    dist = naive_segment_distances(colony)
    contact = (dist <= 1.2) & ~np.eye(colony.n, dtype=bool)
    np.testing.assert_array_equal(net.contact_number, contact.sum(axis=1))
    g = net.graph(net.angle)
    assert g.vcount() == colony.n and g.ecount() == net.n_edges
    np.testing.assert_allclose(g.es["weight"], net.angle)
    np.testing.assert_array_equal(g.degree(), net.contact_number)
    A = net.adjacency(net.angle).toarray()
    np.testing.assert_allclose(A, A.T)
    np.testing.assert_allclose(A[net.i, net.j], net.angle)
    with pytest.raises(InputError, match="weights"):
        net.graph(np.ones(3))


def test_small_and_empty_colonies():
    one = Colony(x=np.zeros((1, 2)), u=np.array([[1.0, 0.0]]), length=np.array([2.0]))
    net = contact_network(one)
    assert net.n == 1 and net.n_edges == 0 and net.contact_number.tolist() == [0]
    none = Colony(x=np.zeros((0, 3)), u=np.zeros((0, 3)), length=np.zeros(0))
    assert contact_network(none).n_edges == 0


def test_bad_input_names_the_problem():
    colony = random_rods(10, box=5.0, seed=0)
    with pytest.raises(InputError, match="contact_distance.*-1"):
        contact_network(colony, -1.0)
    with pytest.raises(InputError, match="contact_distance"):
        contact_network(colony, float("nan"))
    x = colony.x.copy()
    x[3, 0] = np.nan
    bad = Colony(x=x, u=colony.u, length=colony.length)
    with pytest.raises(InputError, match="Colony.x.*index 3"):
        contact_network(bad)
    with pytest.raises(InputError, match="Colony"):
        contact_network(np.zeros((3, 2)))
