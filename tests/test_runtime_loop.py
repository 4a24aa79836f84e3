"""The one step loop (vproto.sim.loop.step_loop), its one health check (Health) and the air engine's
typed kernel records of the air engine's kinds (vproto.sim.elements.air_engine_*) in the one kernel."""

from __future__ import annotations

import math
import threading

import numpy as np
import pytest
from numpy.testing import assert_allclose

from vproto.errors import SimulationError
from vproto.sim import mjcb
from vproto.sim.loop import Health, step_loop

mujoco = pytest.importorskip("mujoco")

PENDULUM = """
<mujoco>
  <option timestep="0.001" integrator="RK4"/>
  <worldbody>
    <body name="arm">
      <joint name="hinge" type="hinge" axis="0 1 0" damping="0.01"/>
      <geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.02" mass="1"/>
    </body>
  </worldbody>
</mujoco>
"""


def _model():
    m = mujoco.MjModel.from_xml_string(PENDULUM)
    return m, mujoco.MjData(m)


def _installer():
    """An install/uninstall pair taking MuJoCo's callbacks (a Python control callback) and the lock."""
    state = {"installed": 0, "removed": 0}

    def install():
        mjcb.register(lambda m, d: None)
        state["installed"] += 1

    def uninstall():
        mjcb.unregister()
        state["removed"] += 1

    return state, install, uninstall


def test_samples_every_chunk_and_applies_events_at_their_step():
    m, d = _model()
    times, at_event = [], []
    state, install, uninstall = _installer()
    events = [(0, lambda: at_event.append(d.time)), (7, lambda: at_event.append(d.time)),
              (10, lambda: at_event.append(d.time)), (25, lambda: at_event.append(d.time)),
              (1000, lambda: at_event.append(-1.0))]  # never reached
    n = step_loop(m, d, samples=3, every=10, record=lambda k: times.append(d.time), install=install,
                  uninstall=uninstall, events=events)
    assert n == 4 and state == {"installed": 1, "removed": 1}
    assert_allclose(times, [0.0, 0.01, 0.02, 0.03], rtol=0, atol=1e-12)
    # an event inside a chunk splits it; one at a chunk's end runs before that sample is taken
    assert_allclose(at_event, [0.0, 0.007, 0.010, 0.025], rtol=0, atol=1e-12)


def test_the_split_chunks_step_like_one_call():
    """Splitting a chunk at an event changes nothing in the state (mj_step(n) is n single steps)."""
    m, d1 = _model()
    d2 = mujoco.MjData(m)
    for d in (d1, d2):
        d.qvel[0] = 3.0
    _, install, uninstall = _installer()
    step_loop(m, d1, samples=2, every=50, record=lambda k: None, install=install, uninstall=uninstall,
              events=[(13, lambda: None), (77, lambda: None)])
    mujoco.mj_step(m, d2, 100)
    assert np.array_equal(d1.qpos, d2.qpos) and np.array_equal(d1.qvel, d2.qvel)


def test_stops_early_and_checks_on_its_cadence():
    m, d = _model()
    checked, shown = [], []

    class Bar:
        def update(self, done, text=""):
            shown.append(done)

        def close(self):
            shown.append("closed")

    class Probe(Health):
        def check(self, data, k, t=None):
            checked.append(k)

    _, install, uninstall = _installer()
    n = step_loop(m, d, samples=100, every=1, record=lambda k: None, install=install, uninstall=uninstall,
                  health=Probe(name="p", timestep=1e-3), check_every=4, stop=lambda k: k >= 10, bar=Bar())
    assert n == 13  # stopped at the check after sample 10: samples 0..12
    assert checked == [4, 8, 12] and shown == [4, 8, 12, "closed"]


@pytest.mark.parametrize("how", ["interrupt", "error", "cancel"])
def test_every_way_out_releases_the_callbacks(how):
    """KeyboardInterrupt, an error in a sample or a cancellation: the kernel is uninstalled, the
    process-global lock released (the next run can install), and the error propagates."""
    m, d = _model()
    state, install, uninstall = _installer()
    cancel = threading.Event()

    def record(k):
        if k == 5:
            if how == "interrupt":
                raise KeyboardInterrupt
            if how == "error":
                raise SimulationError("sensor lost")
            cancel.set()

    exc = KeyboardInterrupt if how == "interrupt" else SimulationError
    with pytest.raises(exc, match=None if how == "interrupt" else ("sensor lost" if how == "error" else "cancelled")):
        step_loop(m, d, samples=50, every=2, record=record, install=install, uninstall=uninstall, check_every=1,
                  cancel=cancel, health=Health(name="p", timestep=1e-3))
    assert state == {"installed": 1, "removed": 1}
    mjcb.register(lambda m_, d_: None)  # free again
    mjcb.unregister()


# ---------------------------------------------------------------- the health check


