"""The air engine's element kinds as tables of any machine file: ``[[air_cylinder]]``, ``[[air_valve]]``,
``[[crank_load]]``, ``[[starter]]`` (``vproto/model/kinds/``; ``air_engine_machine`` lists them for the air
engine).  A machine file written from the air engine's kinds loads into the same machine and runs the
same start-up, bit for bit; the kernel refuses what its one probe record cannot hold."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

import vproto
from vproto.errors import ModelError
from vproto.model.air_engine_machine import air_engine_machine, air_engine_of
from vproto.model.fields import specs
from vproto.model.rigid_motion import rigid_motion

pytestmark = pytest.mark.mujoco


def _toml(machine) -> str:
    """A machine file with every field of the machine's nodes, gear and elements, in SI."""
    out = [f'name = "{machine.name}"\n', f'[analysis]\nstrokes = 2\nflywheel = "{machine.analysis.flywheel}"\n']
    for node in machine.inertias:
        out.append(f'[[inertia]]\nname = "{node.name}"\ninertia = {node.inertia!r}\n')
    for g in machine.gears:
        out.append(f'[[gear]]\nbetween = ["{g.between[0]}", "{g.between[1]}"]\nratio = {g.ratio!r}\n')
    for el in machine.elements:
        lines = [f"[[{el.table}]]"]
        for name in specs(type(el)):
            v = getattr(el, name)
            lines.append(f'{name} = "{v}"' if isinstance(v, str) else f"{name} = {v!r}")
        out.append("\n".join(lines) + "\n")
    return "\n".join(out)


@pytest.fixture(scope="module")
def engine():
    return air_engine_of(vproto.load("air_engine"))


@pytest.fixture(scope="module")
def machine(engine):
    return air_engine_machine(engine)


def test_a_machine_file_of_the_kinds_loads_into_the_same_machine(machine):
    loaded = vproto.loads_machine(_toml(machine))
    assert loaded.elements == machine.elements  # every field read back (frozen dataclasses compare by value)
    assert loaded.inertias == machine.inertias and loaded.gears == machine.gears
    assert [e.table for e in loaded.elements] == ["air_cylinder", "air_valve", "air_valve", "crank_load", "starter"]
    assert loaded.air_engine is None  # a machine file has no air engine's runs (its [air_engine] tables are the engine's file)


def test_the_loaded_machine_runs_the_air_engines_start_up_bit_for_bit(engine, machine):
    """The runtime of every machine on the loaded file, from the air engine's start state, against the air
    engine's own start-up (the same machine of kinds): equal to the last bit."""
    from vproto.sim.air_engine import simulate
    from vproto.sim.runtime import SimConfig, element_controllers
    from vproto.sim.runtime import simulate as run

    loaded = vproto.loads_machine(_toml(machine))
    h, T = engine.settings.timestep, 0.4
    every = round(engine.settings.record_interval / h)
    config = SimConfig(rpm=0.0, start="rest", duration=T, timestep=h, sample_rate=1 / (every * h), integrator="RK4",
                       check_timestep=False)
    th = engine.start.angle
    f = rigid_motion(loaded)
    r = run(loaded, config, controllers=element_controllers(loaded), initial=(f * th, 0 * f))
    a = simulate(engine, duration=T, progress=False)
    assert a.speed.max() > 5.0
    assert np.array_equal(r["node/crank/speed"], a.speed)
    assert np.array_equal(r["air_cylinder/cylinder/pressure"], a.signal("pressure"))


def test_the_kinds_check_their_fields_and_their_relations(machine):
    cyl, intake = machine.elements[0], machine.elements[1]
    with pytest.raises(ModelError, match=r"\[\[air_cylinder\]\] 'cylinder'.*supply_pressure.*above exhaust_pressure"):
        type(cyl)(**{**{n: getattr(cyl, n) for n in specs(type(cyl))}, "supply_pressure": 9e4})
    with pytest.raises(ModelError, match=r"\[\[air_cylinder\]\] 'cylinder'.*rod_mass"):
        type(cyl)(**{**{n: getattr(cyl, n) for n in specs(type(cyl))}, "rod_mass": 1.0})
    with pytest.raises(ModelError, match=r"\[\[air_valve\]\] 'intake'.*duration.*rise_angle"):
        type(intake)(**{**{n: getattr(intake, n) for n in specs(type(intake))}, "duration": math.radians(10)})
    with pytest.raises(ModelError, match=r"\[\[air_valve\]\].*field 'side'"):
        type(intake)(**{**{n: getattr(intake, n) for n in specs(type(intake))}, "side": "inlet"})


