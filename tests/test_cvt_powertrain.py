"""The CVT powertrain's lumped half (issue 14): variator, clutches, planetary, road load, the ratio map and
the parametric modes across the ratio range.

Tolerances: exact equivalences (a variator held at a ratio against gears and shafts, a locked clutch against
a merged node) are the same eigenproblem assembled two ways, so they agree to rounding: ``rtol = 1e-9`` on
frequencies (a few hundred ulps of eigh on 10 coordinates) and 1e-7 on damping ratios (from the state-space
eigenvalues, conditioned by the frequency spread).  Road load against the hand formula: 1e-12 (the same
arithmetic).  Continuity: see each test.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose

from vproto.controllers.road_load import MPH, road_load_force, road_load_slope, road_load_torque
from vproto.errors import ModelError
from vproto.lumped.driveline import constraint_rows
from vproto.lumped.parametric import DEFAULT_MARGIN, at_ratio, parametric_modes, with_clutch_states
from vproto.lumped.twin import LumpedTwin
from vproto.model.driveline import Clutch, Planetary, RatioPoint, Schedule, Variator, Vehicle
from vproto.model.files import load_machine, loads_machine
from vproto.model.machine import Gear, Inertia, Machine, Shaft
from vproto.results.parametric import ParametricModesResult

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "cvt_powertrain.toml"


def _variator(**kw) -> Variator:
    base = dict(name="cvu", input="in", roller="roll", output="out", mean_radius=0.0625, roller_radius=0.04,
                input_stiffness=2.0e4, output_stiffness=3.0e4, input_damping=2.0, output_damping=1.5,
                ratio_map=(RatioPoint(time=0.0, ratio=0.5), RatioPoint(time=5.0, ratio=1.6)))
    return Variator(**(base | kw))


def _cvu_train(ratio: float) -> Machine:
    v = _variator(ratio=ratio)
    return Machine(name="cvu", inertias=(Inertia(name="eng", inertia=0.2), Inertia(name="in", inertia=0.03),
                                         Inertia(name="roll", inertia=0.002), Inertia(name="out", inertia=0.03),
                                         Inertia(name="load", inertia=1.5)),
                   shafts=(Shaft(name="s1", between=("eng", "in"), stiffness=1.5e4, damping=1.0),
                           Shaft(name="s2", between=("out", "load"), stiffness=8e3, damping=3.0)),
                   variators=(v,))


def _geared_equivalent(ratio: float) -> Machine:
    """The same train with each contact as a rigid gear of the stage ratio and a shaft.

    Contact 1 ``k1 (R1 θ_in − θ_roll)`` is the shaft ``k1 R1²`` between ``in`` and a node ``roll'`` geared to
    the roller (``θ_roll = R1 θ_roll'``); contact 2 ``k2 (R2 θ_roll − θ_out)`` the shaft ``k2 R2²`` between the
    roller and a node ``out'`` geared to the output (``θ_out = R2 θ_out'``).  A geared pair is one coordinate
    with the inertia ``J' + R² J``: the primed nodes carry a part ``x`` of the inertia, the others the rest."""
    v = _variator(ratio=ratio)
    r1, r2 = v.stage_ratios()
    x = 1e-3  # [kg m^2] on each primed node
    return Machine(name="geared", inertias=(
        Inertia(name="eng", inertia=0.2), Inertia(name="in", inertia=0.03),
        Inertia(name="roll_p", inertia=x), Inertia(name="roll", inertia=0.002 - x / r1 ** 2),
        Inertia(name="out_p", inertia=x), Inertia(name="out", inertia=0.03 - x / r2 ** 2),
        Inertia(name="load", inertia=1.5)),
        shafts=(Shaft(name="s1", between=("eng", "in"), stiffness=1.5e4, damping=1.0),
                Shaft(name="c1", between=("in", "roll_p"), stiffness=2.0e4 * r1 ** 2, damping=2.0 * r1 ** 2),
                Shaft(name="c2", between=("roll", "out_p"), stiffness=3.0e4 * r2 ** 2, damping=1.5 * r2 ** 2),
                Shaft(name="s2", between=("out", "load"), stiffness=8e3, damping=3.0)),
        gears=(Gear(between=("roll_p", "roll"), ratio=r1), Gear(between=("out_p", "out"), ratio=r2)))


