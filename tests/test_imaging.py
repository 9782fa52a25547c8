"""Synthetic microscopy and the round trip (sessile.imaging; `sessile synth`, `segment`, `roundtrip`).

References: the Airy pattern's first zero (the first root of J1, scipy.special.jn_zeros),
direct FFT convolution (scipy.signal.fftconvolve), the independent capsule rasteriser of
tests/reference/capsule_raster.py, the Poisson and Gaussian moments of the camera model,
and hand-computed matchings.
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest
import tifffile
from scipy.signal import fftconvolve
from scipy.special import jn_zeros

from sessile.colony import Colony
from sessile.config import AnalysisConfig
from sessile.errors import InputError
from sessile.imaging.render import (
    ImagingParams, airy_intensity, airy_psf, block_mean, camera_noise, convolve_downsample, gaussian_psf,
    phase_contrast_psf, rasterise_capsules, render_frame,
)
from sessile.imaging.render import (
    LAYER_THICKNESS_D, _projected, defocus_layers, defocus_psf, defocus_radius_um, psf_kernel,
)
from sessile.imaging.roundtrip import (
    angle_error_deg, detection_scores, edge_scores, geometry_errors, match_labels, run_roundtrip,
)
from sessile.imaging.segment import EXTRA_HINT, segment_classical
from sessile.io.trajectory import write_colony

from cli_helpers import assert_one_line_error, run_cli

sys.path.insert(0, str(Path(__file__).parent / "reference"))
from capsule_raster import rasterise  # noqa: E402


# --------------------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def grown(tmp_path_factory):
    """A simulated 2D colony of 300 cells, as a trajectory file (default parameters)."""
    from sessile import load_config
    from sessile.simulation import Simulation
    from sessile.writers import TrajectoryOutput

    path = tmp_path_factory.mktemp("imaging") / "run.h5"
    sim = Simulation(load_config())
    sim.attach(TrajectoryOutput(str(path), interval=1.0))
    sim.run(until_cells=300, progress=False)
    return path


def _rods(n_side=4, length=4.0, spacing=(5.5, 2.0), angle=0.3, seed=0):
    """A small grid of separated rods [d] (not touching), with small random offsets."""
    rng = np.random.default_rng(seed)
    xs, th = [], []
    for a in range(n_side):
        for b in range(n_side):
            xs.append((a * spacing[0] + rng.uniform(-0.2, 0.2), b * spacing[1] + rng.uniform(-0.2, 0.2)))
            th.append(angle + rng.uniform(-0.05, 0.05))
    th = np.array(th)
    return Colony(x=np.array(xs), u=np.column_stack([np.cos(th), np.sin(th)]), length=np.full(len(xs), length))


# --------------------------------------------------------------------------- PSFs
@pytest.mark.parametrize("maker", [airy_psf, gaussian_psf, phase_contrast_psf])
def test_every_psf_sums_to_one_and_is_symmetric(maker):
    k = maker(0.02, 0.65, 1.45, 1.5)
    assert k.shape == (151, 151)
    assert k.sum() == pytest.approx(1.0, abs=1e-12)
    assert np.allclose(k, k[::-1, :]) and np.allclose(k, k.T)


def test_airy_first_zero_at_0_61_lambda_over_na():
    lam, na = 0.65, 1.45
    expected = jn_zeros(1, 1)[0] / (2 * np.pi) * lam / na  # 0.6098 lambda / NA
    assert expected == pytest.approx(0.61 * lam / na, rel=1e-3)
    assert airy_intensity(expected, lam, na) < 1e-12
    # the first minimum of the kernel's profile, on 5-nm pixels
    pixel = 0.005
    k = airy_psf(pixel, lam, na, 0.5)
    profile = k[k.shape[0] // 2, k.shape[1] // 2:]
    first_min = np.flatnonzero((profile[1:-1] < profile[:-2]) & (profile[1:-1] < profile[2:]))[0] + 1
    assert abs(first_min * pixel - expected) <= pixel
    assert profile[first_min] / profile[0] < 1e-4


def test_gaussian_psf_has_the_stated_width():
    lam, na, pixel = 0.65, 1.45, 0.01
    k = gaussian_psf(pixel, lam, na, 1.0)
    c = (np.arange(k.shape[0]) - k.shape[0] // 2) * pixel
    variance = float((k.sum(axis=0) * c ** 2).sum())
    assert np.sqrt(variance) == pytest.approx(0.21 * lam / na, rel=1e-3)


def test_phase_contrast_kernel_removes_the_ring_band():
    """Its transfer function is 1 at zero frequency and inside the pupil, ~0 in the phase
    ring's band, 0 beyond the pupil (the kernel's DFT, on a large padded grid)."""
    lam, na, pixel = 0.65, 1.45, 0.02
    k = phase_contrast_psf(pixel, lam, na, 6.0, ring_radius=0.6, ring_width=0.15)
    n = 2048
    otf = np.abs(np.fft.fft2(k, s=(n, n)))
    f = np.fft.fftfreq(n, d=pixel)  # [1/um]
    pupil = na / lam

    def at(radius):
        return otf[0, int(round(radius / (f[1] - f[0])))]

    # the kernel is cut at 6 um, so the transfer ripples by about 0.1 (Gibbs)
    assert otf[0, 0] == pytest.approx(1.0, abs=1e-9)
    assert at(0.3 * pupil) == pytest.approx(1.0, abs=0.1)
    assert at(0.8 * pupil) == pytest.approx(1.0, abs=0.1)
    assert max(at(0.5 * pupil), at(0.525 * pupil), at(0.55 * pupil)) < 0.15  # the ring band
    assert at(1.3 * pupil) < 0.05  # beyond the pupil


@pytest.mark.parametrize("s", [1, 2, 3])
def test_convolve_downsample_equals_fftconvolve_then_block_mean(s):
    rng = np.random.default_rng(s)
    obj = np.zeros((s * 61, s * 47), np.float32)
    obj[rng.integers(0, obj.shape[0], 80), rng.integers(0, obj.shape[1], 80)] = rng.random(80)
    obj[: s * 5] = 1.0  # touching the border: no wrap-around
    k = phase_contrast_psf(0.065 / s, 0.65, 1.45, 1.0)
    ref = block_mean(fftconvolve(obj.astype(np.float64), k, mode="same"), s)
    got = convolve_downsample(obj, k, s)
    assert got.shape == ref.shape == (61, 47)
    assert np.abs(got - ref).max() <= 2e-3 * np.abs(ref).max()


# --------------------------------------------------------------------------- rasterising
def test_rasteriser_matches_the_reference_rasteriser():
    rng = np.random.default_rng(3)
    n = 12
    centre = np.column_stack([rng.uniform(20, 180, n), rng.uniform(20, 130, n)])
    angle = rng.uniform(-np.pi, np.pi, n)
    length = rng.uniform(12, 40, n)
    width = 10.3
    # keep rods apart, so that no pixel is contested
    keep = [0]
    for k in range(1, n):
        if all(np.hypot(*(centre[k] - centre[j])) > (length[k] + length[j]) / 2 + width for j in keep):
            keep.append(k)
    centre, angle, length = centre[keep], angle[keep], length[keep]
    ref = rasterise((150, 200), centre, angle, length, width)
    axis = np.column_stack([np.cos(angle), np.sin(angle)])
    thick, labels = rasterise_capsules(centre, axis, (length - width) / 2, width / 2, (150, 200))
    assert len(keep) >= 4
    assert np.count_nonzero(labels != ref) <= 2  # pixels within rounding of the outline
    # the chord through the capsule on its axis is the diameter
    for k, (x, y) in enumerate(np.rint(centre).astype(int)):
        s = abs((x - centre[k, 0]) * -axis[k, 1] + (y - centre[k, 1]) * axis[k, 0])
        assert thick[y, x] == pytest.approx(2 * np.sqrt((width / 2) ** 2 - s ** 2), rel=1e-5)


def test_super_resolution_grid_is_centred_on_the_camera_pixels():
    centre, axis = np.array([[20.0, 15.0]]), np.array([[1.0, 0.0]])
    one, _ = rasterise_capsules(centre, axis, 6.0, 4.0, (30, 40), scale=1)
    four, _ = rasterise_capsules(centre, axis, 6.0, 4.0, (30, 40), scale=4)
    mean = block_mean(four, 4)
    ys, xs = np.nonzero(mean)
    w = mean[ys, xs]
    assert np.average(xs, weights=w) == pytest.approx(20.0, abs=1e-6)
    assert np.average(ys, weights=w) == pytest.approx(15.0, abs=1e-6)
    # the block means integrate the chord: the volume is the capsule's
    volume = np.pi * 4.0 ** 2 * 12.0 + 4.0 / 3.0 * np.pi * 4.0 ** 3
    assert mean.sum() == pytest.approx(volume, rel=0.01) and one.sum() == pytest.approx(volume, rel=0.05)


def test_3d_top_layer_hides_the_cell_below():
    upper = dict(x=[0.0, 0.0, 2.0], u=[1.0, 0.0, 0.0])
    lower = dict(x=[0.0, 0.0, 0.0], u=[0.0, 1.0, 0.0])
    hidden = dict(x=[0.3, 0.0, 1.0], u=[1.0, 0.0, 0.0])  # under the upper cell, shorter
    colony = Colony(x=np.array([upper["x"], lower["x"], hidden["x"]]),
                    u=np.array([upper["u"], lower["u"], hidden["u"]]), length=np.array([5.0, 5.0, 2.0]))
    frame = render_frame(colony, ImagingParams(), with_image=False)
    assert frame.visible.tolist() == [True, True, False]
    d = ImagingParams().diameter_px
    cx = int(round((0.0 - frame.origin[0]) * d))
    cy = int(round((frame.origin[1] - 0.0) * d))
    assert frame.labels[cy, cx] == 1  # the crossing belongs to the upper cell
    assert frame.labels[cy + int(2 * d), cx] == 2  # the lower cell's free end
    fluo = render_frame(colony, ImagingParams(modality="fluorescence"), with_image=False)
    assert np.array_equal(fluo.labels, frame.labels)  # the masks are the top layer in both modalities


# --------------------------------------------------------------------------- camera
def test_camera_noise_has_poisson_and_gaussian_moments():
    params = ImagingParams(photons=500.0, gain=2.0, read_noise=5.0, offset=100.0)
    counts = camera_noise(np.full((400, 500), 0.5), params, np.random.default_rng(0)).astype(np.float64)
    assert counts.mean() == pytest.approx(2.0 * 250.0 + 100.0, rel=2e-3)
    assert counts.var() == pytest.approx(4.0 * 250.0 + 25.0 + 1.0 / 12.0, rel=0.02)
    noiseless = ImagingParams(read_noise=0.0, photons=1e3)
    zero = camera_noise(np.zeros((50, 50)), noiseless, np.random.default_rng(0))
    assert zero.dtype == np.uint16 and np.all(zero == 100)
    big = camera_noise(np.full((4, 4), 1e3), ImagingParams(photons=1e3), np.random.default_rng(0))
    assert np.all(big == 65535)  # clipped to uint16


def test_rendering_is_deterministic_per_seed():
    colony = _rods()
    a = render_frame(colony, ImagingParams(), seed=7)
    b = render_frame(colony, ImagingParams(), seed=7)
    c = render_frame(colony, ImagingParams(), seed=8)
    assert np.array_equal(a.image, b.image) and np.array_equal(a.labels, b.labels)
    assert not np.array_equal(a.image, c.image) and np.array_equal(a.labels, c.labels)
    assert a.image.dtype == np.uint16 and a.labels.max() == colony.n and a.visible.all()


def test_phase_cells_are_dark_and_fluorescent_cells_bright():
    colony = _rods()
    for modality, sign in (("phase", -1), ("fluorescence", 1)):
        f = render_frame(colony, ImagingParams(modality=modality, read_noise=0.0), seed=0)
        inside = f.image[f.labels > 0].mean()
        outside = f.image[:10].mean()  # the margin
        assert sign * (inside - outside) > 0.3 * outside, modality


# --------------------------------------------------------------------------- segmentation
@pytest.mark.parametrize("modality,gradient", [("phase", 0.0), ("fluorescence", 0.0), ("phase", 0.4)])
def test_classical_segmenter_finds_rendered_cells(grown, modality, gradient):
    from sessile.io.trajectory import read_colony

    colony = read_colony(grown)
    params = ImagingParams(modality=modality, background_gradient=gradient)
    frame = render_frame(colony, params, seed=1)
    labels = segment_classical(frame.image, params.diameter_px, modality=modality)
    m = match_labels(frame.labels, labels)
    scores = detection_scores(m)
    assert scores["f1"] >= 0.95, scores
    assert np.median(m.iou) > 0.8


# --------------------------------------------------------------------------- scores
def test_match_labels_hand_computed():
    true = np.zeros((10, 12), np.int64)
    true[0:4, 0:4] = 1   # 16 px
    true[5:9, 0:4] = 2   # 16 px
    true[0:4, 6:10] = 3  # 16 px, missed
    pred = np.zeros_like(true)
    pred[0:3, 0:4] = 7   # 12 px inside label 1: IoU 12/16 = 0.75
    pred[5:9, 2:6] = 4   # 8 px on label 2, 16 px: IoU 8/24 < 0.5
    pred[9, 8:12] = 5    # a false positive
    m = match_labels(true, pred)
    assert m.true.tolist() == [1] and m.pred.tolist() == [7] and m.iou.tolist() == [0.75]
    s = detection_scores(m)
    assert (s["n_true"], s["n_segmented"], s["n_matched"]) == (3, 3, 1)
    assert s["precision"] == pytest.approx(1 / 3) and s["recall"] == pytest.approx(1 / 3)
    assert s["f1"] == pytest.approx(1 / 3)
    # IoU exactly 0.5 counts
    half = np.zeros_like(true)
    half[0:4, 0:2] = 1  # 8 of 16 px
    assert match_labels(true, half).true.tolist() == [1]
    with pytest.raises(InputError, match="threshold"):
        match_labels(true, pred, threshold=0.3)
    with pytest.raises(InputError, match="differs"):
        match_labels(true, pred[:5])


def test_edge_and_angle_scores_hand_computed():
    s = edge_scores([[0, 1], [1, 2], [2, 3]], [[1, 0], [2, 3], [0, 3], [1, 3]])
    assert s["edge_precision"] == pytest.approx(2 / 4) and s["edge_recall"] == pytest.approx(2 / 3)
    a = angle_error_deg([[1, 0], [1, 0], [0, 1]], [[np.cos(np.pi / 6), np.sin(np.pi / 6)], [-1, 0], [1, 0]])
    assert a == pytest.approx([30.0, 0.0, 90.0])


def test_geometry_errors_undo_the_image_origin():
    truth = Colony(x=[[10.0, 5.0], [12.0, 7.0]], u=[[1.0, 0.0], [0.0, 1.0]], length=[4.0, 3.0])
    origin = (8.0, 9.0)
    rec = Colony(x=[[12.0 - 8.0 + 0.1, 7.0 - 9.0], [10.0 - 8.0, 5.0 - 9.0 - 0.3]],
                 u=[[np.cos(0.02), np.sin(0.02)], [np.cos(0.1), np.sin(0.1)]], length=[3.2, 4.1])
    g = geometry_errors(truth, rec, [1, 0], [0, 1], origin)
    assert g["centre_error_median"] == pytest.approx(0.2)  # median of 0.1 and 0.3
    assert g["angle_error_median_deg"] == pytest.approx(np.degrees((0.1 + (np.pi / 2 - 0.02)) / 2))
    assert g["length_error_median"] == pytest.approx(0.15) and g["length_bias_median"] == pytest.approx(0.15)


# --------------------------------------------------------------------------- the round trip
def test_ground_truth_survives_the_round_trip(grown, tmp_path):
    rt = run_roundtrip(grown, tmp_path / "rt", config=AnalysisConfig(mappings=["linear"], ct=[0.96], repeats=3))
    table = rt.table.set_index("source")
    truth = table.loc["truth_masks"]
    assert truth["f1"] == 1.0 and truth["n_compared"] == 300
    assert truth["domain_nmi"] >= 0.95
    assert truth["centre_error_median"] < 0.02 and truth["angle_error_median_deg"] < 0.5
    assert truth["edge_precision"] > 0.97 and truth["edge_recall"] > 0.97
    seg = table.loc["classical"]
    assert seg["f1"] >= 0.95 and seg["domain_nmi"] >= 0.9
    for name in ("image.tif", "masks.tif", "synth.json", "segmented.tif", "truth_masks.h5", "recovered.h5",
                 "roundtrip.csv"):
        assert (tmp_path / "rt" / name).exists(), name
    record = json.loads((tmp_path / "rt" / "synth.json").read_text())
    assert record["diameter_px"] == pytest.approx(1.0 / 0.065) and record["seed"] == 0
    assert record["modality"] == "phase" and record["na"] == 1.45 and record["wavelength_um"] == 0.65


def test_cli_synth_segment_import(grown, tmp_path, capsys):
    out = tmp_path / "s"
    code, text, err = run_cli(capsys, "synth", grown, "--out", out, "--frames", "-2:", "--modality", "fluorescence",
                              "--seed", "3")
    assert code == 0, err
    image, masks = tifffile.imread(out / "image.tif"), tifffile.imread(out / "masks.tif")
    assert image.ndim == 3 and image.shape == masks.shape and image.dtype == np.uint16 and image.shape[0] == 2
    record = json.loads((out / "synth.json").read_text())
    assert record["seed"] == 3 and len(record["frames"]) == 2 and "2 frames" in text
    code, text, err = run_cli(capsys, "segment", out / "image.tif", "--out", out / "seg.tif")
    assert code == 0, err
    seg = tifffile.imread(out / "seg.tif")
    assert seg.shape == masks.shape and "fluorescence" in text  # read from the image's metadata
    code, _, err = run_cli(capsys, "import", "masks", out / "seg.tif", "--out", out / "seg.h5",
                           "--diameter-px", str(record["diameter_px"]))
    assert code == 0, err
    code, _, err = run_cli(capsys, "synth", grown, "--out", out)
    assert_one_line_error(code, err, "exists", "--overwrite")


def test_cli_roundtrip_writes_table_and_figure(grown, tmp_path, capsys):
    out = tmp_path / "r"
    code, text, err = run_cli(capsys, "roundtrip", grown, "--out", out, "--repeats", "2", "--oversample", "1")
    assert code == 0, err
    assert "truth_masks: F1 1.000" in text and "classical: F1" in text
    assert (out / "roundtrip.png").stat().st_size > 10_000
    import pandas as pd

    table = pd.read_csv(out / "roundtrip.csv")
    assert set(table["source"]) == {"truth_masks", "classical"}
    for column in ("precision", "recall", "f1", "centre_error_median", "angle_error_median_deg",
                   "length_error_median", "edge_precision", "edge_recall", "domain_nmi", "domains_true",
                   "domains_recovered"):
        assert column in table, column


# --------------------------------------------------------------------------- bad input
def _colony_3d(tmp_path) -> Path:
    path = tmp_path / "c3.h5"
    write_colony(path, Colony(x=[[0.0, 0.0, 0.5], [3.0, 0.0, 0.5]], u=[[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
                              length=[3.0, 3.0]))
    return path


def test_bad_input_one_line_exit_2(grown, tmp_path, capsys):
    c3 = _colony_3d(tmp_path)
    code, _, err = run_cli(capsys, "synth", c3, "--out", tmp_path / "a", "--modality", "fluorescence",
                           "--focus-um", "-1")
    assert_one_line_error(code, err, "--focus-um", "-1")
    code, _, err = run_cli(capsys, "synth", grown, "--out", tmp_path / "b", "--pixel-size", "0.5")
    assert_one_line_error(code, err, "--pixel-size", "0.5", "at least 3 px")
    code, _, err = run_cli(capsys, "synth", grown, "--out", tmp_path / "b", "--modality", "brightfield")
    assert_one_line_error(code, err, "--modality", "brightfield")
    code, _, err = run_cli(capsys, "synth", grown, "--out", tmp_path / "b", "--frame", "99")
    assert_one_line_error(code, err, "--frame", "99")
    code, _, err = run_cli(capsys, "synth", grown, "--out", tmp_path / "b", "--frames", "x:y")
    assert_one_line_error(code, err, "--frames", "x:y")
    code, _, err = run_cli(capsys, "synth", grown, "--out", tmp_path / "b", "--na", "-1")
    assert_one_line_error(code, err, "--na", "-1")
    code, _, err = run_cli(capsys, "synth", grown, "--out", tmp_path / "b", "--seed", "-1")
    assert_one_line_error(code, err, "--seed", "-1")
    rgb = tmp_path / "rgb.tif"
    tifffile.imwrite(rgb, np.zeros((40, 50, 3), np.uint8), photometric="rgb")
    code, _, err = run_cli(capsys, "segment", rgb, "--out", tmp_path / "m.tif")
    assert_one_line_error(code, err, "rgb.tif", "not grayscale")
    gray = tmp_path / "gray.tif"
    tifffile.imwrite(gray, np.full((40, 50), 100, np.uint16))
    for method, name in (("omnipose", "Omnipose"), ("cellpose", "Cellpose")):
        code, _, err = run_cli(capsys, "segment", gray, "--out", tmp_path / "m.tif", "--method", method)
        assert_one_line_error(code, err, f"--method {method}", f"{name} is not installed", EXTRA_HINT)
    code, _, err = run_cli(capsys, "segment", gray, "--out", tmp_path / "m.tif", "--method", "magic")
    assert_one_line_error(code, err, "--method", "magic")
    code, _, err = run_cli(capsys, "segment", gray, "--out", tmp_path / "m.tif", "--diameter-px", "2")
    assert_one_line_error(code, err, "--diameter-px", "3 px")
    code, _, err = run_cli(capsys, "segment", tmp_path / "missing.tif", "--out", tmp_path / "m.tif")
    assert_one_line_error(code, err, "missing.tif", "not found")
    code, _, err = run_cli(capsys, "roundtrip", grown, "--out", tmp_path / "r", "--method", "omnipose")
    assert_one_line_error(code, err, "--method omnipose", EXTRA_HINT)
    assert not (tmp_path / "r" / "image.tif").exists()  # refused before rendering


def test_imaging_params_refuse_bad_values():
    with pytest.raises(InputError, match="--oversample"):
        ImagingParams(oversample=1.5)
    with pytest.raises(InputError, match="--ring-width"):
        ImagingParams(ring_radius=0.3, ring_width=0.4)
    with pytest.raises(InputError, match="--background-gradient"):
        ImagingParams(background_gradient=1.5)
    with pytest.raises(InputError, match="--psf"):
        ImagingParams(psf="lorentz")


# --------------------------------------------------------------------------- 3D fluorescence
def _stacked(n_side=3, z=(0.5,)):
    """``_rods`` (2D) and the same rods lying flat in 3D, given the heights ``z`` [d] in turn."""
    flat = _rods(n_side)
    heights = np.resize(np.asarray(z, dtype=float), flat.n)
    u = np.column_stack([flat.u, np.zeros(flat.n)])
    return flat, Colony(x=np.column_stack([flat.x, heights]), u=u, length=flat.length)


def test_defocus_psf_sums_to_one_and_widens_as_geometric_defocus():
    lam, na, n, pixel = 0.65, 1.45, 1.515, 0.03
    # the disc's radius: |dz| NA / sqrt(n^2 - NA^2), the marginal ray's tan(asin(NA / n))
    assert defocus_radius_um(-0.8, na) == pytest.approx(0.8 * na / np.sqrt(n * n - na * na), rel=1e-12)
    with pytest.raises(InputError, match="--na: 1.6"):
        defocus_radius_um(0.5, 1.6)
    assert np.array_equal(defocus_psf(pixel, lam, na, 0.0, 1.0), airy_psf(pixel, lam, na, 1.0))
    widths = []
    for dz in (0.0, 0.1, 0.25, -0.25, 0.5, 1.0):
        for shape, maker in (("gaussian", gaussian_psf), ("airy", airy_psf)):
            k = defocus_psf(pixel, lam, na, dz, 1.0, shape)
            assert k.sum() == pytest.approx(1.0, abs=1e-12) and k.min() >= 0
            assert np.allclose(k, k[::-1, :]) and np.allclose(k, k.T)
            c = (np.arange(k.shape[0]) - k.shape[0] // 2) * pixel
            var = float((k.sum(axis=0) * c ** 2).sum())
            k0 = maker(pixel, lam, na, 1.0)
            c0 = (np.arange(k0.shape[0]) - k0.shape[0] // 2) * pixel
            var0 = float((k0.sum(axis=0) * c0 ** 2).sum())
            r = float(defocus_radius_um(dz, na))
            # variances add under convolution; a uniform disc of radius R has R^2 / 4 per axis
            assert var == pytest.approx(var0 + r * r / 4, rel=0.02, abs=2 * pixel ** 2), (shape, dz)
            if shape == "gaussian":
                widths.append((abs(dz), var))
    widths.sort()
    assert all(b[1] >= a[1] - 1e-12 for a, b in zip(widths, widths[1:]))
    assert widths[-1][1] > 10 * widths[0][1]


def test_defocused_layer_equals_direct_convolution_with_the_defocus_psf():
    """The render applies the disc by its analytic transfer function; the reference convolves
    the layer's density with the real-space kernel of defocus_psf (scipy.signal.fftconvolve)."""
    params = ImagingParams(modality="fluorescence", psf="gaussian")
    _, colony = _stacked(2, z=(0.5,))  # dz = 0.5 um: a disc of 1.66 um, 25 px
    shape, origin = (220, 260), (-6.0, 8.0)
    (dz, cells, image), = defocus_layers(colony, params, origin, shape, focus_um=0.0, separate=True)
    assert dz == pytest.approx(0.5) and len(cells) == colony.n
    centre, axis, half, _, _ = _projected(colony, origin, params.diameter_px)
    thick, _ = rasterise_capsules(centre, axis, half, 0.5 * params.diameter_px, shape)
    kernel = defocus_psf(params.pixel_size_um, params.wavelength_um, params.na, dz, params.psf_radius_um, "gaussian")
    ref = fftconvolve(thick.astype(np.float64) * params.pixel_size_um, kernel, mode="same")
    assert np.abs(image - ref).max() <= 5e-3 * ref.max()
    # the defocus kernel conserves the light: the image integrates the cells' volume [um px^2]
    assert image.sum() == pytest.approx(thick.sum() * params.pixel_size_um, rel=1e-3)