def test_one_cylinder_and_one_valve_per_side_per_machine(machine):
    """The air engine's kernel kinds share one probe record (the valves leave their flow areas there for the
    cylinder): a second cylinder or a second intake valve is refused with a clear error, not mixed up."""
    from dataclasses import replace

    from vproto.mujoco.build import build_spec
    from vproto.sim.runtime import element_controllers, kernel_plan

    def plan(m):
        b = build_spec(m, timestep=2e-5, integrator="RK4", driver=True, visuals=False)
        return kernel_plan(m, b, b.compile(), element_controllers(m))

    cyl, intake = machine.elements[0], machine.elements[1]
    two = replace(machine, inertias=machine.inertias + (replace(machine.inertias[0], name="crank2"),),
                  gears=machine.gears + (replace(machine.gears[0], between=("crank", "crank2"), ratio=1.0),),
                  elements=machine.elements + (replace(cyl, at="crank2", name="cylinder2"),))
    with pytest.raises(ModelError, match="one air cylinder per machine"):
        plan(two)
    both = replace(machine, elements=machine.elements + (replace(intake, name="intake2"),))
    with pytest.raises(ModelError, match="one intake and one exhaust valve per machine"):
        plan(both)


def test_the_cylinders_probes_close_the_ideal_gas_law(engine, machine):
    """p V = m R T at every sample of a run (the kernel's pressure against the gas states), to rounding."""
    from vproto.sim.air_engine import simulate

    r = simulate(engine, duration=0.3, progress=False)
    cyl = machine.elements[0]
    p, V = r.signal("pressure"), r.signal("volume")
    assert_allclose(p * V, r.signal("mass") * cyl.R * r.signal("temperature"), rtol=1e-12)


def test_an_elastic_mesh_on_the_air_engine_works_as_on_any_train(engine, machine):
    """Machines combine: the air engine drives a wheel through a ``[[mesh]]`` (pitch radii 30 and 60 mm, tooth
    stiffness 1e8 N/m) with its load and friction moved to the wheel (the load's slope scaled by the square
    of the ratio, 4, to keep the speed).  Over the second half of a 3 s start-up the wheel's momentum
    changes by the impulse of the tooth force and the load, ``J_w Δω = ∫(−F r_b + T_load) dt``, to the
    trapezoid rule's bound on the sampled forces, ``Δt/12 Σ|Δ²f|`` (measured 5e-9 of the load's impulse),
    and the wheel turns at −r_a/r_b of the crank to the mesh's compliance."""
    from dataclasses import replace

    from vproto.model.machine import Inertia, Mesh
    from vproto.sim.runtime import SimConfig, element_controllers
    from vproto.sim.runtime import simulate as run

    cyl, intake, exhaust, load, starter = machine.elements
    Jw, ra, rb = 0.02, 0.03, 0.06
    geared = replace(machine, inertias=machine.inertias + (Inertia(name="wheel", inertia=Jw),),
                     meshes=(Mesh(between=("crank", "wheel"), pitch_radius=(ra, rb), stiffness=1e8, damping=2e3),),
                     elements=(cyl, intake, exhaust, replace(load, at="wheel", load_linear=4 * load.load_linear),
                               starter))
    config = SimConfig(rpm=0.0, start="rest", duration=3.0, timestep=engine.settings.timestep, sample_rate=5000,
                       integrator="RK4", check_timestep=False)  # the air engine's step (its own check)
    th = engine.start.angle
    r = run(geared, config, controllers=element_controllers(geared),
            initial=(rigid_motion(geared) * th, np.zeros(4)))
    wc, ww, t = r["node/crank/speed"], r["node/wheel/speed"], r.time
    assert wc[-1] > 15.0  # it started and runs
    assert_allclose(ww[-1] / wc[-1], -ra / rb, rtol=1e-5)
    k = len(t) // 2
    wheel = -r["mesh/crank-wheel/force"][k:] * rb + r["crank_load/crank_load/load_torque"][k:] \
        + r["crank_load/crank_load/friction_torque"][k:]
    dt = float(t[1] - t[0])
    bound = dt / 12.0 * np.sum(np.abs(np.diff(wheel, 2)))
    assert_allclose(Jw * (ww[-1] - ww[k]), np.trapezoid(wheel, t[k:]), rtol=0, atol=bound)
    assert bound < 1e-3 * abs(np.trapezoid(r["crank_load/crank_load/load_torque"][k:], t[k:]))


