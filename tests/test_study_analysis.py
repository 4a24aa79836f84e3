"""One study system (issue 24, item 4): the grey relational ranking as a named analysis step of
`vproto study` on any model and objectives, `--set`, and the air engine as a model of `vproto study`
(`vproto doe` is its preset: tests/test_air_engine_studies.py).

The reference of the analysis is an independent numpy transcription of the textbook formulas
(Deng's normalisation and coefficient; Xu et al.'s deviation from D* and projected grade), not
the library's `grey_relational`.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from vproto.cli import main
from vproto.errors import OptionError
from vproto.studies.air_engine_case import engine_case, flatten
from vproto.studies.analysis import GreyRelational, analysis_from_dict
from vproto.studies.study import plan_study, run_plan


def _deng(D: np.ndarray, larger: bool, w: np.ndarray, zeta: float = 0.5) -> np.ndarray:
    lo, hi = D.min(axis=0), D.max(axis=0)
    x = (D - lo) / (hi - lo) if larger else (hi - D) / (hi - lo)
    delta = 1.0 - x
    xi = (delta.min() + zeta * delta.max()) / (delta + zeta * delta.max())
    return xi @ (w / w.sum())


def _xu(D: np.ndarray, ref: np.ndarray, w: np.ndarray, zeta: float = 0.5) -> np.ndarray:
    delta = np.abs(1.0 - D / ref)
    xi = (delta.min() + zeta * delta.max()) / (delta + zeta * delta.max())
    return xi @ (w**2 / math.sqrt(float(np.sum(w**2))))


def _cases(D: np.ndarray, levels: np.ndarray, names=("a", "b", "c"), failed=()) -> list[dict]:
    out = []
    for i, (row, lv) in enumerate(zip(D, levels)):
        if i in failed:
            out.append({"id": f"c{i}", "values": {"x": lv[0], "y": lv[1]}, "results": {}, "status": "failed"})
        else:
            out.append({"id": f"c{i}", "values": {"x": lv[0], "y": lv[1]},
                        "results": dict(zip(names, map(float, row))), "status": "ok"})
    return out


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("maximize", [True, False])
def test_grey_relational_step_matches_the_formulas_on_random_studies(seed, maximize):
    rng = np.random.default_rng(seed)
    n = 9
    D = rng.uniform(0.5, 3.0, (n, 3)) * np.array([1.0, 100.0, 1e-3])  # three scales, both senses
    levels = np.array([[x, y] for x in (1.0, 2.0, 3.0) for y in (10.0, 20.0, 30.0)])
    w = rng.uniform(0.1, 1.0, 3)
    failed = {int(rng.integers(n))}
    cases = _cases(D, levels, failed=failed)
    ok = [i for i in range(n) if i not in failed]
    # Deng's form, weights scaled to sum 1
    a = GreyRelational(weights=tuple(w)).run(["x", "y"], cases, ["a", "b", "c"], maximize)
    expect = _deng(D[ok], maximize, w)
    assert a["grades"][next(iter(failed))] is None
    assert_allclose([a["grades"][i] for i in ok], expect, rtol=1e-13)
    assert a["best"] == ok[int(np.argmax(expect))]
    assert a["ranking"] == [ok[int(k)] for k in np.argsort(-expect, kind="stable")]
    # main effects of the grade: the mean grade of the ok cases at each level
    for f, col in (("x", 0), ("y", 1)):
        means = {lv: mean for lv, mean in a["main_effects"][f]}
        for lv in set(levels[ok, col]):
            sel = [k for k, i in enumerate(ok) if levels[i, col] == lv]
            assert_allclose(means[lv], float(np.mean(expect[sel])), rtol=1e-13)
        assert a["best_levels"][f] == max(means, key=means.get)
    # Xu's variant: a fixed target for the first objective, the best case's value for the others
    b = GreyRelational(weights=tuple(w), reference=(2.0, None, None), projection=True).run(
        ["x", "y"], cases, ["a", "b", "c"], maximize)
    best = D[ok].max(axis=0) if maximize else D[ok].min(axis=0)
    ref = np.array([2.0, best[1], best[2]])
    assert_allclose([b["grades"][i] for i in ok], _xu(D[ok], ref, w), rtol=1e-13)
    assert_allclose(b["reference_used"], ref, rtol=0)


def test_grading_a_subset_of_the_objectives_reports_the_others():
    rng = np.random.default_rng(7)
    D = rng.uniform(1.0, 2.0, (4, 3))
    cases = _cases(D, np.array([[1.0, 1.0], [1.0, 2.0], [2.0, 1.0], [2.0, 2.0]]))
    a = GreyRelational(objectives=("a", "c")).run(["x", "y"], cases, ["a", "b", "c"], True)
    assert a["objectives"] == ["a", "c"]
    assert_allclose(a["grades"], _deng(D[:, [0, 2]], True, np.ones(2)), rtol=1e-13)
    assert analysis_from_dict(GreyRelational(objectives=("a", "c")).to_dict()) == GreyRelational(objectives=("a", "c"))


@pytest.mark.parametrize("step, option", [
    (GreyRelational(weights=(1.0,)), "--weights"),
    (GreyRelational(weights=(1.0, -1.0)), "--weights"),
    (GreyRelational(reference=(1.0, 0.0)), "--reference"),
    (GreyRelational(objectives=("first_mode_hz", "nope")), "--grade"),
    (GreyRelational(zeta=0.0), "--zeta"),
])
def test_bad_analysis_options_stop_the_plan(step, option):
    with pytest.raises(OptionError, match=option.lstrip("-")):
        plan_study("i4_crank_damper", ["tuned_damper.damper_ring.tuning_ratio=0.8,1.0"],
                   objectives=["first_mode_hz", "max_twist_total_deg"], analysis=step)


@pytest.mark.cli
def test_study_cli_grades_a_drive_train_study(tmp_path, capsys):
    out = tmp_path / "s"
    rc = main(["study", "i4_crank_damper", "--vary", "tuned_damper.damper_ring.tuning_ratio=0.8,0.9,1.0",
               "tuned_damper.damper_ring.dynamic_magnifier=2,3,5", "--design", "taguchi",
               "--objective", "max_twist_deg.6", "max_twist_total_deg", "--analysis", "grey_relational",
               "--weights", "2", "1", "--out", str(out), "--quiet"])
    assert rc == 0
    text = capsys.readouterr().out
    assert "grey relational grade" in text
    res = json.loads((out / "results.json").read_text())
    D = np.array([[c["results"]["max_twist_deg.6"], c["results"]["max_twist_total_deg"]] for c in res["cases"]])
    grades = _deng(D, False, np.array([2.0, 1.0]))  # smaller twist is better: no --maximize
    assert_allclose(res["analysis"]["grades"], grades, rtol=1e-13)
    assert res["best"]["id"] == res["cases"][int(np.argmax(grades))]["id"]
    assert (out / "grey_relational.png").stat().st_size > 10_000
    assert res["counts"]["cases"] == 9  # L9 for two 3-level factors


@pytest.mark.cli
@pytest.mark.parametrize("argv, fragment", [
    (["--weights", "1"], "--analysis grey_relational"),
    (["--set", "tuned_damper.damper_ring.dynamic_magnifier=2,3"], "one value"),
    (["--set", "tuned_damper.damper_ring.tuning_ratio=0.9"], "each FIELD once"),
    (["--analysis", "grey_relational", "--reference", "x"], "'best'"),
])
def test_bad_study_options_are_one_line_errors(tmp_path, capsys, argv, fragment):
    rc = main(["study", "i4_crank_damper", "--vary", "tuned_damper.damper_ring.tuning_ratio=0.8,1.0",
               "--out", str(tmp_path / "s"), "--quiet", *argv])
    assert rc == 2
    err = capsys.readouterr().err
    assert fragment in err and "Traceback" not in err


def test_set_holds_a_value_in_every_case_and_enters_the_case_id(tmp_path):
    vary = ["tuned_damper.damper_ring.tuning_ratio=0.8,1.0"]
    plain = plan_study("i4_crank_damper", vary)
    held = plan_study("i4_crank_damper", vary, fixed=["tuned_damper.damper_ring.dynamic_magnifier=4"])
    assert all(p["changes"]["tuned_damper.damper_ring.dynamic_magnifier"] == 4 for p in held.params())
    from vproto.studies.doe import case_id

    assert {case_id(p) for p in plain.params()}.isdisjoint(case_id(p) for p in held.params())
    r = run_plan(held, tmp_path, progress=False, plots=False)
    assert r.held == {"tuned_damper.damper_ring.dynamic_magnifier": 4}
    # the held value is the one the case ran with: against the model file edited by hand
    text = (tmp_path / "m.toml")
    from vproto.assets import example_model

    src = example_model("i4_crank_damper").read_text()
    assert "dynamic_magnifier" in src
    edited = "\n".join('dynamic_magnifier = 4' if ln.strip().startswith("dynamic_magnifier") else ln
                       for ln in src.splitlines())
    text.write_text(edited + "\n")
    import shutil

    shutil.copytree(example_model("i4_crank_damper").parent / "pressure", tmp_path / "pressure")
    again = run_plan(plan_study(text, vary), tmp_path / "edited", progress=False, plots=False)
    assert_allclose(r.results("first_mode_hz"), again.results("first_mode_hz"), rtol=0)


# ------------------------------------------------------------------------------- the air engine

@pytest.fixture(scope="module")
def engine_study(tmp_path_factory):
    out = tmp_path_factory.mktemp("engine_study")
    plan = plan_study("air_engine", ["air_cylinder.cylinder.supply_pressure=0.8,1.0 MPa"],
                      objectives=["ideal_power_w", "mean_speed_rpm"], fixed=["air_engine_runs.duration=0.6 s"],
                      maximize=True)
    return plan, run_plan(plan, out, progress=False)


def test_the_air_engine_is_a_model_of_vproto_study(engine_study):
    from vproto.model.load import load_air_engine
    from vproto.assets import example_model

    plan, r = engine_study
    assert [c["status"] for c in r.cases] == ["ok", "ok"]
    # each case equals the engine run directly with the same values
    base = load_air_engine(example_model("air_engine"))
    for c, p in zip(r.cases, (0.8e6, 1.0e6)):
        e = base.replace(**{"supply.pressure": p, "settings.duration": 0.6})
        direct = engine_case(flatten(e), 0.6, until_steady=True)
        assert c["results"] == {"ideal_power_w": direct["ideal_power_w"], "mean_speed_rpm": direct["mean_speed_rpm"]}
    assert r.results("ideal_power_w")[1] > r.results("ideal_power_w")[0]  # more pressure, more power
    assert r.reference == {}


@pytest.mark.parametrize("vary, objective, fragment", [
    ("air_cylinder.cylinder.supply_pressure=0.6,0.8 MPa", "first_mode_hz", "an objective of an air-engine model"),
    ("air_valve.inlet.advance=0,5 deg", "ideal_power_w", "(the file has ['intake', 'exhaust'])"),
    ("air_cylinder.cylinder.supply_pressur=0.6,0.8 MPa", "ideal_power_w",
     "a field of [[air_cylinder]] 'cylinder', one of ["),
    ("supply.pressure=0.6,0.8 MPa", "ideal_power_w", "a table of the model file as the first part"),
])
def test_air_engine_study_errors_name_what_is_allowed(vary, objective, fragment):
    with pytest.raises(OptionError) as exc:
        plan_study("air_engine", [vary], objectives=[objective])
    assert fragment in str(exc.value)


def test_a_drive_train_refuses_the_air_engine_objectives():
    with pytest.raises(OptionError, match="an objective of a drive-train model"):
        plan_study("i4_crank", ["shaft.K1.stiffness=1e6,2e6"], objectives=["efficiency"])


def test_a_latin_hypercube_is_graded_and_ranked_without_main_effects(tmp_path):
    """Each case of a Latin hypercube has levels of its own: the grades and the ranking, no main effects
    (they need a design of levels) and no grey_relational.png."""
    plan = plan_study("i4_crank_damper", ["tuned_damper.damper_ring.tuning_ratio=0.8:1.0:5",
                                          "tuned_damper.damper_ring.dynamic_magnifier=2:5:4"], design="lhs", cases=6,
                      objectives=["max_twist_deg.6", "first_mode_hz"], analysis=GreyRelational())
    r = run_plan(plan, tmp_path, progress=False)
    a = r.analysis
    D = np.array([[c["results"]["max_twist_deg.6"], c["results"]["first_mode_hz"]] for c in r.cases])
    assert_allclose(a["grades"], _deng(D, False, np.ones(2)), rtol=1e-13)
    assert a["main_effects"] == {} and a["best_levels"] == {}
    assert r.best["id"] == r.cases[int(np.argmax(a["grades"]))]["id"]
    assert not (tmp_path / "grey_relational.png").exists() and (tmp_path / "main_effects.png").exists()