def test_health_reports_divergence_with_cause_and_remedy():
    m, d = _model()
    d.time = 0.25
    d.qvel[0] = math.nan
    with pytest.raises(SimulationError, match=r"'p' diverged at t = 0\.25 s \(NaN in the state\).*halve --dt"):
        Health(name="p", timestep=1e-3).check(d, 1)
    with pytest.raises(SimulationError, match=r"e\.toml: t = 0\.25 s: the state became NaN/inf; cause: .*remedy"):
        Health(name="e.toml", timestep=1e-3, wording="air_engine").check(d, 1)
    d.qvel[0] = 400.0
    rows = np.ones((1, 1))
    with pytest.raises(SimulationError, match=r"diverged at t = 0\.25 s: a node turns at 3\.82e\+03 rev/min"):
        Health(name="p", timestep=1e-3, speed_rows=rows, speed_limit=100.0).check(d, 1)
    with pytest.raises(SimulationError, match=r"runaway crank speed 3820 rev/min \(limit 955\).*remedy"):
        Health(name="e", timestep=1e-3, wording="air_engine", speed_rows=rows, speed_limit=100.0).check(d, 1)
    Health(name="p", timestep=1e-3, speed_rows=rows, speed_limit=500.0).check(d, 1)  # within the limit


def test_health_checks_loop_and_gear_residuals_on_their_cadence():
    m, d = _model()
    loop = Health(name="p", timestep=1e-3, loop_residual=lambda data: 2e-3, loop_limit=1e-3, constraint_every=50)
    loop.check(d, 49)  # not due
    with pytest.raises(SimulationError, match=r"loop opened by 2 mm .*limit 1 mm.*halve --dt"):
        loop.check(d, 50)
    gear = Health(name="p", timestep=1e-3, gear_residual=lambda data: 0.1)
    with pytest.raises(SimulationError, match=r"a gear slipped by 100 mrad .*limit 50 mrad.*halve --dt"):
        gear.check(d, 1)
    with pytest.raises(SimulationError, match=r"timing gears slipped by 100 mrad.*remedy"):
        Health(name="e", timestep=1e-3, wording="air_engine", gear_residual=lambda data: 0.1).check(d, 1)


# ---------------------------------------------------------------- the air engine's kernel records


def test_air_engine_kernel_records_are_typed_by_kind():
    from vproto.assets import example_model
    from vproto.controllers.air_engine import valve_area
    from vproto.model.load import load_air_engine
    from vproto.results.air_engine import PROBES
    from vproto.sim.air_engine import Mechanism
    from vproto.sim.elements import KINDS, PROBE_DTYPE

    e = load_air_engine(example_model("air_engine"))
    b = Mechanism.of(e)
    kd = b.plan
    # the one kernel's kinds: the air engine has records of its four only, and compiles only those
    assert list(kd.records) == [k.NAME for k in KINDS]
    assert kd.kinds == ("air_valve_train", "air_cylinder", "air_crank", "starter")
    for k in KINDS:
        assert kd.records[k.NAME].dtype == k.DTYPE and kd.records[k.NAME].dtype.names  # named fields only
    assert set(PROBES) <= set(PROBE_DTYPE.names)  # every probe of the results is a field of the state's record
    vt = kd.records["air_valve_train"]
    assert list(vt["side"]) == [0, 1] and vt["k_contact"][0] == e.intake_valve.contact_stiffness
    assert kd.records["air_cylinder"]["area"][0] == e.geometry.piston_area
    q = b.qpos(math.radians(30.0))
    v = np.zeros(b.model.nv)
    w = 12.0
    v[b.dadr("crank")] = w
    act = np.array([1e-4, 300.0, 0, 0, 0, 0])
    kd.set("starter", torque=3.5)
    qfrc, dact, out = b.probe(q, v, act)
    o = dict(zip(PROBES, out))
    c = kd.records["air_crank"][0]
    th = math.tanh(w / c["w_smooth"])
    assert_allclose(o["load_torque"], -(c["load_c0"] * th + c["load_c1"] * w + c["load_c2"] * w * w), rtol=1e-14)
    assert_allclose(o["friction_torque"], -(c["fric_c0"] * th + c["fric_c1"] * w), rtol=1e-14)
    assert o["start_torque"] == 3.5
    assert qfrc[b.dadr("crank")] == o["load_torque"] + o["friction_torque"] + 3.5
    # the cylinder reads the valves' areas the valve train left: c_d A(lift) at the simulated lift
    valve = e.intake_valve
    assert o["area_in"] == valve.discharge_coefficient * valve_area(o["lift_in"], valve.diameter, valve.seat_angle,
                                                                    valve.port_area)
    assert qfrc[b.dadr("piston")] == o["gas_force"]
    kd.set("air_cylinder", area=0.0)  # a field written in place: no gas force
    qfrc, _, out = b.probe(q, v, act)
    assert qfrc[b.dadr("piston")] == 0.0 and dict(zip(PROBES, out))["gas_force"] == 0.0
