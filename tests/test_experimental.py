"""Experimental-colony importers: CellProfiler output and plain CSV (sessile.io.experimental)."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from reference.experimental_reference import crossing_pairs, mean_contact_number, pair_distance_matrix
from sessile.colony import Colony
from sessile.errors import InputError
from sessile.io.cellprofiler import ID_STRIDE, nearest_axis_distances
from sessile.io.experimental import (
    EXAMPLE_K12_FILE, estimate_diameter_px, example_k12_path, read_cellprofiler, read_cellprofiler_frame,
    read_csv_colony,
)

SHARED_K12 = Path("/work/shared/data/k12-colony/K12_CP_output_tail.csv")
K12_FRAMES = {86: 290, 87: 328, 88: 356, 89: 409}


@pytest.fixture(scope="module")
def k12_table() -> pd.DataFrame:
    if not SHARED_K12.exists():  # the shipped copy holds the same rows
        return pd.read_csv(example_k12_path())
    return pd.read_csv(SHARED_K12)


@pytest.fixture(scope="module")
def k12_path() -> Path:
    return SHARED_K12 if SHARED_K12.exists() else example_k12_path()


def _frame(table: pd.DataFrame, image_number: int) -> pd.DataFrame:
    return table[table.ImageNumber == image_number]


def _write_cp(tmp_path, rows: pd.DataFrame, name="cp.csv") -> Path:
    path = tmp_path / name
    rows.to_csv(path, index=False)
    return path


# ----------------------------------------------------------------- orientation convention
ORIENTATION_CANDIDATES = {
    # image coordinates (X right, Y down); theta = AreaShape_Orientation in radians
    "from +X towards +Y": lambda th: (np.cos(th), np.sin(th)),
    "from +X towards -Y": lambda th: (np.cos(th), -np.sin(th)),
    "from +Y towards +X (scikit-image)": lambda th: (np.sin(th), np.cos(th)),
    "from +Y towards -X": lambda th: (-np.sin(th), np.cos(th)),
}


@pytest.mark.parametrize("image_number", [88, 89])
def test_orientation_convention_is_the_one_without_crossing_cells(k12_table, image_number):
    rows = _frame(k12_table, image_number)
    centre = rows[["AreaShape_Center_X", "AreaShape_Center_Y"]].to_numpy()
    theta = np.deg2rad(rows.AreaShape_Orientation.to_numpy())
    half = 0.5 * (rows.AreaShape_MaxFeretDiameter - rows.AreaShape_MinFeretDiameter).to_numpy()
    width = np.median(rows.AreaShape_MinFeretDiameter)
    crossings, too_close = {}, {}
    for name, convention in ORIENTATION_CANDIDATES.items():
        axis = np.column_stack(convention(theta))
        crossings[name] = crossing_pairs(centre, axis, half)
        # segmentation masks never overlap: axes of neighbours stay a mask width apart
        too_close[name] = int(np.triu(pair_distance_matrix(centre, axis, half) < width, 1).sum())
    right = "from +Y towards +X (scikit-image)"
    assert crossings[right] == 0 and too_close[right] == 0
    for name in ORIENTATION_CANDIDATES:
        if name != right:
            assert crossings[name] >= 10 and too_close[name] >= 50, (name, crossings[name], too_close[name])
    # and the importer uses the right one (after its y flip): no crossing axes in d units either
    colony = read_cellprofiler(SHARED_K12 if SHARED_K12.exists() else example_k12_path(), frame=image_number)
    assert crossing_pairs(colony.x, colony.u, 0.5 * (colony.length - 1.0)) == 0
    expected = np.column_stack(ORIENTATION_CANDIDATES[right](theta)) * [1.0, -1.0]
    np.testing.assert_allclose(np.abs(np.einsum("ij,ij->i", colony.u, expected)), 1.0, atol=1e-12)


def test_image_y_axis_is_flipped_so_the_colony_is_not_mirrored(tmp_path, k12_table):
    # Three cells: vertical (0 deg), horizontal (90 deg) and pointing right-and-down on
    # screen (45 deg in scikit-image's convention, from the downward row axis towards +X).
    rows = _frame(k12_table, 89).head(3).copy()
    rows["AreaShape_Center_X"] = [10.0, 40.0, 70.0]
    rows["AreaShape_Center_Y"] = [20.0, 20.0, 50.0]
    rows["AreaShape_Orientation"] = [0.0, 90.0, 45.0]
    rows["AreaShape_MaxFeretDiameter"] = 30.0
    rows["AreaShape_MinFeretDiameter"] = 6.0
    colony = read_cellprofiler(_write_cp(tmp_path, rows), diameter_px=8.0)
    np.testing.assert_allclose(colony.x, [[1.25, -2.5], [5.0, -2.5], [8.75, -6.25]])
    rodlike = np.abs(colony.u)
    np.testing.assert_allclose(rodlike, [[0, 1], [1, 0], [np.sqrt(0.5), np.sqrt(0.5)]], atol=1e-12)
    # right-and-down on screen is down-right in y-up coordinates too: u_x u_y < 0
    assert colony.u[2, 0] * colony.u[2, 1] < 0
    # the lower cell on screen (larger Y) is lower in y
    assert colony.x[2, 1] < colony.x[0, 1]
    # length: the mask's axis (MaxFeret - MinFeret = 24 px) plus caps of one diameter
    np.testing.assert_allclose(colony.length, (24.0 + 8.0) / 8.0)


# ----------------------------------------------------------------- length scale
def test_nearest_axis_distances_match_brute_force(k12_table):
    rows = _frame(k12_table, 88)
    frame = read_cellprofiler_frame(example_k12_path(), frame=88)
    fast = frame.nearest_axis_distance_px
    slow = pair_distance_matrix(frame.centre_px, frame.axis_px, frame.half_length_px).min(axis=1)
    np.testing.assert_allclose(fast, slow, rtol=1e-9, atol=1e-9)
    assert len(rows) == frame.n


def test_nearest_axis_distances_random_rods_match_brute_force():
    rng = np.random.default_rng(3)
    n = 150
    centre = rng.uniform(0, 40, size=(n, 2))
    angle = rng.uniform(0, np.pi, size=n)
    axis = np.column_stack([np.cos(angle), np.sin(angle)])
    half = rng.uniform(0.0, 4.0, size=n)
    half[::7] = 0.0  # some spheres
    slow = pair_distance_matrix(centre, axis, half).min(axis=1)
    np.testing.assert_allclose(nearest_axis_distances(centre, axis, half), slow, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("seed", range(20))
def test_nearest_axis_distances_of_sparse_rods_and_outliers_match_brute_force(seed):
    # sparse rods of very different lengths: a pair may be found only from one end's search
    rng = np.random.default_rng(seed)
    n = 40
    centre = rng.uniform(0, 200, size=(n, 2))
    centre[:5] += 1000.0  # a far-away group of outliers
    angle = rng.uniform(0, np.pi, size=n)
    axis = np.column_stack([np.cos(angle), np.sin(angle)])
    half = rng.uniform(0.0, 30.0, size=n) * (rng.uniform(size=n) < 0.3)
    slow = pair_distance_matrix(centre, axis, half).min(axis=1)
    fast = nearest_axis_distances(centre, axis, half)
    assert np.all(np.isfinite(fast))
    np.testing.assert_allclose(fast, slow, rtol=1e-9, atol=1e-9)


def test_diameter_of_a_lattice_of_parallel_rods_is_its_spacing():
    # 6 columns x 8 rows of vertical rods, side by side 7.7 px apart, rows 40 px apart
    spacing = 7.7
    gx, gy = np.meshgrid(np.arange(6) * spacing, np.arange(8) * 40.0)
    centre = np.column_stack([gx.ravel(), gy.ravel()])
    axis = np.tile([0.0, 1.0], (centre.shape[0], 1))
    half = np.full(centre.shape[0], 15.0)  # rows: 30 px axes, 10 px gaps between rows
    assert estimate_diameter_px(centre, axis, half) == pytest.approx(spacing, rel=1e-12)


@pytest.mark.parametrize("image_number", [88, 89])
def test_k12_diameter_comes_from_neighbour_spacing_not_mask_width(k12_table, image_number):
    rows = _frame(k12_table, image_number)
    d = read_cellprofiler_frame(example_k12_path(), frame=image_number).estimate_diameter_px()
    assert 7.3 < d < 7.9
    assert d > 1.3 * np.median(rows.AreaShape_MinorAxisLength)


@pytest.mark.parametrize("image_number", [88, 89])
def test_k12_contact_network_has_about_three_contacts_per_cell(image_number):
    colony = read_cellprofiler(example_k12_path(), frame=image_number)
    assert 2.5 < mean_contact_number(colony, 1.2) < 4.0
    # with d taken from the (thin) masks instead, hardly any cell would touch another
    rows = pd.read_csv(example_k12_path())
    thin = read_cellprofiler(example_k12_path(), frame=image_number,
                             diameter_px=float(np.median(_frame(rows, image_number).AreaShape_MinorAxisLength)))
    assert mean_contact_number(thin, 1.2) < 1.0


def test_k12_colony_analyses_cleanly_with_the_contact_network():
    contacts = pytest.importorskip("sessile.analysis.network.contacts")
    colony = read_cellprofiler(example_k12_path())
    colony.validate_finite()
    network = contacts.contact_network(colony, 1.2)
    assert network.contact_number.mean() == pytest.approx(mean_contact_number(colony, 1.2), rel=1e-12)
    assert np.all((network.angle >= 0) & (network.angle <= 1))
    communities = pytest.importorskip("sessile.analysis.detection.communities")
    order = pytest.importorskip("sessile.analysis.measures.order")
    whole = order.nematic_order(colony.u)
    for mapping in ("heaviside", "linear"):
        partitions = communities.detect_communities(network, mapping, ct=0.96, repeats=2, seed=0)
        for partition in partitions:
            assert partition.membership.shape == (colony.n,)
            assert 1 < partition.n_domains < colony.n
            assert -1.0 <= partition.quality <= 1.0
            # microdomains are more ordered than the colony as a whole
            assert order.domain_nematic_order(colony.u, partition.membership).weighted > whole


def test_diameter_px_override_scales_positions_and_lengths():
    frame = read_cellprofiler_frame(example_k12_path())
    colony = read_cellprofiler(example_k12_path(), diameter_px=10.0)
    np.testing.assert_allclose(colony.x[:, 0], frame.centre_px[:, 0] / 10.0)
    np.testing.assert_allclose(colony.x[:, 1], -frame.centre_px[:, 1] / 10.0)
    np.testing.assert_allclose(colony.length, (frame.feret_px - frame.width_px + 10.0) / 10.0)
    for bad in (0, -3.0, float("nan"), "wide"):
        with pytest.raises(InputError, match="diameter_px"):
            read_cellprofiler(example_k12_path(), diameter_px=bad)


# ----------------------------------------------------------------- frames, ids, lineage
def test_frame_defaults_to_the_last_and_can_be_chosen(k12_path):
    assert read_cellprofiler(k12_path).n == 409
    for image_number, n in K12_FRAMES.items():
        if k12_path == SHARED_K12 or image_number >= 88:
            assert read_cellprofiler(k12_path, frame=image_number).n == n
    assert read_cellprofiler(k12_path, frame=-1).n == 409
    assert read_cellprofiler(k12_path, frame=-2).n == 356


def test_missing_frame_lists_the_available_ones():
    with pytest.raises(InputError, match=r"frame 85 not found in column 'ImageNumber'; available frames: 86-89"):
        read_cellprofiler(example_k12_path(), frame=85)


def test_ids_and_parents_come_from_image_and_object_numbers():
    rows = _frame(pd.read_csv(example_k12_path()), 89)
    colony = read_cellprofiler(example_k12_path(), frame=89)
    np.testing.assert_array_equal(colony.id, 89 * ID_STRIDE + rows.ObjectNumber.to_numpy())
    pimg = rows.TrackObjects_ParentImageNumber_50.to_numpy()
    pobj = rows.TrackObjects_ParentObjectNumber_50.to_numpy()
    expected = np.where(pobj > 0, pimg * ID_STRIDE + pobj, -1).astype(np.int64)
    np.testing.assert_array_equal(colony.parent, expected)
    assert np.sum(colony.parent == -1) == 6  # the 0/0 rows
    # every parent is a cell of the previous frame, imported the same way
    previous = read_cellprofiler(example_k12_path(), frame=88)
    linked = colony.parent[colony.parent >= 0]
    assert np.isin(linked, previous.id).all()
    # divisions: two daughters share a mother
    assert np.unique(linked).size < linked.size


def test_parent_links_to_other_frames_become_minus_one(tmp_path):
    rows = _frame(pd.read_csv(example_k12_path()), 89).copy()
    rows.loc[rows.index[:4], "TrackObjects_ParentImageNumber_50"] = 80
    colony = read_cellprofiler(_write_cp(tmp_path, rows))
    assert np.all(colony.parent[:4] == -1) and np.all(colony.parent[4:10] >= 0)


def test_without_tracking_columns_parents_are_unknown(tmp_path):
    rows = pd.read_csv(example_k12_path())
    rows = rows.drop(columns=[c for c in rows.columns if c.startswith("TrackObjects")])
    colony = read_cellprofiler(_write_cp(tmp_path, rows))
    assert colony.n == 409 and np.all(colony.parent == -1)


# ----------------------------------------------------------------- bad CellProfiler input
def test_missing_column_is_named(tmp_path):
    rows = pd.read_csv(example_k12_path()).drop(columns=["AreaShape_MaxFeretDiameter"])
    with pytest.raises(InputError, match=r"cp\.csv: missing column 'AreaShape_MaxFeretDiameter'"):
        read_cellprofiler(_write_cp(tmp_path, rows))


def test_nan_coordinate_names_column_cell_and_line(tmp_path):
    rows = pd.read_csv(example_k12_path())
    k = int(np.flatnonzero((rows.ImageNumber == 89) & (rows.ObjectNumber == 12))[0])
    rows.loc[k, "AreaShape_Center_Y"] = np.nan
    with pytest.raises(InputError) as err:
        read_cellprofiler(_write_cp(tmp_path, rows))
    message = str(err.value)
    assert "'AreaShape_Center_Y'" in message and "NaN" in message
    assert f"line {k + 2}" in message and "ObjectNumber 12" in message and "ImageNumber 89" in message
    assert "\n" not in message
    # the other frame has no NaN and imports
    assert read_cellprofiler(_write_cp(tmp_path, rows), frame=88).n == 356


def test_non_numeric_value_is_named(tmp_path):
    rows = pd.read_csv(example_k12_path()).astype({"AreaShape_Orientation": object})
    rows.loc[rows.index[-1], "AreaShape_Orientation"] = "sideways"
    with pytest.raises(InputError, match=r"'AreaShape_Orientation' has a non-numeric value 'sideways' at line 1384"):
        read_cellprofiler(_write_cp(tmp_path, rows))


def test_empty_and_headerless_files_are_input_errors(tmp_path):
    empty = tmp_path / "empty.csv"
    empty.write_text("")
    with pytest.raises(InputError, match="empty.csv: the file is empty"):
        read_cellprofiler(empty)
    header_only = tmp_path / "header.csv"
    header_only.write_text("ImageNumber,ObjectNumber\n")
    with pytest.raises(InputError, match="no data rows"):
        read_cellprofiler(header_only)
    with pytest.raises(FileNotFoundError):
        read_cellprofiler(tmp_path / "nothing.csv")


# ----------------------------------------------------------------- shipped example
def test_shipped_example_is_frames_86_89_of_the_source_unchanged():
    shipped = example_k12_path()
    assert shipped.name == EXAMPLE_K12_FILE and shipped.is_file()
    assert shipped.stat().st_size < 800_000
    lines = shipped.read_text().splitlines()
    assert len(lines) == 1 + sum(K12_FRAMES.values())
    assert [sum(1 for row in lines[1:] if row.split(",", 1)[0] == str(f)) for f in K12_FRAMES] == list(K12_FRAMES.values())
    if SHARED_K12.exists():
        source = SHARED_K12.read_text().splitlines()
        assert lines[0] == source[0]
        assert lines[1:] == [row for row in source[1:] if row.split(",", 1)[0] in {str(f) for f in K12_FRAMES}]


def test_shipped_example_keeps_its_bsd_license_notice():
    data = example_k12_path().parent
    license_text = (data / "LICENSE").read_text()
    assert "BSD 3-Clause License" in license_text and "Copyright (c) 2022, Atiyeh Ahmadi" in license_text
    assert "DISCLAIMED" in license_text
    readme = (data / "README.md").read_text()
    assert "Copyright (c) 2022, Atiyeh Ahmadi" in readme and "Trackrefiner" in readme


def test_shipped_and_shared_copies_import_identically():
    if not SHARED_K12.exists():
        pytest.skip("shared K-12 data not present")
    for image_number in (88, 89):
        a = read_cellprofiler(example_k12_path(), frame=image_number)
        b = read_cellprofiler(SHARED_K12, frame=image_number)
        for name in ("id", "parent", "x", "u", "length"):
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name))


# ----------------------------------------------------------------- plain CSV
def _export_layout(colonies_by_frame: dict[int, Colony]) -> pd.DataFrame:
    """The table `sessile export --format csv` writes: frame, t, id, parent_id, x, y, ux, uy, length."""
    parts = []
    for frame, c in colonies_by_frame.items():
        part = {"frame": frame, "t": c.t, "id": c.id, "parent_id": c.parent}
        for k, name in enumerate("xyz"[: c.dim]):
            part[name] = c.x[:, k]
        for k, name in enumerate(["ux", "uy", "uz"][: c.dim]):
            part[name] = c.u[:, k]
        part["length"] = c.length
        parts.append(pd.DataFrame(part))
    return pd.concat(parts, ignore_index=True)


def _random_colony(n, dim=2, seed=0, t=0.0, first_id=0) -> Colony:
    rng = np.random.default_rng(seed)
    return Colony(x=rng.normal(scale=10, size=(n, dim)), u=rng.normal(size=(n, dim)),
                  length=rng.uniform(1.5, 4.0, n), id=np.arange(first_id, first_id + n),
                  parent=np.where(rng.random(n) < 0.3, -1, rng.integers(0, 50, n)), t=t)


@pytest.mark.parametrize("dim", [2, 3])
def test_csv_export_layout_imports_back_unchanged(tmp_path, dim):
    frames = {0: _random_colony(12, dim, seed=1, t=0.0), 5: _random_colony(30, dim, seed=2, t=1.25, first_id=12)}
    path = tmp_path / "export.csv"
    _export_layout(frames).to_csv(path, index=False)
    for frame, original in frames.items():
        back = read_csv_colony(path, frame=frame)
        for name in ("id", "parent", "x", "length"):
            np.testing.assert_array_equal(getattr(back, name), getattr(original, name), err_msg=name)
        np.testing.assert_array_equal(back.u, original.u)
        assert (back.t, back.dim, back.n) == (original.t, dim, original.n)
    assert read_csv_colony(path).n == 30  # default: last frame
    assert read_csv_colony(path, frame=-2).n == 12


def test_csv_angle_column_is_degrees_counterclockwise_from_x(tmp_path):
    path = tmp_path / "angles.csv"
    pd.DataFrame({"x": [0.0, 3.0, 6.0], "y": [0.0, 0.0, 1.0], "length": [2.0, 3.0, 4.0],
                  "angle": [0.0, 90.0, 30.0]}).to_csv(path, index=False)
    c = read_csv_colony(path)
    np.testing.assert_allclose(c.u, [[1, 0], [0, 1], [np.sqrt(3) / 2, 0.5]], atol=1e-15)
    np.testing.assert_array_equal(c.id, [0, 1, 2])
    np.testing.assert_array_equal(c.parent, [-1, -1, -1])
    assert c.t == 0.0 and c.dim == 2


def test_csv_ux_uy_win_over_angle_and_empty_parent_is_minus_one(tmp_path):
    path = tmp_path / "both.csv"
    path.write_text("id,parent_id,x,y,length,angle,ux,uy\n7,,0,0,2,0,0,2\n8,7,1,1,3,0,3,4\n")
    c = read_csv_colony(path)
    np.testing.assert_allclose(c.u, [[0, 1], [0.6, 0.8]])
    np.testing.assert_array_equal(c.parent, [-1, 7])


@pytest.mark.parametrize("drop, missing", [("x", "x"), ("length", "length"), ("uy", "uy")])
def test_csv_missing_column_is_one_line_naming_it(tmp_path, drop, missing):
    table = _export_layout({0: _random_colony(5)}).drop(columns=[drop])
    path = tmp_path / "cells.csv"
    table.to_csv(path, index=False)
    with pytest.raises(InputError) as err:
        read_csv_colony(path)
    assert f"missing column '{missing}'" in str(err.value) and "\n" not in str(err.value)


def test_csv_without_axis_columns_asks_for_angle_or_ux_uy(tmp_path):
    path = tmp_path / "noaxis.csv"
    path.write_text("x,y,length\n0,0,2\n")
    with pytest.raises(InputError, match=r"missing column 'angle'.*'ux' and 'uy'"):
        read_csv_colony(path)


def test_csv_nan_coordinate_names_column_and_line(tmp_path):
    table = _export_layout({0: _random_colony(5), 1: _random_colony(6, seed=4)})
    table.loc[8, "y"] = np.nan  # frame 1, its 4th row; file line 10
    path = tmp_path / "cells.csv"
    table.to_csv(path, index=False)
    with pytest.raises(InputError, match=r"cells\.csv: column 'y' is NaN or empty at line 10 \(id 3\)"):
        read_csv_colony(path)
    assert read_csv_colony(path, frame=0).n == 5


def test_csv_bad_frames_ids_times_and_lengths_are_input_errors(tmp_path):
    table = _export_layout({0: _random_colony(4), 2: _random_colony(4, seed=5)})
    path = tmp_path / "cells.csv"
    table.to_csv(path, index=False)
    with pytest.raises(InputError, match="frame 1 not found in column 'frame'; available frames: 0, 2"):
        read_csv_colony(path, frame=1)
    table.drop(columns=["frame"]).iloc[:4].to_csv(path, index=False)
    with pytest.raises(InputError, match="no 'frame' column"):
        read_csv_colony(path, frame=3)
    assert read_csv_colony(path, frame=-1).n == 4
    bad = table.iloc[:4].copy()
    bad.loc[1, "id"] = bad.loc[0, "id"]
    bad.to_csv(path, index=False)
    with pytest.raises(InputError, match="column 'id' repeats the value 0"):
        read_csv_colony(path)
    bad = table.iloc[:4].copy()
    bad.loc[2, "t"] = 9.0
    bad.to_csv(path, index=False)
    with pytest.raises(InputError, match="column 't' differs within one frame"):
        read_csv_colony(path)
    bad = table.iloc[:4].copy()
    bad.loc[3, "length"] = 0.0
    bad.to_csv(path, index=False)
    with pytest.raises(InputError, match="column 'length' must be positive, got 0.0 at line 5"):
        read_csv_colony(path)
    bad = table.iloc[:4].astype({"id": float})
    bad.loc[0, "id"] = 1.5
    bad.to_csv(path, index=False)
    with pytest.raises(InputError, match="column 'id' must hold integers, got 1.5 at line 2"):
        read_csv_colony(path)


def test_csv_3d_needs_uz(tmp_path):
    path = tmp_path / "three.csv"
    path.write_text("x,y,z,length,angle\n0,0,0,2,10\n")
    with pytest.raises(InputError, match="missing column 'ux'.*3D"):
        read_csv_colony(path)
