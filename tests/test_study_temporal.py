"""The study's optional ``[temporal]`` section: a tiny study with it runs, writes the temporal
tables, figures and reported claims; its tables equal a direct call of
:mod:`sessile.analysis.temporal`; bad values are refused at load; and a study without the
section keeps every task key and the claims of before."""
from __future__ import annotations

import hashlib
import math
import tomllib

import numpy as np
import pandas as pd
import pytest
import tomli_w

from cli_helpers import assert_one_line_error, run_cli
from sessile.errors import InputError
from sessile.study import Study
from sessile.study.claims import REPORTED, claim_lifetime_grows, claim_persistence_grows, evaluate_claims
from sessile.study.graph import build_graph
from sessile.study.spec import load_study
from sessile.study.store import task_key
from sessile.study.tables import COLUMNS, TEMPORAL_TABLES
from study_files import TINY

#: Two colonies to generation 6, one sweep and two series frames, no real colony; the
#: temporal section follows generations 4 to 6 (five frames) at three omegas.
BASE = """
real = []
[model]
preset = "thesis"
[model.physics]
drag = 2.0
[ensemble]
colonies = 2
seed = 3
until_generation = 6.0
[frames]
generations = [6.0]
nmi_generation = 6.0
snapshots = [6.0]
series_from = 5.5
series_step = 0.5
[sweep]
mappings = ["linear"]
ct = [0.96]
repeats = 1
resamples = 0
resample_ct = []
consensus_ct = 0.96
[series]
mappings = ["linear"]
ct = [0.96]
repeats = 1
"""
SECTION = """
[temporal]
omega = [0.0, 0.0075, 0.05]
from_generation = 4.0
"""
OMEGAS = [0.0, 0.0075, 0.05]


