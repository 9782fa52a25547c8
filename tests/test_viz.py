import matplotlib

matplotlib.use("Agg")

import matplotlib.image as mpimg  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from scipy.spatial.distance import cdist  # noqa: E402

from sessile.colony import Colony  # noqa: E402
from sessile.errors import InputError  # noqa: E402
from sessile.viz.colony import capsule_outlines, domain_colors, plot_colony  # noqa: E402
from sessile.viz.figures import (  # noqa: E402
    colony_figure, consensus_matrix_figure, contact_angle_figure, packing_figure,
    pair_correlation_figure, radial_distribution_figure, radial_order_figure, save_figure,
)


def _random_colony(n=60, dim=2, seed=0):
    rng = np.random.default_rng(seed)
    x = rng.uniform(0, 20, size=(n, dim))
    u = rng.normal(size=(n, dim))
    return Colony(x=x, u=u, length=rng.uniform(1.5, 4.5, n))


def _distance_to_axis(points, p0, p1):
    ab = p1 - p0
    t = np.clip(np.sum((points - p0) * ab, axis=-1) / np.maximum(np.sum(ab * ab, axis=-1), 1e-300), 0, 1)
    return np.linalg.norm(points - (p0 + t[..., None] * ab), axis=-1)


def test_capsule_outline_lies_half_a_diameter_from_the_axis():
    col = _random_colony()
    verts = capsule_outlines(col, n_arc=9)
    p0, p1 = col.endpoints()
    dist = _distance_to_axis(verts, p0[:, None, :], p1[:, None, :])
    np.testing.assert_allclose(dist, 0.5, atol=1e-12)
    extent = np.max(cdist(verts[3], verts[3]))
    assert extent == pytest.approx(col.length[3], rel=1e-3)


def test_orientation_colouring_is_theta_mod_pi_in_one_collection():
    col = _random_colony()
    ax = plot_colony(col)
    assert len(ax.collections) == 1
    coll = ax.collections[0]
    theta = np.mod(np.arctan2(col.u[:, 1], col.u[:, 0]), np.pi)
    np.testing.assert_allclose(coll.get_array(), theta)
    assert coll.norm.vmin == 0 and coll.norm.vmax == pytest.approx(np.pi)
    assert ax.get_aspect() == 1.0
    x0, x1 = ax.get_xlim()
    assert x0 < col.x[:, 0].min() and x1 > col.x[:, 0].max()


def _patch_colony(k=4, per_side=6):
    """k x k square patches of aligned rods, neighbouring patches at 45-90 degrees."""
    xs, us, labels = [], [], []
    for a in range(k):
        for b in range(k):
            theta = ((a % 2) * 0.5 + (b % 2) * 0.25) * np.pi
            g = np.arange(per_side) + 0.5
            px, py = np.meshgrid(g + a * per_side, g + b * per_side)
            xs.append(np.column_stack([px.ravel(), py.ravel()]))
            us.append(np.tile([np.cos(theta), np.sin(theta)], (per_side**2, 1)))
            labels += [a * k + b] * per_side**2
    x = np.vstack(xs)
    return Colony(x=x, u=np.vstack(us), length=np.full(len(x), 1.0)), np.array(labels)


def test_adjacent_domains_get_distinct_colours():
    col, labels = _patch_colony()
    dist = cdist(col.x, col.x)
    i, j = np.nonzero(np.triu(dist < 1.2, 1))
    colours = domain_colors(labels, (i, j))
    cross = labels[i] != labels[j]
    assert cross.any()
    assert np.all(np.any(colours[i[cross]] != colours[j[cross]], axis=1))
    # each domain has one colour
    for lab in np.unique(labels):
        assert len(np.unique(colours[labels == lab], axis=0)) == 1
    assert len(np.unique(colours, axis=0)) <= 5
    ax = plot_colony(col, color_by="domain", labels=labels, edges=(i, j))
    np.testing.assert_allclose(ax.collections[0].get_facecolors(), colours)


