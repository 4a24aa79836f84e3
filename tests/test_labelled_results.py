"""Labelled results (issue 15, part 2): ``to_xarray()`` / ``to_dataframe()`` / ``to_netcdf()`` of the
sweep, modal, time-domain, order-analysis and study results, and ``vproto sweep|simulate --out F.nc``.

pandas and xarray are the optional extra ``vproto[data]``: the round trips are skipped when it is missing
(the ``[test]`` extra installs it), the tests of the missing extra and of import hygiene always run.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose

import vproto
from vproto.model.air_engine_machine import air_engine_of
from vproto.cli import main
from vproto.errors import MissingExtraError
from vproto.results import ModalResult, OrderResult, SimResult, SweepResult
from vproto.units import RAD2DEG

ROOT = Path(__file__).resolve().parents[1]
DATA_MODULES = ("pandas", "xarray", "netCDF4", "h5netcdf", "h5py")


@pytest.fixture(scope="module")
def xr():
    return pytest.importorskip("xarray", reason='the optional extra: pip install "vproto[data]"')


@pytest.fixture(scope="module")
def pd():
    return pytest.importorskip("pandas", reason='the optional extra: pip install "vproto[data]"')


@pytest.fixture(scope="module")
def i4():
    return vproto.load("i4_crank")


@pytest.fixture(scope="module")
def sweep(i4) -> SweepResult:
    return vproto.sweep(i4, vproto.parse_rpm_range("750:6500:250"))


@pytest.fixture(scope="module")
def modes(i4) -> ModalResult:
    return vproto.modes(i4)


def _sim() -> SimResult:
    """A small time-domain result made here (the conversion is what is tested, not the runtime)."""
    t = np.linspace(0.0, 0.01, 41)
    nodes, shafts = ("nose", "throw1", "flywheel"), ("K0", "K1")
    cols, labels, units = [], [], []
    for q, unit in (("angle", "rad"), ("speed", "rad/s")):
        for k, n in enumerate(nodes):
            cols.append(np.sin((k + 1) * 300.0 * t) + (0.1 if q == "speed" else 0.0) * k)
            labels.append(f"node/{n}/{q}")
            units.append(unit)
    for k, s in enumerate(shafts):
        for q, unit in (("twist", "rad"), ("torque", "N*m")):
            cols.append(np.cos((k + 2) * 250.0 * t) * (1e-3 if q == "twist" else 1e3))
            labels.append(f"shaft/{s}/{q}")
            units.append(unit)
    cols.append(np.exp(-t))
    labels.append("governor/flywheel/torque")
    units.append("N*m")
    cols.append(1e-9 * t)
    labels.append("constraint/loop/residual")
    units.append("m")
    cols.append(t * 2.0)
    labels.append("odd_label")  # not kind/element/quantity: a variable of its own
    units.append("1")
    return SimResult(time=t, data=np.stack(cols, axis=1), labels=tuple(labels), units=tuple(units),
                     meta={"machine": "three", "rpm": 3000, "health": {"loop_residual_m": 1e-9}, "flag": True,
                           "nothing": None})


def _orders() -> OrderResult:
    rng = np.random.default_rng(4)
    orders = (0.5, 1.0, 1.5, 2.0)
    resp = rng.normal(size=(4, 3)) + 1j * rng.normal(size=(4, 3))
    tq = rng.normal(size=(4, 2)) + 1j * rng.normal(size=(4, 2))
    return OrderResult(machine_name="three", rpm=2999.5, orders=orders, node_names=("nose", "throw1", "flywheel"),
                       shaft_names=("K0", "K1"), response=resp * 1e-3, shaft_torque=tq * 100.0, cycles=3,
                       discarded_cycles=2, window=(0.04, 0.1), requested_rpm=3000.0, warnings=("a, b", "c"))


def _same(a, b) -> None:
    """Two Datasets equal: every variable and coordinate exactly (rtol 0, atol 0; NaN where NaN), every attribute."""
    assert set(a.data_vars) == set(b.data_vars)
    assert set(a.coords) == set(b.coords)
    for name in [*a.data_vars, *a.coords]:
        x, y = a[name], b[name]
        assert x.dims == y.dims, name
        if x.dtype.kind in "OUS":
            assert [str(v) for v in x.values] == [str(v) for v in y.values], name
        else:
            assert_allclose(np.asarray(y.values, float), np.asarray(x.values, float), rtol=0, atol=0, err_msg=name)
        assert set(x.attrs) == set(y.attrs), name
        for k, v in x.attrs.items():
            assert np.all(np.asarray(y.attrs[k]) == np.asarray(v)), (name, k)
    assert set(a.attrs) == set(b.attrs)
    for k, v in a.attrs.items():
        assert np.all(np.asarray(b.attrs[k]) == np.asarray(v)), k


# ------------------------------------------------------------------------------------------ sweep

def test_sweep_dataset_has_named_dimensions_units_and_the_values_of_the_result(xr, sweep):
    ds = sweep.to_xarray()
    assert dict(ds.sizes) == {"rpm": 24, "order": len(sweep.orders), "node": 6, "shaft": 5}
    assert ds["amplitude_deg"].dims == ("rpm", "order", "node")
    assert ds["shaft_torque_nm"].dims == ("rpm", "order", "shaft")
    units = {k: ds[k].attrs["units"] for k in [*ds.data_vars, "rpm", "order"]}
    assert units == {"amplitude_deg": "deg", "phase_deg": "deg", "total_deg": "deg", "shaft_torque_nm": "N*m",
                     "shaft_torque_phase_deg": "deg", "shaft_torque_total_nm": "N*m", "shaft_stress_pa": "Pa",
                     "shaft_stress_total_pa": "Pa", "twist_deg": "deg",
                     "twist_total_deg": "deg", "flywheel_speed_rpm": "rev/min", "flywheel_speed_total_rpm": "rev/min",
                     "rpm": "rev/min", "order": "1"}
    assert all(ds[k].attrs["description"] for k in ds.data_vars)
    assert_allclose(ds["rpm"].values, sweep.rpm, rtol=0, atol=0)
    assert_allclose(ds["order"].values, sweep.orders, rtol=0, atol=0)
    assert_allclose(ds["amplitude_deg"].sel(node="nose", order=6.0).values, sweep.amplitude_deg("nose", 6),
                    rtol=1e-15, atol=0)
    assert_allclose(ds["total_deg"].sel(node="flywheel").values, sweep.total_deg["flywheel"], rtol=0, atol=0)
    assert_allclose(ds["shaft_torque_nm"].sel(shaft="K2", order=4.0).values, sweep.shaft_torque_nm("K2", 4),
                    rtol=1e-15, atol=0)
    assert_allclose(ds["twist_deg"].values, sweep.twist_deg(), rtol=1e-15, atol=0)
    assert_allclose(ds["flywheel_speed_rpm"].values, sweep.flywheel_speed_rpm(), rtol=1e-15, atol=0)
    # amplitude and phase give back the phasors
    z = ds["amplitude_deg"].values / RAD2DEG * np.exp(1j * np.radians(ds["phase_deg"].values))
    assert_allclose(z, sweep.response, rtol=0, atol=1e-15 * np.abs(sweep.response).max())
    assert ds.attrs["kind"] == "sweep" and ds.attrs["machine_name"] == "i4_crank"
    assert ds.attrs["nose_limit_deg"] == pytest.approx(0.15, rel=1e-15)
    assert json.loads(ds.attrs["meta"])["vproto_version"] == vproto.__version__


def test_sweep_round_trips_through_netcdf_with_units(xr, sweep, tmp_path):
    path = sweep.to_netcdf(tmp_path / "sweep.nc")
    assert path == tmp_path / "sweep.nc" and [p.name for p in tmp_path.iterdir()] == ["sweep.nc"]  # no temporary left
    back = xr.load_dataset(path)
    _same(sweep.to_xarray(), back)
    assert back["amplitude_deg"].attrs["units"] == "deg" and back["shaft_torque_nm"].attrs["units"] == "N*m"
    assert back["rpm"].attrs["units"] == "rev/min"


def test_sweep_dataframe_has_one_row_per_rpm_order_and_node(pd, sweep):
    df = sweep.to_dataframe()
    n = len(sweep.rpm) * len(sweep.orders) * len(sweep.node_names)
    assert list(df.columns) == ["rpm", "order", "node", "amplitude_deg", "phase_deg"]
    assert len(df) == n and not df.duplicated(["rpm", "order", "node"]).any()
    assert set(df["node"]) == set(sweep.node_names)
    row = df[(df.rpm == 5000.0) & (df.order == 6.0) & (df.node == "nose")]
    assert len(row) == 1
    assert_allclose(row["amplitude_deg"].iloc[0], sweep.amplitude_deg("nose", 6)[list(sweep.rpm).index(5000.0)],
                    rtol=1e-15, atol=0)
    assert df.attrs["units"]["amplitude_deg"] == "deg"
    shafts = sweep.to_dataframe("shaft")
    assert list(shafts.columns) == ["rpm", "order", "shaft", "shaft_torque_nm", "shaft_torque_phase_deg",
                                    "shaft_stress_pa"]
    assert len(shafts) == len(sweep.rpm) * len(sweep.orders) * len(sweep.shaft_names)
    with pytest.raises(vproto.errors.UsageError, match="'node' or 'shaft'"):
        sweep.to_dataframe("cylinder")


# ------------------------------------------------------------------------------------------ modes

def test_modes_dataset_and_dataframe(xr, pd, modes, tmp_path):
    ds = modes.to_xarray()
    assert dict(ds.sizes) == {"mode": len(modes.modes), "node": 6}
    assert list(ds["mode"].values) == list(range(1, len(modes.modes) + 1))
    assert ds["frequency_hz"].attrs["units"] == "Hz" and ds["shape"].attrs["units"] == "1"
    assert_allclose(ds["frequency_hz"].values, modes.frequencies_hz, rtol=0, atol=0)
    assert_allclose(ds["shape"].values, modes.shapes(), rtol=0, atol=0)
    assert ds.attrs["engine"] == "lumped" and ds.attrs["rigid_body_modes"] == 1
    _same(ds, xr.load_dataset(modes.to_netcdf(tmp_path / "modes.nc")))
    df = modes.to_dataframe()
    assert len(df) == len(modes.modes) * 6 and not df.duplicated(["mode", "node"]).any()
    assert list(df.columns) == ["mode", "node", "shape", "frequency_hz", "damping_ratio", "damped_frequency_hz"]
    first = df[df["mode"] == 1]
    assert_allclose(first["frequency_hz"], modes.frequencies_hz[0], rtol=0, atol=0)
    assert_allclose(first["shape"], [modes.modes[0].shape[n] for n in first["node"]], rtol=0, atol=0)


# ------------------------------------------------------------------------------------ time domain

def test_sim_dataset_groups_signals_by_kind_with_units(xr):
    r = _sim()
    ds = r.to_xarray()
    assert ds["node_angle"].dims == ("time", "node") and list(ds["node"].values) == ["nose", "throw1", "flywheel"]
    assert ds["shaft_torque"].dims == ("time", "shaft") and ds["shaft_torque"].attrs["units"] == "N*m"
    assert ds["node_speed"].attrs["units"] == "rad/s" and ds["node_speed"].attrs["labels"] == "node/*/speed"
    assert ds["governor_torque"].dims == ("time", "governor")
    assert ds["odd_label"].dims == ("time",)
    assert ds["time"].attrs["units"] == "s"
    for j, lab in enumerate(r.labels):  # every signal, exactly, at its place
        parts = lab.split("/")
        got = ds[lab].values if len(parts) != 3 else ds[f"{parts[0]}_{parts[2]}"].sel({parts[0]: parts[1]}).values
        assert_allclose(got, r.data[:, j], rtol=0, atol=0, err_msg=lab)
    assert ds.attrs["machine_name"] == "three" and ds.attrs["flag"] == 1 and "nothing" not in ds.attrs
    assert json.loads(ds.attrs["meta"])["health"] == {"loop_residual_m": 1e-9}


def test_sim_with_its_orders_round_trips_through_netcdf(xr, tmp_path):
    r, o = _sim(), _orders()
    ds = r.to_xarray(orders=o)
    assert ds["amplitude_deg"].dims == ("order", "node") and ds["shaft_torque_nm"].dims == ("order", "shaft")
    assert list(ds["node"].values) == list(o.node_names)  # the signals' nodes and the orders' nodes are one axis
    assert_allclose(ds["amplitude_deg"].values, np.abs(o.response) * RAD2DEG, rtol=0, atol=0)
    assert ds.attrs["orders_cycles_used"] == 3 and ds.attrs["orders_warnings"] == "a, b; c"
    assert ds["node_angle"].attrs["units"] == "rad"  # the merge keeps each variable's attributes
    back = xr.load_dataset(r.to_netcdf(tmp_path / "run.nc", orders=o))
    _same(ds, back)


def test_sim_dataframe_wide_and_long(pd):
    r = _sim()
    wide = r.to_dataframe()
    assert wide.index.name == "time" and list(wide.columns) == list(r.labels)
    assert_allclose(wide.to_numpy(), r.data, rtol=0, atol=0)
    assert wide.attrs["units"]["shaft/K0/torque"] == "N*m"
    long = r.to_dataframe(long=True)
    assert list(long.columns) == ["time", "signal", "value", "unit"]
    assert len(long) == r.data.size and not long.duplicated(["time", "signal"]).any()
    pick = long[long.signal == "shaft/K1/twist"]
    assert_allclose(pick["value"], r["shaft/K1/twist"], rtol=0, atol=0)
    assert set(pick["unit"]) == {"rad"}


def test_order_result_dataset(xr):
    o = _orders()
    ds = o.to_xarray()
    assert dict(ds.sizes) == {"order": 4, "node": 3, "shaft": 2}
    assert ds.attrs["mean_rpm"] == 2999.5 and list(ds.attrs["window_s"]) == [0.04, 0.1]


def test_study_dataset_and_dataframe(xr, pd, tmp_path):
    from vproto.results.labelled import study_dataframe
    from vproto.studies.air_engine import fixed_study

    engine = air_engine_of(vproto.load("air_engine"))
    s = fixed_study(engine, "flywheel", (0.1, 0.2),
                    [{"speed_fluctuation_rpm": 12.0, "note": "a", "cycle_end_s": [0.1, 0.2]},
                     {"speed_fluctuation_rpm": 6.5, "note": "b", "cycle_end_s": [0.1]}])
    df = study_dataframe(s)
    assert df.index.name == "case" and len(df) == 2
    assert df.attrs["units"]["speed_fluctuation_rpm"] == "rev/min"
    ds = s.to_xarray()
    assert ds["speed_fluctuation_rpm"].dims == ("case",) and ds["speed_fluctuation_rpm"].attrs["units"] == "rev/min"
    assert ds["flywheel_inertia"].attrs["units"] == "kg*m^2"
    assert ds.attrs["columns_left_out"] == "cycle_end_s" and "cycle_end_s" not in ds
    from vproto.results.labelled import write_netcdf

    _same(ds, xr.load_dataset(write_netcdf(ds, tmp_path / "s.nc")))


# ---------------------------------------------------------------------------------------- the CLI

@pytest.mark.cli
def test_cli_sweep_out_writes_netcdf(xr, sweep, tmp_path, capsys):
    path = tmp_path / "deep" / "sweep.nc"
    assert main(["sweep", "i4_crank", "--rpm", "750:6500:250", "--out", str(path)]) == 0
    assert f"written to {path}" in capsys.readouterr().out
    _same(sweep.to_xarray(), xr.load_dataset(path))


@pytest.mark.cli
@pytest.mark.validation
@pytest.mark.parametrize("argv,phrase", [
    (["sweep", "i4_crank", "--rpm", "1000", "--out", "{tmp}/x.csv"], "a netCDF file name ending in .nc"),
    (["simulate", "air_engine", "--rpm", "200", "--cycles", "2", "--out", "{tmp}/x.nc"], "a folder for an air-engine"),
])
def test_cli_out_that_is_not_netcdf_gives_one_line(tmp_path, capsys, argv, phrase):
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("vproto: error: --out: ") and phrase in err[0], err
    assert list(tmp_path.iterdir()) == []


# ------------------------------------------------------------------------------- the missing extra

@pytest.fixture
def no_data_extra(monkeypatch):
    """As on a machine without ``vproto[data]``: importing pandas, xarray or a netCDF engine fails."""
    for name in list(sys.modules):
        if name.split(".")[0] in DATA_MODULES:
            monkeypatch.delitem(sys.modules, name)
    for name in DATA_MODULES:
        monkeypatch.setitem(sys.modules, name, None)  # `import name` raises ImportError
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a, **k: None if name.split(".")[0] in DATA_MODULES else real(name, *a, **k))


@pytest.mark.validation
def test_a_missing_extra_is_named(no_data_extra, sweep, modes):
    for call in (sweep.to_xarray, sweep.to_dataframe, modes.to_xarray, modes.to_dataframe, _sim().to_xarray,
                 _sim().to_dataframe, _orders().to_xarray):
        with pytest.raises(MissingExtraError, match=r'pip install "vproto\[data\]"'):
            call()
    with pytest.raises(ImportError, match=r"vproto\[data\]"):  # an ImportError too, as Python users expect
        sweep.to_netcdf("never.nc")
    assert sweep.to_dict()["rpm"][0] == 750.0  # everything else works without it


@pytest.mark.cli
@pytest.mark.validation
def test_cli_out_without_the_extra_says_what_to_install_before_any_work(no_data_extra, tmp_path, capsys):
    assert main(["sweep", "i4_crank", "--rpm", "1000", "--out", str(tmp_path / "s.nc")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("vproto: error: --out: ") and 'pip install "vproto[data]"' in err[0]
    assert list(tmp_path.iterdir()) == []


def test_no_pandas_or_xarray_on_import_load_or_run():
    """``import vproto``, loading every shipped model and running the frequency domain import none of the
    extra's packages (fresh interpreter): they are needed only for the labelled views."""
    code = (
        "import json, sys, vproto, vproto.results, vproto.cli\n"
        "for name in ('i4_crank', 'i4_crank_damper', 'compressor_startup', 'air_engine'):\n"
        "    vproto.load(name)\n"
        "m = vproto.load('i4_crank')\n"
        "r = vproto.sweep(m, [1000.0, 2000.0]); vproto.modes(m); r.to_dict(); r.to_csv()\n"
        f"print(json.dumps(sorted({{k.split('.')[0] for k in sys.modules}} & set({DATA_MODULES!r}))))\n"
    )
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert run.returncode == 0, run.stderr
    assert json.loads(run.stdout.strip().splitlines()[-1]) == []
