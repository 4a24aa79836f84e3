"""The air engine as a :class:`~vproto.model.machine.Machine` of element kinds and back:
:func:`air_engine_machine` and :func:`air_engine_of`.

The machine has three nodes: ``crank`` (the crankshaft with its timing gear), ``flywheel`` keyed to it (a
rigid ``[[gear]]`` of ratio 1) and ``camshaft`` (the 1:1 timing gears, an external mesh: a ``[[gear]]`` of
ratio −1); an ``[[air_cylinder]]`` and the ``[[crank_load]]`` and ``[[starter]]`` on the crank, an
``[[air_valve]]`` per side on the camshaft; one working cycle per revolution (a two-stroke's cycle angle).
What the runs and studies take beside the elements is its :class:`~vproto.model.air_engine_runs.AirEngineRuns`
(``Machine.air_engine``).  :func:`air_engine_of` reads the :class:`~vproto.model.air_engine.AirEngine`
description (the parameters the air engine's studies vary) back from such a machine: the two are one
engine, to the bit.
"""

from __future__ import annotations

from dataclasses import fields

from vproto.errors import ModelError
from vproto.model.air_engine import AirEngine, CylinderGeometry, Gas, Geometry, Reservoir, Start, Valve
from vproto.model.air_engine_runs import AirEngineRuns
from vproto.model.kinds.air_cylinder import AirCylinder
from vproto.model.kinds.air_valve import AirValve
from vproto.model.kinds.crank_load import CrankLoad
from vproto.model.kinds.starter import Starter
from vproto.model.machine import AnalysisSettings, Gear, Inertia, Machine

__all__ = ["air_engine_machine", "air_engine_of"]

NODES = ("crank", "flywheel", "camshaft")


def _fields_of(record, cls) -> dict:
    return {f.name: getattr(record, f.name) for f in fields(cls)}


def air_engine_machine(engine: AirEngine) -> Machine:
    """``engine`` as a machine of element kinds (the module docstring)."""
    e = engine
    g = e.geometry
    elements = (
        AirCylinder(at="crank", **_fields_of(g, CylinderGeometry), **_fields_of(e.gas, Gas),
                    supply_pressure=e.supply.pressure, supply_temperature=e.supply.temperature,
                    exhaust_pressure=e.exhaust.pressure, exhaust_temperature=e.exhaust.temperature,
                    linear_ratio=e.settings.linear_ratio),
        AirValve(at="camshaft", side="intake", **_fields_of(e.intake_valve, Valve)),
        AirValve(at="camshaft", side="exhaust", **_fields_of(e.exhaust_valve, Valve)),
        CrankLoad(at="crank", load_constant=e.load.constant, load_linear=e.load.linear,
                  load_quadratic=e.load.quadratic, friction_constant=e.friction.constant,
                  friction_viscous=e.friction.viscous, smoothing_speed=e.friction.smoothing_speed),
        Starter(at="crank", torque=e.start.torque, duration=e.start.duration),
    )
    runs = AirEngineRuns.of(e.description, e.start, e.settings, e.studies)
    return Machine(name=e.name, inertias=(Inertia(name="crank", inertia=g.crank_inertia),
                                          Inertia(name="flywheel", inertia=g.flywheel_inertia),
                                          Inertia(name="camshaft", inertia=g.camshaft_inertia)),
                   gears=(Gear(between=("crank", "flywheel"), ratio=1.0),
                          Gear(between=("crank", "camshaft"), ratio=-1.0)),
                   analysis=AnalysisSettings(strokes=2, flywheel="flywheel"), source=e.source, elements=elements,
                   air_engine=runs)


def air_engine_of(machine: Machine) -> AirEngine:
    """The :class:`~vproto.model.air_engine.AirEngine` description of an air engine's machine (one made by
    :func:`air_engine_machine`, or edited from one: its nodes, gears and elements as the module docstring
    lists them)."""
    runs = machine.air_engine
    if runs is None:
        raise ModelError(file=machine.source, element="model file", field="air_engine_runs",
                         allowed="an air engine's model file, with [air_engine_runs] (examples/air_engine.toml; "
                                 "crank-train, compressor and driveline models have none)", given="none")
    node = {n.name: n.inertia for n in machine.inertias}
    one = {t: machine.of_kind(t) for t in ("air_cylinder", "air_valve", "crank_load", "starter")}
    valves = {v.side: v for v in one["air_valve"]}
    if (set(NODES) - set(node) or len(one["air_cylinder"]) != 1 or set(valves) != {"intake", "exhaust"}
            or len(one["air_valve"]) != 2 or len(one["crank_load"]) != 1 or len(one["starter"]) != 1):
        raise ModelError(file=machine.source, element="machine", field="elements",
                         allowed=f"an air engine's nodes {list(NODES)}, one [[air_cylinder]], an intake and an exhaust "
                                 "[[air_valve]], one [[crank_load]] and one [[starter]]",
                         given=f"nodes {sorted(node)}, " + ", ".join(f"{len(v)} [[{t}]]" for t, v in one.items()))
    cyl, load, starter = one["air_cylinder"][0], one["crank_load"][0], one["starter"][0]
    geometry = Geometry(**_fields_of(cyl, CylinderGeometry), crank_inertia=node["crank"],
                        flywheel_inertia=node["flywheel"], camshaft_inertia=node["camshaft"])
    plain = {side: Valve(**_fields_of(valves[side], Valve)) for side in valves}
    return AirEngine(name=machine.name, description=runs.description, geometry=geometry, gas=Gas(**_fields_of(cyl, Gas)),
                     supply=Reservoir(cyl.supply_pressure, cyl.supply_temperature),
                     exhaust=Reservoir(cyl.exhaust_pressure, cyl.exhaust_temperature),
                     intake_valve=plain["intake"], exhaust_valve=plain["exhaust"], load=load.load,
                     friction=load.friction,
                     start=Start(torque=starter.torque, duration=starter.duration, angle=runs.start_angle,
                                 speed=runs.start_speed),
                     settings=runs.settings(cyl.linear_ratio),
                     studies=runs.studies, source=machine.source)

