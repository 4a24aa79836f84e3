"""The controllers' pure physics cores against their definitions.

* ``table_pressure`` (the numba core the compiled kernel calls) equals
  ``PressureTables.at`` (the sweep's rule: linear in angle, periodic over
  720 deg, linear in speed between tables, nearest table outside) once the
  tables are resampled on the kernel's uniform grid;
* ``governor_torque`` is the spring-damper / PI law of ``vproto.lumped.governor``;
* ``vproto.sim.kernel.kernel_torques`` writes, for a small machine, exactly the
  generalised forces the controllers stand for: ``−p·A`` on the piston slide,
  ``c·Ω_ref`` of the reference dampers, ``A cos(n θ_ref + φ)`` and the
  governor torque on the node's hinge and every ancestor hinge (the nested
  MuJoCo topology), the ramp acceleration on the driver.

Only the last test builds a MuJoCo model (for its dof layout); it is also
marked ``mujoco``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from vproto.assets import example_model
from vproto.controllers.gas_pressure import table_pressure
from vproto.model.pressure import piston_gas_force, pressure_angle, resample_tables
from vproto.controllers.governor import governor_torque
from vproto.lumped.excitation import table_weights
from vproto.model.files import load_machine
from vproto.model.pressure import PressureTable, PressureTables
from vproto.sim.runtime import TABLE_POINTS

pytestmark = pytest.mark.analytic

CYCLE = 4.0 * math.pi


@pytest.fixture(scope="module")
def i4():
    return load_machine(example_model("i4_crank"))


def _kernel_tables(tables: PressureTables, n_angles: int = TABLE_POINTS):
    speeds, grid = resample_tables(tables, n_angles)
    return np.ascontiguousarray(grid.ravel()), speeds


def _random_states(rng, speeds, n=400):
    """Angles over several cycles (negative too) and speeds below, inside and above the table range."""
    psi = rng.uniform(-3 * CYCLE, 3 * CYCLE, n)
    psi[:8] = [0.0, CYCLE, -CYCLE, CYCLE - 1e-12, 2 * CYCLE, -1e-13, math.pi, 3 * math.pi]
    rpm = rng.uniform(0.5 * speeds[0], 1.3 * speeds[-1], n)
    rpm[:6] = [speeds[0], speeds[-1], speeds[0] - 1.0, speeds[-1] + 1.0, 0.0, float(np.mean(speeds[:2]))]
    return psi, rpm


def test_table_pressure_equals_pressure_tables_at(i4):
    """The shipped 1-deg tables on the kernel's 0.25-deg grid: the resampling is exact (the grid holds
    the table's own points), so the two interpolations agree to rounding (measured ≤ 1e-9 Pa)."""
    tables = i4.cylinders[0].pressure
    flat, speeds = _kernel_tables(tables)
    rng = np.random.default_rng(1)
    psi, rpm = _random_states(rng, speeds)
    got = np.array([table_pressure(flat, 0, speeds.size, TABLE_POINTS, speeds, r, p) for p, r in zip(psi, rpm)])
    want = np.array([float(tables.at(r, p)) for p, r in zip(psi, rpm)])
    scale = max(float(np.max(np.abs(want))), 1.0)
    assert np.max(np.abs(got - want)) <= 1e-12 * scale * 10
    # outside the speed range the nearest table is used
    assert table_pressure(flat, 0, speeds.size, TABLE_POINTS, speeds, 10.0, 0.3) == pytest.approx(
        float(tables.tables[0].at(0.3)), rel=1e-12)
    assert table_pressure(flat, 0, speeds.size, TABLE_POINTS, speeds, 1e5, 0.3) == pytest.approx(
        float(tables.tables[-1].at(0.3)), rel=1e-12)