def test_in_focus_layer_equals_the_2d_render_and_light_is_conserved_across_layers():
    params = ImagingParams(modality="fluorescence", read_noise=0.0)
    flat, colony = _stacked(3, z=(0.5, 1.5, 0.5 + 3 * LAYER_THICKNESS_D))
    shape, origin = (330, 420), (-8.0, 12.0)
    layers = defocus_layers(colony, params, origin, shape, separate=True)
    assert [round(dz / LAYER_THICKNESS_D) for dz, _, _ in layers] == [0, 3, 4]
    focused = layers[0][2]
    cells = layers[0][1]
    centre, axis, half, _, _ = _projected(flat, origin, params.diameter_px)
    s = params.oversample
    thick, _ = rasterise_capsules(centre[cells], axis[cells], half[cells], 0.5 * params.diameter_px, shape, scale=s)
    ref = convolve_downsample(thick * np.float32(params.pixel_size_um), psf_kernel(params), s)
    assert np.abs(focused - ref).max() <= 1e-4 * ref.max()
    # each layer holds the same number of identical-size rods, so the same light, however blurred
    totals = np.array([img.sum() / len(c) for _, c, img in layers])
    assert totals == pytest.approx(totals[0], rel=2e-3)
    peaks = [img.max() for _, _, img in layers]
    assert peaks[0] > peaks[1] > peaks[2]  # the farther from focus, the more spread
    total = defocus_layers(colony, params, origin, shape)
    assert np.allclose(total, sum(img for _, _, img in layers), atol=1e-5 * total.max())


