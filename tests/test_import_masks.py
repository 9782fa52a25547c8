"""``sessile import masks``: label masks measured as rods, time-lapses tracked with lineage,
``sessile import cellprofiler --frames all``, and every bad input refused in one line.

The capsules come from the independent rasteriser in ``tests/reference/capsule_raster.py``.
Tolerances (measured bias in docs/microscopy.md; these bounds leave ~30 % headroom):

- centre within 0.5 px (pixel sampling of the width moves the centroid by up to half a pixel);
- axis within 2.5 degrees (8-px-wide rods; 1 degree from 12 px on);
- length in d within 0.12 d of the truth for widths of 12-20 px, 0.25 d for 8 px (a fixed
  pixel error is a larger fraction of a thinner cell), d = the true width given;
- width within 0.9 px;
- packed colony with a 1-px seam: d from the neighbour spacing within 6 % of the true width,
  lengths within 0.15 d with d given.
"""
from __future__ import annotations

import json
import math

import numpy as np
import pytest
import tifffile
from scipy.spatial import cKDTree
from skimage.measure import regionprops

from cli_helpers import assert_one_line_error, run_cli
from reference.capsule_raster import rasterise
from reference.growing_rows import growing_rows
from sessile.analysis.growth import growth_rate
from sessile.io.experimental import example_k12_path
from sessile.io.masks import capsule_width, measure_labels, natural_key, orientation_from_moments
from sessile.io.trajectory import Trajectory


def _capsules(widths=(8, 12, 16, 20), lengths_d=(2, 3, 5, 8), angles=(0, 45, -45, 90, 30, -60, 10), seed=1):
    rng = np.random.default_rng(seed)
    for w in widths:
        for ell in lengths_d:
            for ang in angles:
                length = ell * w
                size = int(length + 2 * w + 10)
                centre = np.array([size / 2 + rng.uniform(-0.5, 0.5), size / 2 + rng.uniform(-0.5, 0.5)])
                yield w, ell, ang, centre, rasterise((size, size), centre[None], np.deg2rad(ang), length, w)


def test_isolated_capsules_are_measured_as_rods():
    worst = {"centre": 0.0, "angle": 0.0, "length_d": 0.0, "width": 0.0}
    ellipse_bias = []
    for w, ell, ang, centre, image in _capsules():
        cells = measure_labels(image)
        assert cells.n == 1
        worst["centre"] = max(worst["centre"], float(np.hypot(*(cells.centre_px[0] - centre))))
        ax, ay = cells.axis_px[0]
        dang = (math.degrees(math.atan2(ay, ax)) - ang + 90.0) % 180.0 - 90.0
        worst["angle"] = max(worst["angle"], abs(dang))
        length_d = (cells.length_px[0] - cells.width_px[0] + w) / w
        worst["length_d"] = max(worst["length_d"], abs(length_d - ell) * (0.12 / 0.25 if w == 8 else 1.0))
        worst["width"] = max(worst["width"], abs(cells.width_px[0] - w))
        ellipse_bias.append((regionprops(image)[0].axis_major_length - ell * w) / w)
    assert worst["centre"] <= 0.5 and worst["angle"] <= 2.5, worst
    assert worst["length_d"] <= 0.12 and worst["width"] <= 0.9, worst
    # the fitted ellipse overestimates every rod, by 0.47 d on average: why it is not used
    assert np.mean(ellipse_bias) > 0.3 and min(ellipse_bias) > 0.05


@pytest.mark.parametrize("angle", [0.0, 45.0, -45.0, 90.0, -90.0])
def test_exact_angles_and_scikit_image_convention(angle):
    image = rasterise((120, 120), np.array([[60.2, 59.7]]), np.deg2rad(angle), 60.0, 12.0)
    cells = measure_labels(image)
    theta = regionprops(image)[0].orientation  # from the row axis towards +column
    assert np.allclose(cells.axis_px[0], [math.sin(theta), math.cos(theta)], atol=1e-12)
    ax, ay = cells.axis_px[0]
    dang = (math.degrees(math.atan2(ay, ax)) - angle + 90.0) % 180.0 - 90.0
    assert abs(dang) < 0.5


def test_orientation_formula_matches_regionprops_on_random_shapes():
    rng = np.random.default_rng(3)
    image = rng.integers(0, 6, (40, 40)).astype(np.uint16)
    for region in regionprops(image):
        r, c = region.coords[:, 0].astype(float), region.coords[:, 1].astype(float)
        r, c = r - r.mean(), c - c.mean()
        ours = orientation_from_moments(r @ r, c @ c, r @ c)
        assert float(ours) == pytest.approx(region.orientation, abs=1e-12)