def test_the_machine_and_the_description_are_one_engine(engine, machine):
    """``air_engine_of(air_engine_machine(e)) == e`` to the bit, for the shipped engine and for changes of every
    part a study varies (``AirEngine.replace``); a machine that is not an air engine's says what it lacks."""
    from dataclasses import replace

    assert air_engine_of(machine) == engine
    changed = engine.replace(**{"geometry.flywheel_inertia": 0.25, "supply.pressure": 1e6,
                                "intake_valve.duration": math.radians(46), "exhaust_valve.advance": math.radians(40),
                                "load.linear": 0.075, "start.speed": 80.0, "start.torque": 0.0,
                                "settings.duration": 3.0, "gas.heat_transfer_coefficient": 10.0})
    assert air_engine_of(air_engine_machine(changed)) == changed
    with pytest.raises(ModelError, match="field 'elements'.*one \\[\\[air_cylinder\\]\\].*0 \\[\\[air_cylinder\\]\\]"):
        air_engine_of(replace(machine, elements=machine.elements[1:]))
    with pytest.raises(ModelError, match=r"field 'air_engine_runs'.*an air engine's model file, with \[air_engine_runs\]"):
        air_engine_of(replace(machine, air_engine=None))


def test_a_node_on_a_twist_hinge_is_refused_with_the_remedy(machine):
    """In the relative formulation (an Euler-type integrator) a node down a shaft line turns on its shaft's
    twist hinge; the air engine's kernel kinds read the angle, the speed and put their torques on a node's
    own hinge, so each refuses such a node, naming the remedy, rather than run on a relative coordinate."""
    from dataclasses import replace

    from vproto.errors import BuildError
    from vproto.model.machine import Gear, Inertia, Shaft
    from vproto.mujoco.build import build_spec

    # a pulley geared to a motor, first in the file: the root of the crank's shaft line (a line's root is its
    # first gear node), the crank on its twist hinge
    line = replace(machine, inertias=(Inertia(name="pulley", inertia=0.01), Inertia(name="motor", inertia=0.01))
                   + machine.inertias, gears=(Gear(between=("pulley", "motor"), ratio=2.0),) + machine.gears,
                   shafts=(Shaft(name="belt", between=("pulley", "crank"), stiffness=1e4),))
    for kind in ("air_cylinder", "crank_load", "starter"):
        only = replace(line, elements=tuple(e for e in line.elements if e.table in (kind, "air_valve")))
        with pytest.raises(BuildError, match=rf"\[\[{kind}\]\].*'crank' must turn on a hinge of its own.*absolute"):
            build_spec(only, integrator="implicitfast", visuals=False)
    build_spec(line, integrator="RK4", visuals=False).compile()  # the absolute formulation takes it


def test_a_clutch_on_the_air_engine_works_as_on_any_train(machine):
    """Machines combine: a ``[[clutch]]`` (capacity 0.5 N m, engagement 0 until 1.5 s, full from 1.6 s) from
    the running engine's crank to a load wheel of 0.05 kg m² at rest, nothing else on the wheel.  Open, the
    wheel stays at rest exactly; fully engaged and slipping (the crank ahead by more than 5 rad/s, the slip
    law ``tanh(ω_slip / 0.1 rad/s)`` at 1 to 1e-40) the wheel takes the kinetic torque, so its speed rises
    at T_c/J = 10 rad/s² exactly: to rounding (1e-9 rad/s; RK4 integrates a constant acceleration
    exactly).  The runtime's element controllers include the clutches' friction, as they do the meshes'."""
    from dataclasses import replace

    from vproto.model.driveline import Clutch, EngagementPoint
    from vproto.model.machine import Inertia
    from vproto.sim.runtime import SimConfig, element_controllers
    from vproto.sim.runtime import simulate as run

    engine = air_engine_of(machine)
    J, capacity = 0.05, 0.5
    engagement = tuple(EngagementPoint(time=t, engagement=e) for t, e in ((0.0, 0.0), (1.5, 0.0), (1.6, 1.0)))
    driven = replace(machine, inertias=machine.inertias + (Inertia(name="wheel", inertia=J),),
                     clutches=(Clutch(name="clutch", between=("crank", "wheel"), capacity=capacity, state="open",
                                      engagement=engagement),))
    config = SimConfig(rpm=0.0, start="rest", duration=3.0, timestep=engine.settings.timestep, sample_rate=5000,
                       integrator="RK4", check_timestep=False)
    f = rigid_motion(driven)
    r = run(driven, config, controllers=element_controllers(driven), initial=(f * engine.start.angle, 0 * f))
    t, crank, wheel = r.time, r["node/crank/speed"], r["node/wheel/speed"]
    assert np.all(wheel[t < 1.5] == 0.0)
    slip = (t >= 1.7) & (t <= 2.9)
    assert np.min(crank[slip] - wheel[slip]) > 5.0
    assert_allclose(wheel[slip], wheel[slip][0] + capacity / J * (t[slip] - t[slip][0]), rtol=0, atol=1e-9)


