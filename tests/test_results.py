"""The one result protocol: every result kind saves, loads back exactly, writes finite JSON and plots.

For each kind a small real result is produced (lumped modes and a short sweep of
the I4, a few simulated cycles with their order analysis, a run-up, a misfire,
a time-vs-sweep comparison, a motor start of the compressor, a short air-engine
run), then ``save`` -> ``load`` must give the same fields (arrays bit for bit,
labels, tuples, nested results and descriptions, ``meta``), ``to_json`` must be
JSON without NaN or Infinity, and ``plot()`` a matplotlib Figure.
"""

from __future__ import annotations

import dataclasses
import json
import math
import subprocess
import sys

import numpy as np
import pytest

import vproto
from vproto.model.air_engine_machine import air_engine_of
from vproto.results import (
    AirEngineResult, Comparison, Misfire, ModalResult, OrderResult, Result, RunUp, ScenarioResult, SimResult,
    ParamStudyResult, SweepResult, load_result, read_header,
)

pytestmark = pytest.mark.mujoco


def assert_same(a, b, where="result"):
    """Field by field: arrays equal bit for bit (same dtype and shape), everything else ==."""
    if dataclasses.is_dataclass(a) and not isinstance(a, type):
        assert type(a) is type(b), where
        for f in dataclasses.fields(a):
            if f.init:
                assert_same(getattr(a, f.name), getattr(b, f.name), f"{where}.{f.name}")
    elif isinstance(a, np.ndarray):
        assert isinstance(b, np.ndarray), where
        assert a.dtype == b.dtype and a.shape == b.shape, where
        np.testing.assert_array_equal(a, b, err_msg=where)
    elif isinstance(a, dict):
        assert isinstance(b, dict) and list(a) == list(b), where
        for k in a:
            assert_same(a[k], b[k], f"{where}[{k!r}]")
    elif isinstance(a, (list, tuple)):
        assert type(a) is type(b) and len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b)):
            assert_same(x, y, f"{where}[{i}]")
    elif isinstance(a, float) and math.isnan(a):
        assert isinstance(b, float) and math.isnan(b), where
    else:
        assert a == b and type(a) is type(b), f"{where}: {a!r} != {b!r}"


# ------------------------------------------------------------------------------- the results
@pytest.fixture(scope="module")
def i4():
    return vproto.load("i4_crank")


@pytest.fixture(scope="module")
def sim(i4):
    return vproto.simulate(i4, vproto.SimConfig(rpm=3000.0, cycles=4))


@pytest.fixture(scope="module")
def sweep(i4):
    return vproto.sweep(i4, np.arange(1000.0, 3001.0, 500.0))


@pytest.fixture(scope="module")
def orders(i4, sim):
    return vproto.order_analysis(sim, i4, discard=1)


@pytest.fixture(scope="module")
def crank_studies(i4, sim, sweep, orders):
    from vproto.studies.crank import run_up

    ru = run_up(i4, 2000.0, 2400.0, 0.15, orders=(4, 6))
    # a misfire and a time-vs-sweep comparison from real runs, kept short (the studies' own runs are long)
    bad = vproto.simulate(i4, vproto.SimConfig(rpm=3000.0, cycles=4, misfire=(i4.cylinders[0].name,)))
    mf = Misfire(machine_name=i4.name, cylinder=i4.cylinders[0].name, rpm=3000.0, normal=orders,
                 misfiring=vproto.order_analysis(bad, i4, discard=1), normal_run=sim, misfire_run=bad,
                 flywheel=i4.flywheel, meta={"model": i4.name})
    at = vproto.sweep(i4, [3000.0], orders=orders.orders)
    k = orders.node_names.index(i4.nose)
    cmp = Comparison(machine_name=i4.name, rpm=np.array([3000.0]), orders=orders.orders, nose=i4.nose,
                     twist_nodes=i4.twist_nodes, td_nose=orders.amplitude_deg(i4.nose)[None, :],
                     fd_nose=at.amplitude_deg(i4.nose), td_twist=np.abs(orders.response[:, k])[None, :],
                     fd_twist=at.twist_deg(), cycles=(orders.cycles,), sweep=sweep, meta={"model": i4.name})
    return {"run_up": ru, "misfire": mf, "comparison": cmp}