def test_capsule_width_inverts_the_capsule_area():
    w = np.array([8.0, 12.0, 20.0])
    length = np.array([16.0, 60.0, 160.0])
    area = w * (length - w) + math.pi * w * w / 4
    assert np.allclose(capsule_width(length, area), w, rtol=1e-12)


def _packed(w, ell, angle_deg, seed=2, gap=1.0):
    rng = np.random.default_rng(seed)
    length = ell * w
    a = np.deg2rad(angle_deg)
    u = np.array([np.cos(a), np.sin(a)])
    n = np.array([-u[1], u[0]])
    centres = np.array([i * length * u + j * w * n + (0.5 * length * u if j % 2 else 0)
                        for i in range(-1, 2) for j in range(-2, 3)])
    size = int(2 * (np.abs(centres).max() + length) + 20)
    centres = centres + size / 2 + rng.uniform(-0.5, 0.5, 2)
    return rasterise((size, size), centres, a, length, w, gap=gap)


@pytest.mark.parametrize("w,ell,angle", [(12, 2, 0), (12, 4, 45), (16, 8, 90), (20, 3, -45), (12, 5, -30)])
def test_touching_cells_with_a_one_pixel_seam(tmp_path, capsys, w, ell, angle):
    path = tmp_path / "packed.tif"
    tifffile.imwrite(path, _packed(w, ell, angle).astype(np.uint16))
    code, out, err = run_cli(capsys, "import", "masks", path, "--out", tmp_path / "c.h5")
    assert code == 0, err
    source = json.loads(Trajectory(tmp_path / "c.h5").attrs["source"])
    assert source["diameter_from"] == "neighbour axis spacing"
    assert abs(source["diameter_px"] - w) <= 0.06 * w
    code, out, err = run_cli(capsys, "import", "masks", path, "--out", tmp_path / "g.h5", "--diameter-px", w)
    with Trajectory(tmp_path / "g.h5") as traj:
        colony = traj[0]
    assert colony.n == 15
    assert np.all(np.abs(colony.length - ell) <= 0.15), colony.length


def test_coordinates_y_up_and_axis_sense(tmp_path, capsys):
    # two rods: the upper one (row 20) tilted down-right in the image (+30 degrees towards +Y)
    image = rasterise((100, 120), np.array([[40.0, 20.0], [60.0, 70.0]]), np.deg2rad([30.0, 0.0]), 40.0, 10.0)
    tifffile.imwrite(tmp_path / "two.tif", image.astype(np.uint8))
    code, _, err = run_cli(capsys, "import", "masks", tmp_path / "two.tif", "--out", tmp_path / "two.h5",
                           "--diameter-px", 10)
    assert code == 0, err
    with Trajectory(tmp_path / "two.h5") as traj:
        c = traj[0]
    upper = int(np.argmin(np.abs(c.x[:, 0] - 4.0)))
    assert c.x[upper, 1] > c.x[1 - upper, 1]  # y points up: the upper rod has the larger y
    assert c.x[upper] == pytest.approx([4.0, -2.0], abs=0.05)
    assert c.u[upper, 0] * c.u[upper, 1] < 0  # down-right in the image is down-right with y up
    assert abs(abs(math.degrees(math.atan2(c.u[upper, 1], c.u[upper, 0]))) - 30.0) < 1.5 or \
        abs(abs(math.degrees(math.atan2(c.u[upper, 1], c.u[upper, 0]))) - 150.0) < 1.5


def test_label_rules_are_applied_and_reported(tmp_path, capsys):
    centres = np.array([[40.0, 30.0], [100.0, 30.0], [40.0, 80.0], [100.0, 80.0], [160.0, 80.0]])
    image = rasterise((120, 200), centres, np.zeros(5), 40.0, 12.0)
    image[28:31, 38:41] = 0                    # a hole in cell 1
    image[70:90, 168:172] = 0                  # cell 5 cut in two: pieces, the larger kept
    image[5:8, 5:8] = 9                        # a 9-px fragment
    image[100:120, 190:200] = 11               # a label touching the border
    cells = measure_labels(image)
    r = cells.report
    assert (r.holes, r.pieces, r.fragments, r.border) == (1, 1, 1, 1)
    assert set(cells.label.tolist()) == {1, 2, 3, 4, 5}
    whole = measure_labels(rasterise((120, 200), centres, np.zeros(5), 40.0, 12.0))
    assert cells.area_px[0] == whole.area_px[0]  # the hole was filled
    assert cells.length_px[4] < whole.length_px[4] - 10  # only the larger piece is measured
    assert measure_labels(image, keep_border=True).n == 6
    assert measure_labels(image, min_area_px=5).n == 6
    tifffile.imwrite(tmp_path / "rules.tif", image.astype(np.uint16))
    code, out, err = run_cli(capsys, "import", "masks", tmp_path / "rules.tif", "--out", tmp_path / "r.h5")
    assert code == 0, err
    line = [ln for ln in out.splitlines() if ln.startswith("labels:")]
    # the default fragment threshold: a quarter of the median area of the six labels
    median = np.median(np.concatenate([cells.area_px, [9, 200]]))
    assert r.min_area_px == pytest.approx(0.25 * median)
    assert line == [f"labels: 1 fragments below {0.25 * median:.3g} px dropped, 1 touching the border (dropped), "
                    "1 in several pieces (largest piece kept), 1 with holes (filled)"]