def test_an_observer_sees_the_kernel_probes_of_each_sample(machine):
    """A run's observer (the co-simulation's and the FMU's outputs) reads each sample's probes as the run
    gives them at its end, the kernel's probe record too (it had no kernel plan: a TypeError)."""
    from vproto.sim.runtime import SimConfig, simulate

    rows = {}

    def observe(k, t, probe):
        values, labels, _ = probe()
        rows[k] = dict(zip(labels, values[0]))

    r = simulate(machine, SimConfig(rpm=300.0, duration=0.05, progress=False), observer=observe)
    for name in ("air_cylinder/cylinder/pressure", "node/crank/speed"):
        assert np.array_equal([rows[k][name] for k in range(len(r.time))], r[name])


@pytest.mark.parametrize("seed", range(4))
def test_generated_load_trains_on_the_air_engine_keep_the_wheels_momentum(engine, machine, seed):
    """Machines combine, on generated trains: the air engine drives a load wheel of random inertia through a
    ``[[mesh]]`` (random pitch radii, ratios 1/3 to 3, random tooth stiffness) or an elastic ``[[shaft]]``
    (random stiffness and damping), its load and friction moved to the wheel (the load's slope scaled by the
    square of the speed ratio).  Over the last third of a 1.5 s start-up the wheel's momentum changes by the
    impulse of what acts on it, to the trapezoid rule's bound on the sampled torques; a mesh's wheel turns at
    −r_a/r_b of the crank, a shaft's at the crank's speed, to the coupling's compliance."""
    from dataclasses import replace

    from vproto.model.machine import Inertia, Mesh, Shaft
    from vproto.sim.runtime import SimConfig, element_controllers
    from vproto.sim.runtime import simulate as run

    rng = np.random.default_rng(100 + seed)
    cyl, intake, exhaust, load, starter = machine.elements
    Jw = float(rng.uniform(0.005, 0.05))
    if seed % 2 == 0:
        ra = float(rng.uniform(0.02, 0.05))
        rb = ra * float(np.exp(rng.uniform(np.log(1 / 3), np.log(3))))
        ratio = -ra / rb
        link = {"meshes": (Mesh(between=("crank", "wheel"), pitch_radius=(ra, rb),
                                stiffness=float(rng.uniform(2e7, 1e8)), damping=2e3),)}
    else:
        ratio = 1.0
        link = {"shafts": (Shaft(name="line", between=("crank", "wheel"), stiffness=float(rng.uniform(2e3, 2e4)),
                                 damping=float(rng.uniform(0.05, 1.0))),)}
    train = replace(machine, inertias=machine.inertias + (Inertia(name="wheel", inertia=Jw),),
                    elements=(cyl, intake, exhaust, replace(load, at="wheel", load_linear=load.load_linear / ratio**2),
                              starter), **link)
    config = SimConfig(rpm=0.0, start="rest", duration=1.5, timestep=engine.settings.timestep, sample_rate=5000,
                       integrator="RK4", check_timestep=False)
    r = run(train, config, controllers=element_controllers(train),
            initial=(rigid_motion(train) * engine.start.angle, np.zeros(4)))
    wc, ww, t = r["node/crank/speed"], r["node/wheel/speed"], r.time
    assert wc[-1] > 5.0  # it started and runs
    k = 2 * len(t) // 3
    on_wheel = r["crank_load/crank_load/load_torque"][k:] + r["crank_load/crank_load/friction_torque"][k:]
    if seed % 2 == 0:
        on_wheel = on_wheel - r["mesh/crank-wheel/force"][k:] * rb
        assert_allclose(ww[-1] / wc[-1], ratio, rtol=2e-4)
    else:
        on_wheel = on_wheel + r["shaft/line/torque"][k:]
        assert_allclose(np.mean(ww[k:]), np.mean(wc[k:]), rtol=2e-3)
    dt = float(t[1] - t[0])
    bound = dt / 12.0 * np.sum(np.abs(np.diff(on_wheel, 2)))
    assert_allclose(Jw * (ww[-1] - ww[k]), np.trapezoid(on_wheel, t[k:]), rtol=0, atol=bound)
    assert bound < 1e-2 * np.trapezoid(np.abs(r["crank_load/crank_load/load_torque"][k:]), t[k:])