@pytest.mark.parametrize("ratio", [0.5, 1.0, 1.6])
def test_a_variator_held_at_a_ratio_is_a_gear_of_that_ratio_with_its_contact_springs(ratio):
    a = LumpedTwin.from_machine(_cvu_train(ratio)).modes()
    b = LumpedTwin.from_machine(_geared_equivalent(ratio)).modes()
    assert a.rigid_body_modes == b.rigid_body_modes == 1
    assert_allclose(a.frequencies_hz, b.frequencies_hz, rtol=1e-9)
    assert_allclose(a.damping_ratios, b.damping_ratios, rtol=1e-7)
    for ma, mb in zip(a.modes, b.modes):  # the shapes on the common nodes, up to the normalisation
        sa = np.array([ma.shape[n] for n in ("eng", "in", "roll", "out", "load")])
        sb = np.array([mb.shape[n] for n in ("eng", "in", "roll", "out", "load")])
        assert_allclose(sa / sa[np.argmax(abs(sa))], sb / sb[np.argmax(abs(sb))], atol=1e-8)


def test_stage_ratios_follow_the_cavity_geometry():
    v = _variator()
    for s in (0.5, 1.0, 1.6):
        r1, r2 = v.stage_ratios(s)
        assert_allclose(r1 * r2, s, rtol=1e-14)  # speed ratio = R1 R2
        rin, rout = r1 * v.roller_radius, v.roller_radius / r2  # contact radii on the toroids
        assert_allclose((rin + rout) / 2, v.mean_radius, rtol=1e-14)


def _clutch_train(state: str) -> Machine:
    return Machine(name="cl", inertias=(Inertia(name="a", inertia=0.3), Inertia(name="b", inertia=0.05),
                                        Inertia(name="c", inertia=0.07), Inertia(name="d", inertia=2.0)),
                   shafts=(Shaft(name="s1", between=("a", "b"), stiffness=1e4, damping=1.0),
                           Shaft(name="s2", between=("c", "d"), stiffness=2e4, damping=2.0)),
                   clutches=(Clutch(name="k", between=("b", "c"), capacity=300.0, state=state),))


def test_a_locked_clutch_is_a_rigid_connection_and_an_open_one_none():
    locked = LumpedTwin.from_machine(_clutch_train("locked")).modes()
    merged = LumpedTwin.from_machine(Machine(
        name="m", inertias=(Inertia(name="a", inertia=0.3), Inertia(name="bc", inertia=0.12),
                            Inertia(name="d", inertia=2.0)),
        shafts=(Shaft(name="s1", between=("a", "bc"), stiffness=1e4, damping=1.0),
                Shaft(name="s2", between=("bc", "d"), stiffness=2e4, damping=2.0)))).modes()
    assert locked.rigid_body_modes == merged.rigid_body_modes == 1
    assert_allclose(locked.frequencies_hz, merged.frequencies_hz, rtol=1e-9)
    assert_allclose(locked.damping_ratios, merged.damping_ratios, rtol=1e-7)
    opened = LumpedTwin.from_machine(_clutch_train("open")).modes()
    assert opened.rigid_body_modes == 2  # two trains turning freely
    two = sorted([math.sqrt(1e4 * (1 / 0.3 + 1 / 0.05)), math.sqrt(2e4 * (1 / 0.07 + 1 / 2.0))])
    assert_allclose(opened.frequencies_hz, np.array(two) / (2 * math.pi), rtol=1e-9)


def _planetary_train(brake: bool) -> Machine:
    return Machine(name="pl", inertias=(Inertia(name="in", inertia=0.1), Inertia(name="sun", inertia=0.004),
                                        Inertia(name="ring", inertia=0.01), Inertia(name="carrier", inertia=0.02),
                                        Inertia(name="out", inertia=1.0)),
                   shafts=(Shaft(name="s1", between=("in", "sun"), stiffness=1e4),
                           Shaft(name="s2", between=("carrier", "out"), stiffness=2e4)),
                   planetaries=(Planetary(name="p", sun="sun", ring="ring", carrier="carrier", sun_teeth=36,
                                          ring_teeth=66),),
                   clutches=(Clutch(name="b", between=("ring", "ground"), capacity=500.0,
                                    state="locked" if brake else "open"),))


