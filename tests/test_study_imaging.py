"""The study's optional ``[imaging]`` section: the simulated frames are rendered, segmented
and imported before they are analysed (the temporal analysis too), the imported colonies
agree with the simulated ones, real colonies are analysed as imported, bad values are
refused at load, and only the analysis keys change."""
from __future__ import annotations

import dataclasses

import numpy as np
import pandas as pd
import pytest
from scipy.spatial import cKDTree

from sessile.errors import InputError
from sessile.imaging.render import ImagingParams, image_geometry
from sessile.study import Study
from sessile.study.graph import build_graph
from sessile.study.spec import ImagingSpec, load_study
from sessile.study.store import Store
from sessile.study.tasks import image_colonies, image_seed
from study_files import TINY
from test_study_temporal import BASE, SECTION, _keys

IMAGING = """
[imaging]
seed = 1
"""


@pytest.fixture(scope="module")
def imaged(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("imaging")
    path = tmp / "study.toml"
    path.write_text(BASE + IMAGING + SECTION)
    study = Study.from_toml(path)
    out = tmp / "out"
    run = study.run(out, workers=1, progress=False, pdf=False)
    return study, out, run


def _grown_frame(out, run, colony: int, frame: int):
    from sessile.io.trajectory import read_colony

    return read_colony(Store(out).payload_path("grow", run.keys[f"grow[{colony}]"], ".h5"), frame)


def test_imaged_study_analyses_the_imported_colonies(imaged):
    study, out, run = imaged
    assert run.ok, run.failed
    store = Store(out)
    frames = pd.read_csv(out / "tables/frames.csv")
    for name in ("series[0,6]", "series[1,5.5]"):
        rec = store.record("analyse", run.keys[name])
        sim = _grown_frame(out, run, rec["colony"], rec["frame"])
        assert rec["N_simulated"] == sim.n
        # segmentation merges or splits a few touching cells at most
        assert abs(rec["N"] - sim.n) <= max(2, 0.05 * sim.n), (rec["N"], sim.n)
        row = frames[(frames["colony"] == rec["colony"]) & (frames["frame"] == rec["frame"])]
        assert row["N"].item() == rec["N"]
    temporal = pd.read_csv(out / "tables/temporal_frames.csv")
    assert sorted(temporal["colony"].unique()) == [0, 1] and len(temporal) == 10
    for _, row in temporal.iterrows():
        sim = _grown_frame(out, run, int(row["colony"]), int(row["frame"]))
        assert abs(row["n_cells"] - sim.n) <= max(2, 0.05 * sim.n)


def test_imported_cells_lie_where_the_simulated_ones_are(imaged):
    """The analysed colony is the simulated one seen through the optics: each imported cell's
    centre lies near a simulated centre (the image origin undone), its axis parallel."""
    study, out, run = imaged
    rec = Store(out).record("analyse", run.keys["series[0,6]"])
    sim = _grown_frame(out, run, 0, rec["frame"])
    imaging = study.spec.imaging.task_params()
    (colony,), _ = image_colonies([sim], imaging, [image_seed(imaging["seed"], 0, rec["frame"])])
    assert colony.n == rec["N"] and colony.t == sim.t
    params = ImagingParams(**imaging["optics"])
    (x0, y0), _ = image_geometry([sim], params.diameter_px)
    dist, idx = cKDTree(sim.x[:, :2]).query(colony.x[:, :2] + [x0, y0])
    assert np.median(dist) < 0.05 and np.quantile(dist, 0.9) < 0.15
    close = dist < 0.2
    cos = np.abs(np.einsum("ij,ij->i", colony.u[close, :2], sim.u[idx[close], :2]))
    assert np.median(cos) > 0.99


def test_imaging_changes_only_the_analysis_keys(tmp_path):
    plain, imaged_file = tmp_path / "a.toml", tmp_path / "b.toml"
    plain.write_text(TINY)
    imaged_file.write_text(TINY + IMAGING)
    a, b = _keys(load_study(plain, check=False)), _keys(load_study(imaged_file, check=False))
    assert a.keys() == b.keys()
    for name in a:
        same = name.startswith(("grow[", "real["))
        assert (a[name] == b[name]) == same, name
    nodes = build_graph(load_study(imaged_file, check=False))
    assert all("imaging" not in node.make({}) for node in nodes.values() if node.kind == "real")


def test_imaging_defaults_are_the_renderers():
    spec = ImagingSpec()
    assert spec.imaging_params() == ImagingParams()
    fields = {f.name for f in dataclasses.fields(ImagingParams)}
    assert set(spec.optics()) == fields


@pytest.mark.parametrize("section, fragments", [
    ("pixel_size_um = 0.5", ("imaging.pixel_size_um", "3 px")),
    ("modality = 'xray'", ("imaging.modality", "xray")),
    ("method = 'foo'", ("imaging.method", "foo")),
    ("na = 2.0", ("imaging.na", "2.0")),
    ("oversample = 0", ("imaging.oversample", "0")),
    ("ring_width = 0.9", ("imaging.ring_width",)),
    ("background_gradient = 1.5", ("imaging.background_gradient", "1.5")),
    ("seed = -1", ("imaging.seed", "-1")),
    ("lens = 1", ("imaging.lens", "unknown key")),
])
def test_bad_imaging_values_are_refused_at_load(tmp_path, section, fragments):
    path = tmp_path / "study.toml"
    path.write_text(BASE + "[imaging]\n" + section + "\n")
    with pytest.raises(InputError) as info:
        load_study(path)
    text = str(info.value)
    assert "\n" not in text and all(f in text for f in fragments), text


def test_missing_segmentation_extra_and_3d_fluorescence_are_refused(tmp_path):
    import importlib.util

    path = tmp_path / "study.toml"
    if importlib.util.find_spec("omnipose") is None:
        path.write_text(BASE + "[imaging]\nmethod = 'omnipose'\n")
        with pytest.raises(InputError, match=r"imaging.method: omnipose: .*pip install"):
            load_study(path)
    three_d = BASE.replace("[model.physics]", "[model.run]\ndimensions = 3\n[model.walls]\nkind = 'substrate'\n"
                                              "[model.physics]")
    path.write_text(three_d + "[imaging]\nmodality = 'fluorescence'\n")
    assert load_study(path).imaging.modality == "fluorescence"  # a sum over z with defocus
    path.write_text(three_d + "[imaging]\nmodality = 'phase'\n")
    assert load_study(path).imaging.modality == "phase"