@pytest.fixture(scope="module")
def temporal(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("temporal")
    path = tmp / "study.toml"
    path.write_text(BASE + SECTION)
    study = Study.from_toml(path)
    out = tmp / "out"
    run = study.run(out, workers=1, progress=False, pdf=False)
    return study, out, run


def test_study_with_temporal_writes_its_tables_figures_and_reported_claims(temporal):
    study, out, run = temporal
    assert run.ok, run.failed
    assert sorted(n for n in run.computed if n.startswith("temporal[")) == ["temporal[0]", "temporal[1]"]
    for name in TEMPORAL_TABLES:
        table = pd.read_csv(out / "tables" / f"{name}.csv")
        assert set(COLUMNS[name]) <= set(table.columns), name
        assert sorted(table["colony"].unique()) == [0, 1]
    sweep = pd.read_csv(out / "tables/temporal_sweep.csv")
    assert sorted(sweep["omega"].unique()) == OMEGAS
    assert (sweep.groupby("colony")["recommended"].sum() == 1).all()
    frames = pd.read_csv(out / "tables/temporal_frames.csv")
    assert sorted(frames["generation"].round(6).unique()) == [4.0, 4.5, 5.0, 5.5, 6.0]
    for stem in ("temporal_omega_sweep", "temporal_lifetimes"):
        assert (out / "figures" / f"{stem}.png").stat().st_size > 1000
    claims = pd.read_csv(out / "claims.csv")
    reported = claims[claims["claim"].str.startswith("[reported]")]
    assert len(reported) == 2
    assert reported["expected"].str.startswith(REPORTED).all()
    persistence = reported[reported["claim"].str.contains("persistence grows with omega")].iloc[0]
    assert persistence["value"] == pytest.approx(1.0) and persistence["holds"]  # 0 at omega = 0, then grows
    life = reported[reported["claim"].str.contains("lifetime grows")].iloc[0]
    if math.isfinite(life["value"]):
        assert bool(life["holds"]) == (life["value"] > 0)
    else:
        assert life["detail"].startswith("no data") and not life["holds"]
    assert "temporal_omega_sweep" in (out / "report.html").read_text()


def test_temporal_tables_equal_the_analysis_called_directly(temporal):
    """The task's rows against sessile.analysis.temporal on the same trajectory frames."""
    from sessile.analysis.temporal import omega_sweep, prepare_frames, recommend_omega, temporal_domains
    from sessile.io.trajectory import Trajectory
    from sessile.study.store import Store

    study, out, run = temporal
    record = Store(out).record("temporal", run.keys["temporal[0]"])
    grow = Store(out).payload_path("grow", run.keys["grow[0]"], ".h5")
    with Trajectory(grow) as traj:
        colonies = [traj.frame(k) for k in record["frames"]]
        lineage = traj.lineage()
    data = prepare_frames(colonies, frames=record["frames"], lineage=lineage, mapping="linear", ct=0.96,
                          contact_distance=study.spec.analysis.contact_distance)
    direct = omega_sweep(data, OMEGAS, seed=study.spec.analysis.seed, threshold=0.3)
    rows = pd.read_csv(out / "tables/temporal_sweep.csv").query("colony == 0")
    np.testing.assert_allclose(rows["persistence"], direct["persistence"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(rows["quality"], direct["quality"], rtol=0, atol=1e-12)
    chosen = recommend_omega(direct)
    assert rows.loc[rows["recommended"], "omega"].item() == chosen == record["omega"]
    result = temporal_domains(data, omega=chosen, seed=study.spec.analysis.seed)
    life = pd.read_csv(out / "tables/temporal_lifetimes.csv").query("colony == 0")
    expect = result.lifetimes(0.3)
    rate = study.spec.model_config_for().growth.rate
    np.testing.assert_allclose(life["lifetime"], expect["lifetime"] * rate / math.log(2), rtol=1e-12)
    np.testing.assert_array_equal(life["domain"], expect["domain"])
    events = pd.read_csv(out / "tables/temporal_events.csv").query("colony == 0")
    assert events["event"].tolist() == result.events(0.3)["event"].tolist()
    # the frames' generations are g = t alpha / ln 2 of the trajectory's frame times
    frames = pd.read_csv(out / "tables/temporal_frames.csv").query("colony == 0")
    np.testing.assert_allclose(frames["generation"], [c.t * rate / math.log(2) for c in colonies], rtol=1e-12)


def test_rerun_is_cached_and_redraw_checks_the_temporal_tables(temporal, tmp_path):
    import shutil

    study, out, _ = temporal
    again = Study.from_toml(out / "study.toml").run(out, workers=1, progress=False, pdf=False)
    assert again.computed == [] and again.products_cached
    copy = tmp_path / "copy"
    shutil.copytree(out, copy)
    Study.from_toml(copy / "study.toml").redraw(copy, pdf=False)
    (copy / "tables/temporal_lifetimes.csv").write_text("broken\n")
    with pytest.raises(InputError, match="temporal_lifetimes.csv"):
        Study.from_toml(copy / "study.toml").redraw(copy, pdf=False)


# ----------------------------------------------------------------------------- absent section
def _keys(spec) -> dict:
    """Every node's key, with stand-in grow and real records (so the keys do not depend on a
    run, and not on the model Config, which only the grow keys hold)."""
    recs, out = {}, {}
    for name, node in build_graph(spec).items():
        params = node.make({d: recs[d] for d in node.deps})
        out[name] = task_key(node.kind, params)
        if node.kind == "grow":
            recs[name] = {"key": f"grow-{params['colony']}", "colony": params["colony"],
                          "frames": [{"frame": k, "generation": 0.5 * k, "N": int(2 * 2 ** (0.5 * k))}
                                     for k in range(41)]}
        elif node.kind == "real":
            recs[name] = {"N": 500}
    return out


#: blake2b of the sorted (name, key) pairs of the default study's analysis and real nodes as
#: :func:`_keys` makes them, from the study code before the optional sections existed. A
#: change here means every stored study recomputes its analyses.
DEFAULT_ANALYSIS_KEYS = "0513650d3b1f121cbc83757983387aeb"


def _digest(keys: dict) -> str:
    pairs = sorted((n, k) for n, k in keys.items() if not n.startswith("grow["))
    return hashlib.blake2b(repr(pairs).encode(), digest_size=16).hexdigest()


def test_default_study_keeps_its_task_keys():
    keys = _keys(load_study(None, check=False))
    assert len(keys) == 154 and not any(n.startswith("temporal[") for n in keys)
    assert _digest(keys) == DEFAULT_ANALYSIS_KEYS


def test_the_section_adds_temporal_nodes_and_changes_no_other_key(tmp_path):
    plain, with_section = tmp_path / "a.toml", tmp_path / "b.toml"
    plain.write_text(TINY)
    with_section.write_text(TINY + SECTION.replace("from_generation = 4.0", ""))
    a, b = _keys(load_study(plain, check=False)), _keys(load_study(with_section, check=False))
    assert {n: k for n, k in b.items() if not n.startswith("temporal[")} == a
    assert sorted(n for n in b if n.startswith("temporal[")) == ["temporal[0]", "temporal[1]"]
    assert "temporal" not in load_study(plain, check=False).settings()
    assert load_study(plain, check=False).to_toml() == Study.from_toml(plain).spec.to_toml()


def test_claims_without_the_section_are_unchanged(temporal):
    """The claims of the tables without the temporal settings are the study's claims without
    the two reported rows, byte for byte in the other columns."""
    study, out, _ = temporal
    settings = study.spec.settings()
    with_rows = evaluate_claims(study.results, settings)
    without = evaluate_claims(study.results, {k: v for k, v in settings.items() if k != "temporal"})
    assert len(with_rows) == len(without) + 2
    pd.testing.assert_frame_equal(with_rows.iloc[:len(without)].reset_index(drop=True), without)


# ----------------------------------------------------------------------------- reported claims
def _lifetimes(gens, lifetimes) -> dict:
    n = len(gens)
    return {"temporal_lifetimes": pd.DataFrame({
        "colony": ["0"] * n, "generation_first": gens, "lifetime": lifetimes,
        "left_censored": [False] * n, "right_censored": [False] * (n - 1) + [True]})}


@pytest.mark.parametrize("lifetimes, rho", [([0.25, 0.5, 1.0, 1.5, 2.0, 9.0], 1.0),
                                            ([2.0, 1.5, 1.0, 0.5, 0.25, 9.0], -1.0)])
def test_lifetime_claim_ranks_the_median_of_each_birth_generation(lifetimes, rho):
    # birth generations 4, 4.5, 5, 5.5, 6 (rounded to the half grid), one exact lifetime each
    # (the median), and a censored sixth domain alone at 6.5 whose median is not estimable:
    # a strictly monotone relation has Spearman rho = +-1 exactly
    tables = _lifetimes([4.0, 4.49, 5.0, 5.51, 6.0, 6.5], lifetimes)
    row = claim_lifetime_grows(tables, {"temporal": {"mapping": "linear", "ct": 0.96}}, {})
    assert row["value"] == pytest.approx(rho) and row["holds"] == (rho > 0)
    assert row["expected"].startswith(REPORTED) and "6 domains born inside the window (1 outlived it" in row["detail"]
    assert "g 6.5: > 9" in row["detail"]


#: Planted domains: (birth, death) generation, observed through the window [3.5, 6]. Those
#: born at 4, 4.5 and 5 have true median lifetimes 0.5, 0.75 and 0.9; the long-lived ones
#: outlive the window. Three domains born at 3 die at 5.9: present in the first frame, their
#: birth is unknown, and counted as born at 3.5 (median 2.4) they would make rho -0.2.
PLANTED_WINDOW = (3.5, 6.0)
PLANTED = ([(3.0, 5.9)] * 3
           + [(4.0, 4.0 + x) for x in (0.25, 0.5, 0.5, 1.0, 3.0)]
           + [(4.5, 4.5 + x) for x in (0.5, 0.75, 0.75, 2.0, 2.0)]
           + [(5.0, 5.0 + x) for x in (0.25, 0.25, 0.9, 3.0, 3.0)])


def _planted_lifetimes() -> dict:
    w0, w1 = PLANTED_WINDOW
    birth, death = np.array(PLANTED).T
    first, last = np.maximum(birth, w0), np.minimum(death, w1)
    return {"temporal_lifetimes": pd.DataFrame({
        "colony": ["0"] * len(PLANTED), "generation_first": first, "generation_last": last, "lifetime": last - first,
        "left_censored": birth <= w0, "right_censored": death >= w1})}


def test_planted_lifetimes_recover_their_medians_despite_censoring():
    from sessile.study.claims import temporal_median_lifetimes, temporal_survival

    tables = _planted_lifetimes()
    born, survival = temporal_survival(tables)
    assert len(born) == 15 and int((~born["observed"]).sum()) == 5
    medians = temporal_median_lifetimes(survival)
    np.testing.assert_allclose(medians.to_numpy(), [0.5, 0.75, 0.9], rtol=1e-12)
    assert medians.index.tolist() == [4.0, 4.5, 5.0]
    # generation 5 by hand: 2 of 5 die at 0.25 (S = 3/5), 1 of 3 at 0.9 (S = 2/5), 2 censored at 1
    g5 = survival[survival["birth_generation"] == 5.0]
    np.testing.assert_allclose(g5["survival"], [0.6, 0.4, 0.4], rtol=1e-12)
    assert g5["censored"].tolist() == [0, 0, 2]
    row = claim_lifetime_grows(tables, {"temporal": {"mapping": "linear", "ct": 0.96}}, {})
    assert row["value"] == pytest.approx(1.0) and row["holds"]
    assert "g 4: 0.5, g 4.5: 0.75, g 5: 0.9" in row["detail"]
    unknown_birth = tables["temporal_lifetimes"].assign(left_censored=False)
    row = claim_lifetime_grows({"temporal_lifetimes": unknown_birth}, {}, {})
    assert row["value"] == pytest.approx(-0.2)
    # the domains born and dead inside the window alone rank generation 5 lowest
    closed = born[born["observed"]]
    assert closed.groupby("birth_generation")["lifetime"].median().idxmin() == 5.0


def test_lifetimes_figure_draws_one_kaplan_meier_curve_per_birth_generation():
    from sessile.study.figures import _Context, fig_temporal_lifetimes

    ax = fig_temporal_lifetimes(_Context(tables=_planted_lifetimes(), settings={})).axes[0]
    curves = [line for line in ax.lines if not line.get_label().startswith("_")]
    assert [line.get_label() for line in curves] == ["g = 4 (5)", "g = 4.5 (5)", "g = 5 (5)"]
    x, y = curves[2].get_data()
    np.testing.assert_allclose(x, [0.0, 0.25, 0.9, 1.0])
    np.testing.assert_allclose(y, [1.0, 0.6, 0.4, 0.4])
    dots = [line.get_xdata()[0] for line in ax.lines if line.get_marker() == "o"]
    np.testing.assert_allclose(dots, [0.5, 0.75, 0.9])
    crosses = [line for line in ax.lines if line.get_marker() == "+"]
    assert sum(len(line.get_xdata()) for line in crosses) == 3  # censoring times: 2.0 (g 4), 1.5, 1.0


def test_lifetime_claim_without_estimable_medians_is_missing_data():
    from sessile.study.claims import MissingData

    tables = _planted_lifetimes()
    tables["temporal_lifetimes"]["right_censored"] = True
    with pytest.raises(MissingData, match="fewer than two birth generations"):
        claim_lifetime_grows(tables, {}, {})
    tables["temporal_lifetimes"]["left_censored"] = True
    with pytest.raises(MissingData, match="no temporal domain was born"):
        claim_lifetime_grows(tables, {}, {})


def test_persistence_claim_ranks_the_ensemble_mean_against_omega():
    sweep = pd.DataFrame({"colony": ["0", "0", "0", "1", "1", "1"], "omega": [0.0, 0.01, 0.1] * 2,
                          "persistence": [0.0, 0.8, 0.7, 0.0, 0.6, 0.9], "recommended": [False, True, False] * 2})
    row = claim_persistence_grows({"temporal_sweep": sweep}, {}, {})
    # means 0, 0.7, 0.8: increasing, rho = 1
    assert row["value"] == pytest.approx(1.0) and row["holds"]
    sweep["persistence"] = [0.9, 0.5, 0.1, 0.9, 0.5, 0.1]
    assert claim_persistence_grows({"temporal_sweep": sweep}, {}, {})["value"] == pytest.approx(-1.0)


# ----------------------------------------------------------------------------- bad values
@pytest.mark.parametrize("section, fragments", [
    ("omega = [-1.0]", ("temporal.omega", "-1")),
    ("omega = []", ("temporal.omega", "at least one")),
    ("omega = [0.01, nan]", ("temporal.omega",)),
    ("ct = 1.5", ("temporal.ct", "1.5")),
    ("mapping = 'foo'", ("temporal.mapping", "foo")),
    ("from_generation = 7.0", ("temporal.from_generation", "beyond the run")),
    ("from_generation = 6.0", ("temporal", "at least two")),
    ("step = 0.3", ("temporal.step", "0.3")),
    ("threshold = 0", ("temporal.threshold", "0")),
    ("frames = 3", ("temporal.frames", "unknown key")),
])
def test_bad_temporal_values_are_refused_at_load(tmp_path, section, fragments):
    path = tmp_path / "study.toml"
    path.write_text(BASE + "[temporal]\n" + section + "\n")
    with pytest.raises(InputError) as info:
        load_study(path)
    text = str(info.value)
    assert "\n" not in text and all(f in text for f in fragments), text


def test_bad_temporal_section_exits_2_and_writes_nothing(tmp_path, capsys):
    data = tomllib.loads(BASE)
    data["temporal"] = {"omega": [-0.5]}
    path = tmp_path / "study.toml"
    path.write_text(tomli_w.dumps(data))
    out = tmp_path / "out"
    code, _, err = run_cli(capsys, "study", path, "--out", out, "--workers", "1", "-q")
    assert_one_line_error(code, err, "temporal.omega", "-0.5")
    assert not out.exists()
