"""The extxyz export read by OVITO itself (optional: skipped when the `ovito` package from
PyPI is not installed; run once with ovito 3.17.2, see docs/file-format.md)."""
import importlib.util
import os

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from io_helpers import synthetic_colony
from sessile.io.export import orientation_angle, write_extxyz

if importlib.util.find_spec("ovito") is not None:
    os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")  # no screen needed
ovito_io = pytest.importorskip("ovito.io")


def test_ovito_reads_types_shapes_orientations_and_properties(tmp_path):
    from ovito.vis import ParticlesVis

    col = synthetic_colony(9, seed=3, t=0.5)
    labels = np.arange(9) % 3
    path = write_extxyz([(0, col)], tmp_path / "c.extxyz", domains={0: labels})
    pipeline = ovito_io.import_file(str(path))
    particles = pipeline.compute().particles
    assert particles.count == col.n
    assert [t.name for t in particles["Particle Type"].types] == ["Rod"]
    np.testing.assert_allclose(np.asarray(particles["Position"])[:, :2], col.x, atol=1e-6)
    shape = np.asarray(particles["Aspherical Shape"])
    np.testing.assert_allclose(shape[:, :2], 0.5)
    np.testing.assert_allclose(shape[:, 2], col.length - 1.0, rtol=1e-6)
    axes = Rotation.from_quat(np.asarray(particles["Orientation"])).apply([0.0, 0.0, 1.0])
    np.testing.assert_allclose(axes[:, :2], col.u, atol=1e-6)                    # body z along the cell axis
    np.testing.assert_allclose(np.asarray(particles["Velocity"])[:, :2], col.v, rtol=1e-6)
    np.testing.assert_allclose(np.asarray(particles["Angular Velocity"])[:, 2], col.omega.reshape(-1), rtol=1e-6)
    np.testing.assert_allclose(np.asarray(particles["theta"]), orientation_angle(col.u), atol=1e-6)
    np.testing.assert_array_equal(np.asarray(particles["Particle Identifier"]), col.id)
    np.testing.assert_array_equal(np.asarray(particles["domain"]), labels)
    # the one setting of docs/file-format.md: spherocylinders
    pipeline.source.data.particles.vis.shape = ParticlesVis.Shape.Spherocylinder
    assert pipeline.compute().particles.vis.shape == ParticlesVis.Shape.Spherocylinder