def test_table_pressure_second_set_and_union_of_speeds():
    """Two sets with different speed lists, resampled onto the union of speeds as ``simulate`` does
    (``table_weights @ grid``: exact, the interpolation is piecewise linear in speed): the core with
    ``tset = 1`` reads the second set, and both sets keep their own nearest-table rule outside
    their own range."""
    ang = np.radians(np.arange(720.0))

    def table(rpm, k):
        return PressureTable(rpm=rpm, angle=ang, pressure=1e5 * (1.0 + k * (1.0 + np.cos(ang - 0.3 * k)) ** 3))

    a = PressureTables(prefix="a", tables=(table(1000.0, 1.0), table(3000.0, 4.0)))
    b = PressureTables(prefix="b", tables=(table(2000.0, 2.0), table(4000.0, 6.0), table(5000.0, 3.0)))
    union = np.unique(np.concatenate([a.speeds_rpm, b.speeds_rpm]))
    data = []
    for t in (a, b):
        sp, grid = resample_tables(t, TABLE_POINTS)
        data.append(table_weights(sp, union) @ grid)
    flat = np.ascontiguousarray(np.stack(data).ravel())
    rng = np.random.default_rng(2)
    psi, rpm = _random_states(rng, union, n=300)
    for tset, t in enumerate((a, b)):
        got = np.array([table_pressure(flat, tset, union.size, TABLE_POINTS, union, r, p) for p, r in zip(psi, rpm)])
        want = np.array([float(t.at(r, p)) for p, r in zip(psi, rpm)])
        assert np.max(np.abs(got - want)) <= 1e-9 * np.max(np.abs(want))


def test_table_pressure_off_grid_table_error_bounded():
    """A table whose points are not on the kernel grid (every 0.7 deg): the kernel interpolates the
    resampled polyline, so the error is bounded by the polyline's curvature over one grid cell,
    ``max|Δ²p| / 8`` per cell pair (here a smooth trace: < 0.1 % of the peak)."""
    ang = np.radians(np.arange(0.0, 720.0, 0.7))
    p = 1e5 * (1.0 + 40.0 * np.exp(-((ang - 0.25) / 0.35) ** 2))
    t = PressureTables(prefix="x", tables=(PressureTable(rpm=2000.0, angle=ang, pressure=p),))
    flat, speeds = _kernel_tables(t)
    psi = np.random.default_rng(3).uniform(0.0, CYCLE, 500)
    got = np.array([table_pressure(flat, 0, 1, TABLE_POINTS, speeds, 2000.0, x) for x in psi])
    want = t.at(2000.0, psi)
    d2 = np.max(np.abs(np.diff(p, 2)))
    assert np.max(np.abs(got - want)) <= d2  # one second difference of the source polyline
    assert np.max(np.abs(got - want)) <= 1e-3 * p.max()


def test_piston_gas_force_is_table_pressure_times_area(i4):
    c = i4.cylinders[2]
    theta = np.linspace(-2.0, 15.0, 97)
    f = piston_gas_force(c, theta, 3100.0)
    assert np.allclose(f, c.pressure.at(3100.0, pressure_angle(c, theta)) * c.piston_area, rtol=1e-14, atol=0)
    assert np.allclose(pressure_angle(c, theta), theta - c.tdc_angle, rtol=0, atol=1e-15)  # e = 0 here


def test_governor_torque_formula_and_pi_equivalence():
    rng = np.random.default_rng(4)
    for _ in range(50):
        k, c = rng.uniform(0, 1e3, 2)
        th_r, w_r, th, w = rng.normal(size=4) * [10.0, 300.0, 10.0, 300.0]
        assert governor_torque(k, c, th_r, w_r, th, w) == pytest.approx(k * (th_r - th) + c * (w_r - w), rel=1e-14,
                                                                        abs=1e-12)
    # PI on speed: T = kp e + ki ∫e dt with e = Ω_ref − ω; the integral of e is θ_ref − θ
    kp, ki = 3.0, 40.0
    t = np.linspace(0.0, 1.0, 20001)
    w_ref = 100.0 + 0.0 * t
    w = 100.0 + np.sin(7 * t)
    theta = np.concatenate([[0.0], np.cumsum(0.5 * (w[1:] + w[:-1]) * np.diff(t))])
    theta_ref = w_ref * t
    e = w_ref - w
    integral = np.concatenate([[0.0], np.cumsum(0.5 * (e[1:] + e[:-1]) * np.diff(t))])
    got = np.array([governor_torque(ki, kp, a, b, c, d) for a, b, c, d in zip(theta_ref, w_ref, theta, w)])
    assert np.allclose(got, kp * e + ki * integral, rtol=0, atol=1e-9)


# ---------------------------------------------------------------- the compiled kernel

