"""The valve train (:mod:`vproto.model.kinds.valve_train`) and the I4 that carries one (machines combine).

Closed forms of the "1 − cos" lobe (lift L over the cam angle D), valve mass m, spring k with preload P:

* mean inertia on the camshaft ``count · m · mean(h'²) = count · m π L² / (4 D)``;
* cam torque ``T(φ) = −Σ (m h'' Ω² + k h + P) h'``, zero mean (exact derivatives), its harmonics those of
  the integral ``(1/π) ∫ T cos(jφ) dφ`` (the sweep's load);
* the float speed ``Ω_f² = (k L + P) D² / (2 π² m L)``, where the spring just holds the valve at the peak.

The MuJoCo valves are bodies on their springs pressed by the kernel's contact law (stiffness 1e7 N/m),
so their lift trails the cam's by the contact's deflection (F / k_c, 3e-5 m here) and the cam torque
follows the closed form within 1.5 % rms below half the float speed (0.72 % measured when this was
written); above the float speed the valves leave their cams.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.integrate import quad

import vproto
from vproto.controllers import valve_train as core
from vproto.lumped.excitation import Drive
from vproto.lumped.twin import LumpedTwin
from vproto.model.kinds.valve_train import ValveTrain
from vproto.model.machine import AnalysisSettings


def _valves(**kw) -> ValveTrain:
    base = dict(at="camshaft", count=2, phase=0.3, lift=0.008, duration=math.radians(120), mass=0.08,
                stiffness=4e4, preload=250.0)
    return ValveTrain(**{**base, **kw})


def _held(vt: ValveTrain) -> vproto.Machine:
    """The camshaft alone, heavy enough to turn at its mean speed."""
    return vproto.Machine(name="camshaft", inertias=(vproto.Inertia(name="camshaft", inertia=5.0),), elements=(vt,),
                          analysis=AnalysisSettings(strokes=2, max_order=12.0))


@pytest.mark.analytic
@pytest.mark.parametrize("count,duration", [(1, 90.0), (3, 120.0), (4, 200.0)])
def test_the_lift_law_the_mean_inertia_and_the_torque_harmonics_are_the_closed_forms(count, duration):
    vt = _valves(count=count, duration=math.radians(duration))
    L, D = vt.lift, vt.duration
    psi = np.linspace(-math.pi, math.pi, 2001)
    h, h1, h2 = core.lift_profile(psi, L, D)
    assert_allclose(h, [core.lift(p, L, D) for p in psi], rtol=0, atol=1e-15)
    assert_allclose(np.gradient(h, psi)[np.abs(psi) < 0.45 * D], h1[np.abs(psi) < 0.45 * D], rtol=1e-4, atol=1e-9)
    assert_allclose(np.gradient(h1, psi)[np.abs(psi) < 0.45 * D], h2[np.abs(psi) < 0.45 * D], rtol=1e-4, atol=1e-7)
    mean = quad(lambda p: core.lift_rate(p, L, D) ** 2, -D / 2, D / 2)[0] / (2 * math.pi)
    assert_allclose(vt.mean_inertia, count * vt.mass * mean, rtol=1e-12)
    assert_allclose(vt.mean_inertia, count * vt.mass * math.pi * L**2 / (4 * D), rtol=1e-15)
    W = 150.0
    T = lambda p: float(vt.cam_torque(np.array([p]), W)[0])  # noqa: E731
    cuts = sorted({(pk + s * D / 2) % (2 * math.pi) for pk in vt.peaks() for s in (-1, 0, 1)})
    mean_T = sum(quad(T, a, b, limit=200)[0] for a, b in zip([0.0] + cuts, cuts + [2 * math.pi])) / (2 * math.pi)
    assert abs(mean_T) < 1e-9 * max(abs(T(p)) for p in np.linspace(0, 2 * math.pi, 361))
    u = 0.5  # a four-stroke camshaft: cam harmonic j is crank order j / 2
    drive = Drive(rpm=np.array([2 * W * 30 / math.pi]), factors={"camshaft": u}, max_order=12.0)
    orders = vt.orders(drive)
    assert all(abs(round(o / u / count) - o / u / count) < 1e-9 for o in orders)  # multiples of the lobe count
    got, want = [], []
    for o in orders[:4]:
        j = round(o / u)
        pieces = list(zip([0.0] + cuts, cuts + [2 * math.pi]))
        a = sum(quad(lambda p: T(p) * math.cos(j * p), x, y, limit=200)[0] for x, y in pieces) / math.pi
        b = sum(quad(lambda p: T(p) * math.sin(j * p), x, y, limit=200)[0] for x, y in pieces) / math.pi
        ((node, amp),) = vt.harmonic_torques(o, drive)
        assert node == "camshaft"
        got.append(amp[0])
        want.append(a - 1j * b)
    # the sampled harmonics (HARMONIC_POINTS a revolution) of a torque with kinks: an error ~ (2π/N)² = 1.5e-7
    # of the torque's scale, whatever the harmonic
    assert_allclose(got, want, rtol=0, atol=1e-6 * max(abs(x) for x in want))
    # the camshaft turning backwards (a gear of negative ratio): the conjugate phasor
    back = Drive(rpm=drive.rpm, factors={"camshaft": -u}, max_order=12.0)
    assert_allclose(vt.harmonic_torques(orders[0], back)[0][1], np.conj(vt.harmonic_torques(orders[0], drive)[0][1]))


@pytest.mark.analytic
def test_the_float_speed_is_where_the_spring_just_holds_the_valve_at_the_peak():
    vt = _valves()
    W = vt.float_speed()
    peak_force = lambda w: vt.mass * core.lift_acceleration(0.0, vt.lift, vt.duration) * w**2 + \
        vt.stiffness * vt.lift + vt.preload  # noqa: E731
    assert_allclose(peak_force(W), 0.0, atol=1e-9 * vt.preload)
    assert peak_force(0.99 * W) > 0 > peak_force(1.01 * W)


@pytest.mark.mujoco
def test_mujoco_valves_follow_their_cams_and_the_cam_torque_is_the_closed_form():
    from vproto.sim.runtime import SimConfig, simulate

    vt = _valves()
    rpm = 0.35 * vt.float_speed() * 30 / math.pi  # about a third of the float speed
    run = simulate(_held(vt), SimConfig(rpm=rpm, cycles=30))
    S = int(run.meta["samples_per_cycle"])
    th, w = run["node/camshaft/angle"][-10 * S:], run["node/camshaft/speed"][-10 * S:]
    T = run["valve_train/camshaft_valves/torque"][-10 * S:]
    Tc = vt.cam_torque(th, w)
    assert np.sqrt(np.mean((T - Tc) ** 2)) < 1.5e-2 * np.sqrt(np.mean(Tc**2))
    for k, peak in enumerate(vt.peaks()):
        h = core.lift_profile(np.angle(np.exp(1j * (th - peak))), vt.lift, vt.duration)[0]
        x = run[f"valve_train/camshaft_valves/lift{k}"][-10 * S:]
        # on the cam, less the contact's deflection under at most the spring's force at full lift
        assert np.abs(x - h).max() < 2.0 * (vt.stiffness * vt.lift + vt.preload) / vt.contact_stiffness


@pytest.mark.mujoco
def test_above_the_float_speed_the_valves_leave_their_cams():
    from vproto.sim.runtime import SimConfig, simulate

    vt = _valves()
    rpm = 1.3 * vt.float_speed() * 30 / math.pi
    run = simulate(_held(vt), SimConfig(rpm=rpm, cycles=12, check_timestep=False))
    S = int(run.meta["samples_per_cycle"])
    th = run["node/camshaft/angle"][-6 * S:]
    h = core.lift_profile(np.angle(np.exp(1j * (th - vt.peaks()[0]))), vt.lift, vt.duration)[0]
    x = run["valve_train/camshaft_valves/lift0"][-6 * S:]
    assert (x - h).max() > 20 * (vt.stiffness * vt.lift + vt.preload) / vt.contact_stiffness  # floats above
    assert run["valve_train/camshaft_valves/force0"][-6 * S:].min() == 0.0  # the contact opens


@pytest.mark.cli
def test_the_i4_with_its_valve_train_through_modes_sweep_and_simulate():
    """``examples/i4_valve_train.toml``: the camshaft at half speed on its belt; the valve train's torque
    in the crank's order spectrum; MuJoCo's real valves against the twin at 3000 rev/min."""
    m = vproto.load("i4_valve_train")
    assert {"cam_sprocket", "camshaft"} <= set(m.node_names)
    assert_allclose(LumpedTwin.from_machine(m).rigid_motion[m.node_names.index("camshaft")], 0.5, rtol=1e-15)
    from vproto.model.rigid_motion import node_inertias

    twin = LumpedTwin.from_machine(m)  # the valves' mean inertia on the camshaft, the twin's and the rigid train's
    cam = m.node_names.index("camshaft")
    assert_allclose(twin.J[cam], 1.8e-3 + sum(v.mean_inertia for v in m.of_kind("valve_train")), rtol=1e-15)
    assert_allclose(twin.J[:len(m.node_names)], node_inertias(m), rtol=0, atol=0)
    modes = json.loads(subprocess.run([sys.executable, "-m", "vproto", "modes", "i4_valve_train", "--json"],
                                      capture_output=True, text=True, check=True).stdout)
    assert len(modes["frequencies_hz"]) == len(LumpedTwin.from_machine(m).coordinates) - 1  # less the gear, the rigid mode
    sw = json.loads(subprocess.run([sys.executable, "-m", "vproto", "sweep", "i4_valve_train", "--rpm",
                                    "1000:6000:1000", "--orders", "2", "4", "8", "--json"],
                                   capture_output=True, text=True, check=True).stdout)
    assert set(sw["amplitude_deg"]["camshaft"]) == {"2", "4", "8"}
    # the valves' torque alone (the cylinders' pressure and inertia taken out) drives the crank at orders 2, 4, 6, 8
    import dataclasses

    valves_only = dataclasses.replace(m, cylinders=())
    r = vproto.sweep(valves_only, [3000.0], orders=[2.0, 4.0, 6.0, 8.0])
    nose = r.node_names.index("nose")
    assert np.all(np.abs(r.response[0, :, nose]) > 0)
    assert r.orders == (2.0, 4.0, 6.0, 8.0)
    p = subprocess.run([sys.executable, "-m", "vproto", "simulate", "i4_valve_train", "--rpm", "3000", "--cycles", "60",
                        "--json"], capture_output=True, text=True, check=True)
    td = json.loads(p.stdout)["amplitude_deg"]
    fd = vproto.sweep(m, [3000.0], orders=[2.0])
    for node in ("nose", "flywheel", "camshaft"):
        want = math.degrees(abs(fd.response[0, 0, fd.node_names.index(node)]))
        assert_allclose(td[node]["2"], want, rtol=2e-2)  # 0.03 % to 0.5 % measured (100 cycles)


@pytest.mark.validation
def test_a_sweep_past_the_float_speed_warns_and_a_step_too_large_for_the_contact_is_refused():
    from vproto.errors import SimulationError
    from vproto.sim.runtime import SimConfig, simulate

    vt = _valves()
    top = vt.float_speed() * 30 / math.pi
    quiet = vproto.sweep(_held(vt), [0.5 * top, 0.9 * top])
    assert quiet.implausible == ()
    loud = vproto.sweep(_held(vt), [0.5 * top, 1.2 * top, 1.5 * top])
    (w,) = loud.implausible
    assert (w.element, w.field) == ("[[valve_train]] 'camshaft_valves'", "stiffness")
    assert f"from {1.2 * top:.6g} rev/min" in str(w) and f"{top:.6g} rev/min of the camshaft" in str(w)
    stiff = _valves(contact_stiffness=1e9)
    f = math.sqrt((1e9 + stiff.stiffness) / stiff.mass) / (2 * math.pi)
    with pytest.raises(SimulationError, match=rf"valve on its cam contact .*\({f:.0f} Hz\).*--dt"):
        simulate(_held(stiff), SimConfig(rpm=1000.0, cycles=5))


@pytest.mark.mujoco
def test_mujoco_modes_at_rest_are_refused_with_the_reason():
    from vproto.mujoco.linearise import mujoco_modes

    with pytest.raises(vproto.UsageError, match="linearised at rest.*valve_train.*compiled kernel.*engine 'lumped'"):
        mujoco_modes(_held(_valves()))