def test_a_planetary_with_its_ring_held_is_a_gear_and_keeps_its_constraint():
    m = _planetary_train(brake=True)
    twin = LumpedTwin.from_machine(m)
    A = constraint_rows(m)
    assert_allclose(A @ twin.transform, 0.0, atol=1e-14)  # every motion of the twin obeys the constraints
    gear = Machine(name="g", inertias=(Inertia(name="in", inertia=0.1), Inertia(name="sun", inertia=0.004),
                                       Inertia(name="carrier", inertia=0.02), Inertia(name="out", inertia=1.0)),
                   shafts=(Shaft(name="s1", between=("in", "sun"), stiffness=1e4),
                           Shaft(name="s2", between=("carrier", "out"), stiffness=2e4)),
                   gears=(Gear(between=("sun", "carrier"), ratio=36 / 102),))
    assert_allclose(twin.modes().frequencies_hz, LumpedTwin.from_machine(gear).modes().frequencies_hz, rtol=1e-9)
    free = LumpedTwin.from_machine(_planetary_train(brake=False))
    assert free.modes().rigid_body_modes == 2  # ring free: two degrees of freedom through the set
    assert free.transform.shape[1] == 4


@pytest.mark.parametrize("v", [0.0, 5.0, 13.4112, 26.8224, 41.6667])
def test_road_load_against_the_hand_formula(v):
    m, f0, fs, rho, cd, area, rw = 1500.0, 0.01, 0.005, 1.225, 0.30, 2.2, 0.30
    mph = v / 0.44704
    hand = (f0 + 3.24 * fs * (mph / 100.0) ** 2.5) * m * 9.80665 + 0.5 * rho * cd * area * v ** 2
    F = road_load_force(v, m, f0, fs, rho, cd, area)
    assert_allclose(-F, hand * math.tanh(v / 0.01), rtol=1e-12)
    assert_allclose(road_load_torque(v, rw, m, f0, fs, rho, cd, area), rw * F, rtol=1e-12)
    h = 1e-6 * max(v, 1.0)  # the slope against a central difference (away from standstill)
    if v > 1.0:
        fd = (road_load_force(v - h, m, f0, fs, rho, cd, area) - road_load_force(v + h, m, f0, fs, rho, cd, area))
        assert_allclose(road_load_slope(v, m, f0, fs, rho, cd, area), fd / (2 * h), rtol=1e-6)
    veh = Vehicle(mass=m, wheel_radius=rw, f0=f0, fs=fs, air_density=rho, drag_coefficient=cd, frontal_area=area)
    assert_allclose(veh.road_load_torque(v), rw * F, rtol=1e-12)
    assert veh.inertia == m * rw ** 2


def test_road_load_at_60_mph_by_hand():
    """60 mph = 26.8224 m/s: 0.6^2.5 = 0.278855, f_r = 0.01 + 3.24 · 0.005 · 0.278855 = 0.0145174; rolling
    0.0145174 · 1500 kg · 9.80665 m/s² = 213.55 N; aero 0.5 · 1.225 · 0.3 · 2.2 m² · (26.8224 m/s)² = 290.83 N
    (hand values to 0.01 N)."""
    F = -road_load_force(60 * MPH, 1500.0, 0.01, 0.005, 1.225, 0.30, 2.2)
    assert_allclose(F, 213.55 + 290.83, atol=0.02)


def test_the_ratio_map_is_continuous_with_a_bounded_derivative():
    v = load_machine(EXAMPLE).variators[0]
    s = v.schedule
    assert s.axis == "time"
    t = np.linspace(-1.0, 20.0, 20001)
    r = np.array([s(x)[0] for x in t])
    rate = np.array([s(x)[1] for x in t])
    dt = t[1] - t[0]
    assert np.max(np.abs(np.diff(r))) <= s.max_rate * dt * (1 + 1e-9)  # no jump: Lipschitz with the bound
    assert np.max(np.abs(rate)) <= s.max_rate * (1 + 1e-12)
    assert_allclose(s.max_rate, (1.667 - 0.588) / 0.5, rtol=1e-12)  # the clutch change's segment
    for xk, yk in zip(s.x, s.y):  # passes through its points, continuous at each (both sides)
        assert_allclose([s(xk)[0], s(xk - 1e-9)[0], s(xk + 1e-9)[0]], yk, atol=1e-8)
    mid = 0.5 * (s.x[1] + s.x[2])
    assert_allclose(s(mid)[1], (s.y[2] - s.y[1]) / (s.x[2] - s.x[1]), rtol=1e-12)


def _low(m: Machine, tyre: float = 2.0, cvu: float | None = 0.2) -> Machine:
    shafts = tuple(dataclasses.replace(s, damping=tyre) if s.name == "tyres" else s for s in m.shafts)
    v = m.variators if cvu is None else tuple(dataclasses.replace(x, input_damping=cvu, output_damping=cvu)
                                              for x in m.variators)
    return dataclasses.replace(m, shafts=shafts, variators=v)