@pytest.fixture(scope="module")
def scenario():
    from vproto.studies.scenarios import Scenario, run_scenario

    return run_scenario(vproto.load("compressor_startup"), Scenario(name="short start", duration=0.3, event_time=0.1))


@pytest.fixture(scope="module")
def air_engine_run():
    from vproto.sim.air_engine import simulate

    engine = air_engine_of(vproto.load("air_engine")).replace(**{"start.speed": 20.0, "start.torque": 0.0})
    return simulate(engine, duration=1.2, progress=False)


@pytest.fixture(scope="module")
def modal(i4):
    return vproto.modes(i4)


@pytest.fixture(scope="module")
def run_up(crank_studies):
    return crank_studies["run_up"]


@pytest.fixture(scope="module")
def misfire(crank_studies):
    return crank_studies["misfire"]


@pytest.fixture(scope="module")
def comparison(crank_studies):
    return crank_studies["comparison"]


@pytest.fixture(scope="module")
def air_engine(air_engine_run):
    return air_engine_run


@pytest.fixture(scope="module")
def study():
    """A rise-angle study of two short cases, run by the studies' own case function."""
    import math as _m

    from vproto.studies.air_engine import engine_case, fixed_study, flatten

    engine = air_engine_of(vproto.load("air_engine"))
    rows, levels = [], [_m.radians(20.0), _m.radians(30.0)]
    for a in levels:
        r = engine_case({**flatten(engine), "start.speed": 20.0, "start.torque": 0.0,
                         "intake_valve.rise_angle": a, "intake_valve.return_angle": a}, 1.0, until_steady=False,
                        curves=True)
        rows.append({"efficiency": r["efficiency"], "ideal_power_w": r["ideal_power_w"],
                     "peak_push_force_n": r["peak_push_force_in_n"], "mean_speed_rpm": r["mean_speed_rpm"],
                     "cycle_end_s": r["cycle_end_s"]})
    return fixed_study(engine, "rise", levels, rows)


@pytest.fixture
def results(request):
    """The result of each kind, made when a test first asks for it."""
    class Lazy(dict):
        def __missing__(self, kind):
            self[kind] = request.getfixturevalue(kind)
            return self[kind]
    return Lazy()


KINDS = {"modal": ModalResult, "sweep": SweepResult, "sim": SimResult, "orders": OrderResult, "run_up": RunUp,
         "misfire": Misfire, "comparison": Comparison, "scenario": ScenarioResult, "air_engine": AirEngineResult,
         "study": ParamStudyResult}


# ------------------------------------------------------------------------------- the protocol
@pytest.mark.parametrize("kind", list(KINDS))
def test_save_load_round_trips_exactly(results, kind, tmp_path):
    r = results[kind]
    assert isinstance(r, KINDS[kind]) and isinstance(r, Result)
    path = r.save(tmp_path / f"{kind}.npz")
    back = KINDS[kind].load(path)
    assert_same(r, back)
    assert back.to_dict() == r.to_dict()
    assert load_result(path).to_dict() == r.to_dict()  # the file names its class
    head = read_header(path)
    assert head["kind"] == r.KIND and head["saved_by"]["vproto_version"] == vproto.__version__


@pytest.mark.parametrize("kind", list(KINDS))
def test_meta_names_the_versions_and_the_model(results, kind):
    meta = results[kind].meta
    assert meta["vproto_version"] == vproto.__version__
    assert meta["numpy_version"] == np.__version__
    assert meta.get("model") or meta.get("machine")