def test_three_dimensional_colony_is_drawn_in_projection():
    col = _random_colony(dim=3)
    verts = capsule_outlines(col)
    assert verts.shape == (col.n, 16, 2)
    p0, p1 = col.endpoints()
    dist = _distance_to_axis(verts, p0[:, None, :2], p1[:, None, :2])
    np.testing.assert_allclose(dist, 0.5, atol=1e-12)
    plot_colony(col)


def test_save_figure_writes_png_and_pdf(tmp_path):
    fig = colony_figure(_random_colony())
    assert [p.name for p in save_figure(fig, tmp_path / "png" / "colony")] == ["colony.png"]
    paths = save_figure(fig, tmp_path / "sub" / "colony_ct0.96", ("png", "pdf"))
    assert [p.name for p in paths] == ["colony_ct0.96.png", "colony_ct0.96.pdf"]
    with pytest.raises(InputError, match="formats"):
        save_figure(fig, tmp_path / "x", ("svg",))
    assert mpimg.imread(paths[0]).shape[0] > 100
    assert paths[1].read_bytes()[:4] == b"%PDF"


def test_analysis_figures_render(tmp_path):
    r = np.linspace(0.1, 8, 40)
    figs = {
        "g": radial_distribution_figure(r, 1 + np.exp(-r) * np.cos(6 * r), label="t = 1"),
        "c2": pair_correlation_figure(r, np.exp(-r / 3) - 0.2, zero_crossing=3 * np.log(5)),
        "sr": radial_order_figure(r, np.full(40, 2 / np.pi)),
        "eta": packing_figure(r, np.linspace(0.9, 0.5, 40)),
        "angle": contact_angle_figure(np.random.default_rng(0).uniform(size=500)),
    }
    col, labels = _patch_colony()
    figs["domains"] = colony_figure(col, color_by="domain", labels=labels)
    for name, fig in figs.items():
        assert isinstance(fig, Figure)
        for p in save_figure(fig, tmp_path / name):
            assert p.stat().st_size > 1000
    # overlaying into one axes
    ax = radial_distribution_figure(r, np.ones(40)).axes[0]
    radial_distribution_figure(r, 2 * np.ones(40), ax=ax)
    assert len(ax.lines) == 4  # two curves, two reference lines


def test_consensus_matrix_figure_applies_the_order():
    rng = np.random.default_rng(1)
    m = rng.uniform(size=(30, 30))
    m = (m + m.T) / 2
    order = rng.permutation(30)
    fig = consensus_matrix_figure(m, order)
    np.testing.assert_allclose(fig.axes[0].images[0].get_array(), m[np.ix_(order, order)])
    from scipy.sparse import csr_matrix
    fig = consensus_matrix_figure(csr_matrix(m))
    np.testing.assert_allclose(fig.axes[0].images[0].get_array(), m)


def test_viz_bad_input():
    col = _random_colony()
    with pytest.raises(InputError, match="color_by"):
        plot_colony(col, color_by="speed")
    with pytest.raises(InputError, match="labels"):
        plot_colony(col, color_by="domain")
    with pytest.raises(InputError, match="labels"):
        plot_colony(col, color_by="domain", labels=[0, 1])
    with pytest.raises(InputError, match="cmap"):
        plot_colony(col, cmap="no-such-map")
    with pytest.raises(InputError, match="matrix"):
        consensus_matrix_figure(np.ones((3, 4)))
    with pytest.raises(InputError, match="order"):
        consensus_matrix_figure(np.ones((3, 3)), [0, 0, 1])
    with pytest.raises(InputError, match="edges"):
        domain_colors([0, 1], ([0], [7]))


def test_large_colonies_are_rasterised_in_vector_output():
    col = _random_colony(n=50)
    assert not plot_colony(col).collections[0].get_rasterized()
    assert plot_colony(col, rasterized=True).collections[0].get_rasterized()