def test_parametric_modes_are_continuous_in_the_ratio():
    m = with_clutch_states(load_machine(EXAMPLE), {"clutch1": "locked", "clutch2": "open"})
    coarse = parametric_modes(m, n=21, modes=6)
    fine = parametric_modes(m, n=81, modes=6)
    # a tracked mode's shape barely changes between neighbours, and its frequency steps shrink with the step
    assert fine.mac.min() > 0.97
    step_c = np.max(np.abs(np.diff(coarse.frequencies_hz, axis=0)) / coarse.frequencies_hz[1:], axis=0)
    step_f = np.max(np.abs(np.diff(fine.frequencies_hz, axis=0)) / fine.frequencies_hz[1:], axis=0)
    assert np.all(step_f < 0.35 * step_c + 1e-12)  # about 1/4 for 4 times the points: continuous
    # the same mode at the shared points of both samplings
    assert_allclose(fine.frequencies_hz[::4], coarse.frequencies_hz, rtol=1e-12)
    assert_allclose(fine.damping_ratios[::4], coarse.damping_ratios, rtol=1e-9)
    # the tracked order differs from the frequency order where modes cross: by shape, not by frequency
    assert np.all(np.diff(fine.ratios) > 0)


def test_parametric_modes_cases_and_the_result_protocol(tmp_path):
    m = load_machine(EXAMPLE)
    nominal = parametric_modes(m, n=11)
    low = parametric_modes(_low(m), n=11)
    assert nominal.min_damping_ratio > 0 and low.min_damping_ratio > 0  # positive semi-definite damping
    assert low.min_damping_ratio < nominal.min_damping_ratio
    assert nominal.stable and nominal.margin == DEFAULT_MARGIN
    assert np.all(low.damping_ratios <= nominal.damping_ratios + 1e-12)  # less damping everywhere
    along = parametric_modes(_low(m), along="schedule", n=39)
    assert along.axis == "time" and along.clutch_states[0].endswith("clutch1=locked,clutch2=open")
    assert along.clutch_states[-1].endswith("clutch1=open,clutch2=locked")
    path = nominal.save(tmp_path / "p.npz")
    back = ParametricModesResult.load(path)
    assert_allclose(back.damping_ratios, nominal.damping_ratios, rtol=0)
    assert back.clutch_states == nominal.clutch_states
    d = nominal.to_dict()
    assert d["min_damping_ratio"] == nominal.min_damping_ratio and len(d["ratios"]) == 11
    assert "z1 [%]" in nominal.table(rows=2).splitlines()[0]
    flagged = parametric_modes(_low(m), n=11, margin=0.5)
    assert not flagged.stable and "*" in flagged.table()


def test_the_example_modes_are_plausible():
    m = load_machine(EXAMPLE)
    res = LumpedTwin.from_machine(m).modes()
    f = res.frequencies_hz
    assert res.rigid_body_modes == 1
    assert 2.0 < f[0] < 12.0  # driveline shuffle: a few Hz
    assert 15.0 < f[1] < 40.0  # wheels against the differential and the vehicle
    assert f[-1] < 2000.0
    assert np.all(res.damping_ratios > 0)
    held = at_ratio(m, 1.5)
    assert held.variators[0].ratio == 1.5 and m.variators[0].ratio == 0.8


BAD = [
    ('{time = "5.5 s", ratio = 1.667},\n  {time = "6.0 s", ratio = 0.588},',
     '{time = "5.5 s", ratio = 1.667},\n  {time = "5.0 s", ratio = 0.588},',
     "[[variator]] 'cvu'", "ratio_map", "strictly increasing time", "[0.0, 1.2, 5.5, 5.0, 19.0]"),
    ('capacity = "600 N*m"', 'capacity = "-600 N*m"', "[[clutch]] 'clutch1'", "capacity",
     "a positive torque capacity", "-600 N*m"),
    ('sun_teeth = 36', 'sun_teeth = 80', "[[planetary]] 'range'", "ring_teeth", "more ring teeth than the sun's 80",
     "66"),
    ('{time = "1.2 s", ratio = 0.9}', '{time = "1.2 s", ratio = -0.9}', "[[variator]] 'cvu' ratio_map[2]", "ratio",
     "a speed ratio (output / input speed) from 0.001 to 1000", "-0.9"),
    ('state = "open"\nengagement = [{speed', 'state = "slid"\nengagement = [{speed', "[[clutch]] 'lockup'",
     "state", 'one of "locked", "open", "slipping"', "slid"),
    ('mass = "1500 kg"', 'mass = "1500 t"', "[vehicle] 'vehicle'", "mass", "a vehicle mass > 0 and <= 1e+06",
     "1500 t"),
    ('roller = "roller"', 'roller = "rollers"', "[[variator]] 'cvu'", "roller", "one of the nodes", "rollers"),
    ('"propeller_shaft", "half_shafts"]', '"propeller_shaft", "half_shaft"]', "[cvt_runs]", "low_damping_shafts",
     "shafts of the machine other than the tyres", "half_shaft"),
    ('"propeller_shaft", "half_shafts"]', '"propeller_shaft", "tyres"]', "[cvt_runs]", "low_damping_shafts",
     "shafts of the machine other than the tyres", "tyres"),
    ('"propeller_shaft", "half_shafts"]', '"propeller_shaft", 3]', "[cvt_runs]", "low_damping_shafts",
     "a non-empty list of element names", "3"),
    ('low_shaft_damping_scale = 0.1', 'low_shaft_damping_scale = 1.5', "[cvt_runs]", "low_shaft_damping_scale",
     "from 0 to 1", "1.5"),
]


