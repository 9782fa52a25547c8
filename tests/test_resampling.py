import numpy as np
import pytest
from scipy import stats

from sessile.analysis.network.contacts import ContactNetwork, contact_network
from sessile.analysis.detection.resampling import permute_angles, resampled_network_test
from sessile.analysis.synthetic import planted_domains
from sessile.errors import InputError


@pytest.fixture(scope="module")
def network():
    colony, _ = planted_domains(n_side=5, angle_noise=0.1, seed=3)
    return contact_network(colony)


def _f_statistic(a, b):
    """One-way ANOVA F for two groups, by hand."""
    groups = [np.asarray(a, float), np.asarray(b, float)]
    grand = np.concatenate(groups).mean()
    n = sum(g.size for g in groups)
    between = sum(g.size * (g.mean() - grand) ** 2 for g in groups) / (len(groups) - 1)
    within = sum(((g - g.mean()) ** 2).sum() for g in groups) / (n - len(groups))
    return between / within


def test_permute_angles_keeps_topology_and_angle_values(network):
    resampled = permute_angles(network, seed=4)
    np.testing.assert_array_equal(resampled.i, network.i)
    np.testing.assert_array_equal(resampled.j, network.j)
    np.testing.assert_array_equal(resampled.distance, network.distance)
    np.testing.assert_array_equal(np.sort(resampled.angle), np.sort(network.angle))
    assert not np.array_equal(resampled.angle, network.angle)
    np.testing.assert_array_equal(permute_angles(network, seed=4).angle, resampled.angle)


def _triangles(m):
    """m disjoint triangles; the first half have three cohesive contacts (c = 1), the rest none."""
    base = 3 * np.arange(m)
    i = np.concatenate([base, base, base + 1])
    j = np.concatenate([base + 1, base + 2, base + 2])
    angle = np.where(np.concatenate([base, base, base]) < 3 * (m // 2), 1.0, 0.0)
    order = np.lexsort((j, i))
    return ContactNetwork(n=3 * m, i=i[order], j=j[order], angle=angle[order], distance=np.ones(3 * m))


def test_clustered_cohesive_contacts_give_smaller_mean_domains_than_resampled():
    # Analytic case. Real: m/2 triangles of size 3 and 3m/2 singletons, mean size 1.5.
    # Resampled: each triangle gets k ~ Binomial(3, 1/2) cohesive edges and splits into
    # 3, 2, 1, 1 domains for k = 0..3, i.e. 13/8 domains per triangle: mean size 24/13.
    net = _triangles(400)
    result = resampled_network_test(net, "heaviside", 0.5, n_resamples=5, seed=2)
    assert result.observed_mean == pytest.approx(1.5)
    assert result.resampled_mean == pytest.approx(24 / 13, rel=0.05)
    assert result.pvalue < 1e-10
    assert result.statistic == pytest.approx(_f_statistic(result.observed_sizes, result.resampled_sizes))
    n = result.observed_sizes.size + result.resampled_sizes.size
    assert result.pvalue == pytest.approx(stats.f.sf(result.statistic, 1, n - 2), rel=1e-6)


def test_domain_count_on_a_tree_does_not_change_under_resampling():
    # On a tree, Heaviside domains number N - (cohesive edges), whatever their placement.
    n = 200
    rng = np.random.default_rng(0)
    i, j = np.arange(n - 1), np.arange(1, n)
    net = ContactNetwork(n=n, i=i, j=j, angle=rng.uniform(0, 1, n - 1), distance=np.ones(n - 1))
    result = resampled_network_test(net, "heaviside", 0.7, n_resamples=4)
    assert result.resampled_sizes.size == 4 * result.observed_sizes.size
    assert result.resampled_mean == pytest.approx(result.observed_mean)
    assert result.statistic == 0.0  # equal means: F = 0 and p = 1 exactly, not rounding noise
    assert result.pvalue == 1.0


@pytest.mark.parametrize("mapping,algorithm", [("heaviside", "auto"), ("linear", "leiden"), ("signum", "louvain")])
def test_sizes_are_pooled_over_repeats_and_resamples(network, mapping, algorithm):
    result = resampled_network_test(network, mapping, 0.9, n_resamples=3, repeats=2, seed=1, algorithm=algorithm)
    per_network = 1 if mapping == "heaviside" else 2  # components: one partition per network
    assert result.observed_sizes.sum() == network.n * per_network
    assert result.resampled_sizes.sum() == network.n * 3 * per_network
    assert result.n_resamples == 3
    assert result.statistic == pytest.approx(_f_statistic(result.observed_sizes, result.resampled_sizes))
    assert 0.0 <= result.pvalue <= 1.0


def test_resampling_is_reproducible(network):
    a = resampled_network_test(network, "linear", 0.96, n_resamples=2, seed=5)
    b = resampled_network_test(network, "linear", 0.96, n_resamples=2, seed=5)
    np.testing.assert_array_equal(a.resampled_sizes, b.resampled_sizes)
    assert a.statistic == b.statistic


def test_bad_input(network):
    with pytest.raises(InputError, match="n_resamples"):
        resampled_network_test(network, n_resamples=0)
    with pytest.raises(InputError, match="mapping"):
        resampled_network_test(network, mapping="x")