@pytest.mark.parametrize("kind", list(KINDS))
def test_to_json_is_finite_json(results, kind, tmp_path):
    r = results[kind]
    text = r.to_json(tmp_path / f"{kind}.json")
    data = json.loads(text, parse_constant=lambda c: pytest.fail(f"{kind}: {c} in the JSON"))
    assert data == json.loads((tmp_path / f"{kind}.json").read_text())
    assert data == json.loads(json.dumps(r.to_dict()))


@pytest.mark.parametrize("kind", list(KINDS))
def test_plot_returns_a_figure(results, kind):
    from matplotlib.figure import Figure

    fig = results[kind].plot()
    assert isinstance(fig, Figure)
    assert fig.axes


def test_loading_the_wrong_kind_is_refused(results, tmp_path):
    path = results["modal"].save(tmp_path / "m.npz")
    with pytest.raises(vproto.UsageError, match="'modal' result"):
        SweepResult.load(path)


def test_time_results_are_time_first_with_labels_and_units(results):
    for kind in ("sim", "scenario", "air_engine"):
        r = results[kind]
        assert r.data.shape == (r.time.size, len(r.labels)) and len(r.units) == len(r.labels), kind
        name = r.labels[0]
        np.testing.assert_array_equal(r[name], r.data[:, 0])
    ae = results["air_engine"]
    np.testing.assert_array_equal(ae["pressure"], ae.signal("pressure"))
    assert ae.unit("pressure") == "Pa" and ae.unit("crank") == "rad" and ae.unit("crank/speed") == "rad/s"
    np.testing.assert_array_equal(ae["crank/speed"], ae.speed)


def test_air_engine_result_loads_with_its_engine(results, tmp_path):
    r = results["air_engine"]
    back = AirEngineResult.load(r.save(tmp_path / "ae.npz"))
    assert back.engine == r.engine
    assert back.summary() == pytest.approx(r.summary(), nan_ok=True)
    assert [dataclasses.astuple(c) for c in back.cycles()] == [dataclasses.astuple(c) for c in r.cycles()]


def test_results_layer_imports_no_producer():
    code = ("import sys, json, vproto.results\n"
            "print(json.dumps(sorted(m for m in sys.modules if m.startswith('vproto') or m.split('.')[0] in "
            "('matplotlib', 'mujoco', 'numba', 'scipy', 'rerun'))))")
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    mods = json.loads(run.stdout.strip().splitlines()[-1])
    allowed = {"vproto", "vproto.errors", "vproto.units", "vproto.io", "vproto.assets", "vproto.version"}  # the base layer
    assert [m for m in mods if m not in allowed and not m.startswith("vproto.results")] == []


def test_one_resolution_for_every_png(tmp_path):
    from vproto.output.figures import DPI, new_figure, save_figure

    fig = new_figure((2.0, 1.0))
    fig.subplots().plot([0, 1], [0, 1])
    path = save_figure(fig, tmp_path / "x.png")
    from PIL import Image

    with Image.open(path) as im:
        assert im.size == (2 * DPI, 1 * DPI)


def test_a_fixed_air_engine_study_is_a_study_like_any(results):
    """The air engine's fixed studies (flywheel, preload, rise) give the one study result: a case per level of
    their factor, the scalars its objectives, the curves kept with the case; its rows as the report shows them."""
    import math as _m

    from vproto.output.air_engine_plots import study_rows

    st = results["study"]
    assert st.fields == ["air_valve.intake.rise_angle"] and st.meta["study"] == "rise" and len(st.ok_cases) == 2
    assert st.objective_names == ["efficiency", "ideal_power_w", "peak_push_force_n", "mean_speed_rpm"]
    rows = st.rows()
    assert [r["rise_angle"] for r in rows] == [_m.radians(20.0), _m.radians(30.0)]
    assert all(isinstance(r["cycle_end_s"], list) for r in rows)
    shown = study_rows(st)
    assert [r["rise_deg"] for r in shown] == pytest.approx([20.0, 30.0], rel=1e-15) and "rise_angle" not in shown[0]
    assert st.best_by("efficiency", maximize=True) in st.cases