def test_pocket_between_cells_is_not_a_hole():
    # three cells around a background pocket: the pocket belongs to no single label
    image = np.zeros((30, 30), dtype=np.uint8)
    image[5:25, 5:12] = 1
    image[5:12, 12:25] = 2
    image[12:25, 15:25] = 3
    image[15:25, 12:15] = 3
    assert measure_labels(image, min_area_px=0).report.holes == 0


def _truth_check(traj, truth, d):
    """Every tracked cell is the same true cell as its tracked predecessor, or a daughter whose
    tracked parent is its true mother; returns (cells checked, daughters checked)."""
    checked = daughters = 0
    prev = None
    for k, tr in enumerate(truth):
        c = traj[k]
        dist, j = cKDTree(tr["centre"]).query(np.column_stack([c.x[:, 0] * d, -c.x[:, 1] * d]))
        assert dist.max() < 1.0
        tracked = dict(zip(tr["id"][j].tolist(), c.id.tolist()))
        parent = dict(zip(c.id.tolist(), c.parent.tolist()))
        if prev is not None:
            for true_id, true_parent in zip(tr["id"].tolist(), tr["parent"].tolist()):
                me = tracked[true_id]
                if true_id in prev:
                    assert me == prev[true_id], (k, true_id)
                else:
                    assert me not in prev.values() and parent[me] == prev[true_parent], (k, true_id)
                    daughters += 1
                checked += 1
        prev = tracked
    return checked, daughters


@pytest.mark.parametrize("seed", [0, 1])
def test_shuffled_time_lapse_recovers_lineage(tmp_path, capsys, seed):
    images, truth = growing_rows(n_rows=4, n_cells=4, frames=7, seed=seed)
    tifffile.imwrite(tmp_path / "lapse.tif", np.stack(images).astype(np.uint16), photometric="minisblack")
    code, out, err = run_cli(capsys, "import", "masks", tmp_path / "lapse.tif", "--out", tmp_path / "t.h5",
                             "--frame-interval", 5, "--diameter-px", 11)
    assert code == 0, err
    with Trajectory(tmp_path / "t.h5") as traj:
        assert len(traj) == 7
        checked, daughters = _truth_check(traj, truth, 11.0)
        assert checked > 100 and daughters >= 20
        lineage = traj.lineage()
        true_divisions = sum(len(set(tr["parent"][~np.isin(tr["id"], prev["id"])].tolist()))
                             for prev, tr in zip(truth, truth[1:]))
        assert int(lineage["division_time"].notna().sum()) == true_divisions
        born = lineage[lineage["parent"] >= 0]
        assert len(born) == 2 * true_divisions and np.all(born["birth_time"] > 0)
        t = [f["t"] for f in traj.frames_info()]
        n = [f["n"] for f in traj.frames_info()]
        assert t == [5.0 * k for k in range(7)]
        slope = np.polyfit(t, np.log(n), 1)[0]
        assert growth_rate(traj) == pytest.approx(slope, rel=1e-9)


def test_folder_in_natural_order_equals_the_stack(tmp_path, capsys):
    import skimage.io

    images, truth = growing_rows(n_rows=2, n_cells=3, frames=4, seed=5)
    folder = tmp_path / "frames"
    folder.mkdir()
    for k, image in enumerate(images):  # 1, 2, ... 10: natural order differs from the lexical one
        skimage.io.imsave(folder / f"mask_{[1, 2, 10, 11][k]}.png", image.astype(np.uint16), check_contrast=False)
    (folder / "notes.txt").write_text("not a frame")
    assert sorted(["mask_10.png", "mask_2.png", "mask_1.png"], key=natural_key) == \
        ["mask_1.png", "mask_2.png", "mask_10.png"]
    tifffile.imwrite(tmp_path / "stack.tif", np.stack(images).astype(np.uint16), photometric="minisblack")
    for src, out in ((folder, "f.h5"), (tmp_path / "stack.tif", "s.h5")):
        code, _, err = run_cli(capsys, "import", "masks", src, "--out", tmp_path / out, "--diameter-px", 11)
        assert code == 0, err
    with Trajectory(tmp_path / "f.h5") as a, Trajectory(tmp_path / "s.h5") as b:
        assert len(a) == len(b) == 4
        for k in range(4):
            assert np.array_equal(a[k].id, b[k].id) and np.allclose(a[k].x, b[k].x)
        _truth_check(a, truth, 11.0)