@pytest.mark.parametrize("old,new,element,field,allowed,given", BAD, ids=[b[3] for b in BAD])
def test_bad_input_names_file_element_field_range_and_value(old, new, element, field, allowed, given):
    text = EXAMPLE.read_text()
    assert old in text
    with pytest.raises(ModelError) as info:
        loads_machine(text.replace(old, new, 1), file="cvt.toml")
    exc = info.value
    assert (exc.file, exc.element, exc.field) == ("cvt.toml", element, field), str(exc)
    assert allowed in exc.allowed, exc.allowed
    assert given in str(exc), str(exc)


def test_schedule_refuses_mixed_axes():
    with pytest.raises(ModelError, match="points all on one axis"):
        Schedule.of((RatioPoint(time=0.0, ratio=1.0), RatioPoint(speed=3.0, ratio=1.2)), "ratio", "[[variator]] 'x'",
                    "ratio_map")
    with pytest.raises(ModelError, match="exactly one of 'time' and 'speed'"):
        RatioPoint(time=0.0, speed=1.0, ratio=1.0)


def test_engine_map_is_bilinear_and_clamped():
    e = load_machine(EXAMPLE).engine_map
    w = e.speeds
    assert_allclose(e.torque(w[2]), 360.0, rtol=1e-12)  # 2500 rev/min at the default 80 % throttle
    assert_allclose(e.torque(0.5 * (w[2] + w[3]), 0.9), 0.5 * (0.5 * (360 + 356) + 0.5 * (384 + 390)), rtol=1e-12)
    assert_allclose(e.torque(0.0, 1.0), 300.0, rtol=1e-12)  # clamped below the map's first speed
    assert_allclose(e.torque(w[0], 0.0), 80.0, rtol=1e-12)  # and below its lowest throttle
    # the kernel's core (vproto.controllers.driveline.engine_torque) is the same law
    import numpy as np

    from vproto.controllers.driveline import engine_torque

    table = np.array([x for r in e.rows for x in r.torque])
    throttles = np.array([r.throttle for r in e.rows])
    for speed, th in ((0.0, 1.0), (w[0], 0.0), (0.5 * (w[2] + w[3]), 0.9), (1.3 * w[-1], 0.5), (w[4], 0.8)):
        assert_allclose(engine_torque(speed, th, np.array(w), len(w), throttles, len(throttles), table),
                        e.torque(speed, th), rtol=1e-14)


def test_vproto_modes_prints_the_example(capsys):
    from vproto.cli import main

    assert main(["modes", str(EXAMPLE)]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0] == "cvt_powertrain: natural frequencies (lumped engine), 1 rigid-body mode(s)"
    assert out[2].split()[:2] == ["1", "6.11"]


def test_a_constant_speed_run_of_the_cvt_says_its_time_domain_is_its_cases(capsys):
    """``vproto simulate`` holds a machine at a speed with the controllers its elements need (the variators'
    contacts, the clutches' friction, the road load); a CVT powertrain's clutches, ratio and throttle change
    along its ``[cvt_runs]`` cases, so its constant-speed run is refused in one line naming them (before, it
    ran with its variators transmitting nothing and reported zero amplitudes)."""
    from vproto.cli import main

    code = main(["simulate", "cvt_powertrain", "--rpm", "2000", "--cycles", "4", "--quiet"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "[cvt_runs] cases" in err[0] and "vproto run MODEL" in err[0], err