def test_3d_colony_in_the_focal_plane_renders_as_the_2d_colony():
    params = ImagingParams(modality="fluorescence")
    flat, colony = _stacked(4, z=(0.5,))
    a, b = render_frame(flat, params, seed=5), render_frame(colony, params, seed=5)
    assert np.array_equal(a.image, b.image) and np.array_equal(a.labels, b.labels)
    c = render_frame(colony, params, seed=5)
    assert np.array_equal(b.image, c.image)  # deterministic per seed
    # moving the focal plane d up defocuses the same colony: dimmer peaks, the same light
    sharp = ImagingParams(modality="fluorescence", read_noise=0.0, photons=1e4)
    blurred, focused = render_frame(colony, sharp, seed=5, focus_um=1.5), render_frame(colony, sharp, seed=5)
    assert np.array_equal(blurred.labels, focused.labels)
    assert blurred.image.max() < 0.8 * focused.image.max()
    assert blurred.image.astype(float).sum() == pytest.approx(focused.image.astype(float).sum(), rel=0.01)
    with pytest.raises(InputError, match="--focus-um"):
        render_frame(colony, sharp, focus_um=float("nan"))


def test_cli_synth_3d_fluorescence(tmp_path, capsys):
    c3 = _colony_3d(tmp_path)
    out = tmp_path / "f"
    code, text, err = run_cli(capsys, "synth", c3, "--out", out, "--modality", "fluorescence", "--focus-um", "0.8")
    assert code == 0, err
    record = json.loads((out / "synth.json").read_text())
    assert record["focus_um"] == 0.8 and record["dim"] == 3 and record["modality"] == "fluorescence"
    image = tifffile.imread(out / "image.tif")
    assert image.dtype == np.uint16 and image.shape == tifffile.imread(out / "masks.tif").shape