def test_seg_npy_masks_are_read(tmp_path, capsys):
    image = rasterise((80, 120), np.array([[40.0, 30.0], [80.0, 50.0]]), np.zeros(2), 40.0, 10.0)
    np.save(tmp_path / "img_seg.npy", {"masks": image.astype(np.uint16), "filename": "img.png",
                                       "flows": [np.zeros((2, 3))], "est_diam": 10.0}, allow_pickle=True)
    code, out, err = run_cli(capsys, "import", "masks", tmp_path / "img_seg.npy", "--out", tmp_path / "s.h5",
                             "--diameter-px", 10)
    assert code == 0, err
    with Trajectory(tmp_path / "s.h5") as traj:
        assert traj[0].n == 2 and np.allclose(np.sort(traj[0].length), [4.0, 4.0], atol=0.1)


class _Evil:
    def __reduce__(self):
        return (print, ("this must never run",))


def _bad_inputs(tmp_path):
    good = rasterise((60, 80), np.array([[40.0, 30.0]]), np.zeros(1), 30.0, 10.0)
    (tmp_path / "text.png").write_text("no image here")
    rgb = np.stack([good.astype(np.uint8)] * 3, axis=-1)
    tifffile.imwrite(tmp_path / "rgb.tif", rgb, photometric="rgb")
    import skimage.io

    skimage.io.imsave(tmp_path / "rgb.png", rgb, check_contrast=False)
    tifffile.imwrite(tmp_path / "float.tif", good.astype(np.float32))
    tifffile.imwrite(tmp_path / "empty.tif", np.zeros((60, 80), dtype=np.uint16))
    tifffile.imwrite(tmp_path / "a.tif", good.astype(np.uint16))
    tifffile.imwrite(tmp_path / "b.tif", np.pad(good, 2).astype(np.uint16))
    tifffile.imwrite(tmp_path / "whole.tif", np.stack([good] * 3).astype(np.uint16), photometric="minisblack")
    data = (tmp_path / "whole.tif").read_bytes()
    (tmp_path / "truncated.tif").write_bytes(data[: len(data) // 2])
    (tmp_path / "corrupt.tif").write_bytes(data[:8] + b"\xff" * 64 + data[72:])
    np.save(tmp_path / "list_seg.npy", np.array([1, 2, 3]))
    np.save(tmp_path / "nomasks_seg.npy", {"flows": [1]}, allow_pickle=True)
    np.save(tmp_path / "floatmasks_seg.npy", {"masks": good.astype(float)}, allow_pickle=True)
    with open(tmp_path / "evil_seg.npy", "wb") as fh:
        np.lib.format.write_array(fh, np.array({"masks": _Evil()}, dtype=object), allow_pickle=True)
    (tmp_path / "emptydir").mkdir()
    return [
        (["text.png"], "text.png: cannot read the image"),
        (["rgb.tif"], "RGB"),
        (["rgb.png"], "RGB"),
        (["float.tif"], "float32 image, not integer labels"),
        (["empty.tif"], "empty mask"),
        (["a.tif", "b.tif"], "differs from the first frame"),
        (["truncated.tif"], "cannot read the TIFF"),
        (["corrupt.tif"], "cannot read the TIFF"),
        (["list_seg.npy"], "not a Cellpose/Omnipose _seg.npy dict"),
        (["nomasks_seg.npy"], "no 'masks' entry"),
        (["floatmasks_seg.npy"], "'masks' is a float64 array"),
        (["evil_seg.npy"], "builtins.print"),
        (["missing.tif"], "file not found"),
        (["emptydir"], "holds no mask images"),
        (["a.csv"], "not a label image"),
    ]


def test_every_bad_input_is_one_line_and_writes_nothing(tmp_path, capsys):
    (tmp_path / "a.csv").write_text("x,y\n")
    for names, fragment in _bad_inputs(tmp_path):
        out = tmp_path / "out.h5"
        code, stdout, err = run_cli(capsys, "import", "masks", *[tmp_path / n for n in names], "--out", out)
        assert_one_line_error(code, err, fragment)
        assert "this must never run" not in stdout
        assert not out.exists() and not (tmp_path / "out.h5.partial").exists(), names
    good = tmp_path / "a.tif"
    for option, value, fragment in (("--diameter-px", "-3", "diameter_px"), ("--frame-interval", "0", "frame_interval"),
                                    ("--pixel-size", "nan", "--pixel-size"), ("--min-area", "-1", "min_area_px")):
        code, _, err = run_cli(capsys, "import", "masks", good, "--out", tmp_path / "o.h5", option, value)
        assert_one_line_error(code, err, fragment)
        assert not (tmp_path / "o.h5").exists()


def test_k12_all_frames_with_trackobjects_lineage(tmp_path, capsys):
    import pandas as pd

    out = tmp_path / "k12.h5"
    code, stdout, err = run_cli(capsys, "import", "cellprofiler", example_k12_path(), "--frames", "all",
                                "--frame-interval", 3, "--out", out)
    assert code == 0, err
    table = pd.read_csv(example_k12_path())
    numbers = sorted(table.ImageNumber.unique())
    image_col = next(c for c in table.columns if c.startswith("TrackObjects_ParentImageNumber"))
    object_col = image_col.replace("ParentImageNumber", "ParentObjectNumber")
    divisions = 0
    with Trajectory(out) as traj:
        assert numbers == [86, 87, 88, 89] and len(traj) == 4  # the bundled table holds ImageNumber 86-89
        assert [f["n"] for f in traj.frames_info()] == [int((table.ImageNumber == f).sum()) for f in numbers]
        assert [f["t"] for f in traj.frames_info()] == [0.0, 3.0, 6.0, 9.0]
        assert np.all(traj[0].parent == -1)  # frame 86's parents (frame 85) are not in the table
        for k in range(1, len(numbers)):
            before, now = table[table.ImageNumber == numbers[k - 1]], table[table.ImageNumber == numbers[k]]
            linked = now[(now[image_col] == numbers[k - 1]) & (now[object_col] > 0)]
            children = linked.groupby(object_col).size()
            divisions += int((children >= 2).sum())
            a, b = traj[k - 1], traj[k]
            # a mother with one child continues under its id; with two or more, it divided
            ids_a = dict(zip(before.ObjectNumber, a.id))
            ids_b = dict(zip(now.ObjectNumber, b.id))
            par_b = dict(zip(now.ObjectNumber, b.parent))
            for obj, mother in zip(linked.ObjectNumber, linked[object_col]):
                if children[mother] == 1:
                    assert ids_b[obj] == ids_a[mother]
                else:
                    assert par_b[obj] == ids_a[mother] and ids_b[obj] == numbers[k] * 1_000_000 + obj
        lineage = traj.lineage()
        assert divisions > 0
        assert int(lineage["division_time"].notna().sum()) == divisions
        counts = [int((table.ImageNumber == f).sum()) for f in numbers]  # ln N(t): least-squares slope
        assert growth_rate(traj) == pytest.approx(np.polyfit([0.0, 3.0, 6.0, 9.0], np.log(counts), 1)[0])
    code, _, err = run_cli(capsys, "import", "cellprofiler", example_k12_path(), "--frames", "some",
                           "--out", tmp_path / "x.h5")
    assert_one_line_error(code, err, "--frames", "'some'")
    assert not (tmp_path / "x.h5").exists()


def test_imported_time_lapse_is_an_ordinary_trajectory(tmp_path, capsys):
    images, _ = growing_rows(n_rows=3, n_cells=3, frames=3, seed=7)
    tifffile.imwrite(tmp_path / "lapse.tif", np.stack(images).astype(np.uint16), photometric="minisblack")
    h5 = tmp_path / "t.h5"
    assert run_cli(capsys, "import", "masks", tmp_path / "lapse.tif", "--out", h5, "--frame-interval", 5)[0] == 0
    code, out, err = run_cli(capsys, "info", h5)
    assert code == 0 and "frames: 3" in out, err
    code, _, err = run_cli(capsys, "export", h5, "--format", "csv", "--out", tmp_path / "t.csv")
    assert code == 0, err
    code, _, err = run_cli(capsys, "analyze", h5, "--out", tmp_path / "an", "--repeats", 2)
    assert code == 0, err
    import pandas as pd

    summary = pd.read_csv(tmp_path / "an" / "summary.csv")
    assert summary["generation"].notna().all() and summary["t"].iloc[0] == 10.0