def _small_machine(i4):
    """Three nodes in a chain, one slider-crank (with a kinematic offset) on the middle one, an
    absolute damper, two harmonic excitations and a governor at the end node."""
    from vproto.model.kinds.damper import Damper
    from vproto.model.kinds.excitation import Excitation
    from vproto.model.machine import Cylinder, Governor, Inertia, Machine, Shaft

    cyl = i4.cylinders[0]
    return Machine(
        name="small",
        inertias=(Inertia(name="n0", inertia=0.01), Inertia(name="n1", inertia=0.02), Inertia(name="n2", inertia=0.2)),
        shafts=(Shaft(name="s0", between=("n0", "n1"), stiffness=1e5, damping=1.0),
                Shaft(name="s1", between=("n1", "n2"), stiffness=2e5, damping=2.0)),
        elements=(Damper(at="n2", damping=3.5),
                  Excitation(at="n1", order=2.0, amplitude=40.0, phase=0.4),
                  Excitation(at="n0", order=4.5, amplitude=-7.0, phase=-1.1)),
        cylinders=(Cylinder(name="c1", at="n1", bore=0.08, throw=0.04, rod_length=0.13, reciprocating_mass=0.4,
                            tdc_angle=math.radians(30.0), offset=0.002, pin_offset=0.001, damping=1.5,
                            pressure=cyl.pressure, motored_pressure=cyl.motored_pressure),),
        governor=Governor(at="n2", stiffness=55.0, damping=4.0),
    )


@pytest.mark.mujoco
@pytest.mark.parametrize("misfire", [(), ("c1",)])
def test_kernel_torques_are_the_controllers_generalised_forces(i4, misfire):
    from vproto.model import slider_crank
    from vproto.mujoco.build import build_spec
    from vproto.sim.kernel import kernel_torques
    from vproto.sim.runtime import SimConfig, default_controllers, kernel_plan

    m = _small_machine(i4)
    rpm = 2600.0
    build = build_spec(m, timestep=1e-4, integrator="RK4", driver=True)
    model = build.compile()
    accel, w_end = 150.0, rpm * math.pi / 30 * 1.5
    kplan = kernel_plan(m, build, model, default_controllers(m, SimConfig(rpm=rpm, cycles=1, misfire=misfire)),
                        ramp_accel=accel, ramp_end=w_end)

    def dof(joint: str) -> int:
        return int(model.jnt_dofadr[model.joint(joint).id])

    hinge = {n: dof(build.node_joint[n]) for n in m.node_names}
    drv = dof(build.driver_joint)
    piston = dof(build.cylinder_piston_joint["c1"])
    A = build.node_map(model)
    cyl = m.cylinders[0]
    tables = cyl.motored_pressure if misfire else cyl.pressure
    rng = np.random.default_rng(5)
    for trial in range(40):
        qpos = rng.normal(size=model.nq) * 3.0
        qvel = rng.normal(size=model.nv) * 50.0
        qvel[drv] = rng.uniform(100.0, 600.0) * (1 if trial % 4 else -0.1)  # also a negative reference speed
        theta, omega = A @ qpos[:model.nv], A @ qvel
        th_ref, w_ref = qpos[drv], qvel[drv]
        want = np.zeros(model.nv)

        def torque_on(node: str, t: float) -> None:  # a torque on a node: its hinge and every ancestor hinge
            for a in build.ancestors(node):
                want[hinge[a]] += t

        g = m.governor
        i = m.node_names.index(g.at)
        torque_on(g.at, g.stiffness * (th_ref - theta[i]) + g.damping * (w_ref - omega[i]))
        torque_on("n2", 3.5 * w_ref)  # [[damper]]: the model damps −cω, the kernel adds cΩ_ref
        torque_on("n1", 1.5 * w_ref)  # cylinder damping
        for x in m.of_kind("excitation"):
            torque_on(x.at, x.amplitude * math.cos(x.order * th_ref + x.phase))
        speed_rpm = omega[i] * 30 / math.pi  # tables are read at the governed node's speed
        psi = theta[1] - cyl.tdc_angle - slider_crank.tdc_angle_offset(cyl.throw, cyl.rod_length, cyl.eccentricity)
        want[piston] -= float(tables.at(speed_rpm, psi)) * cyl.piston_area
        if w_ref < w_end:
            want[drv] += accel
        got = kernel_torques(kplan, qpos, qvel)
        scale = np.max(np.abs(want))
        assert np.allclose(got, want, rtol=0, atol=1e-11 * scale), (trial, got - want)
