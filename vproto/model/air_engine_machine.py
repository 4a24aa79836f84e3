"""The air engine as a :class:`~vproto.model.machine.Machine` of element kinds: :func:`air_engine_machine`."""

from __future__ import annotations

from dataclasses import fields

from vproto.model.air_engine import AirEngine, CylinderGeometry, Gas, Valve
from vproto.model.kinds.air_cylinder import AirCylinder
from vproto.model.kinds.air_valve import HEAD_CLEARANCE, AirValve
from vproto.model.kinds.crank_load import CrankLoad
from vproto.model.kinds.starter import Starter
from vproto.model.machine import AnalysisSettings, Gear, Inertia, Machine

__all__ = ["air_engine_machine"]


def _fields_of(record, cls) -> dict:
    return {f.name: getattr(record, f.name) for f in fields(cls)}


def air_engine_machine(engine: AirEngine) -> Machine:
    """``engine`` as a machine of element kinds (:mod:`vproto.model.kinds`): two nodes, ``crank`` (the
    crankshaft with its flywheel) and ``camshaft``, joined by the 1:1 timing gears (a ``[[gear]]`` of ratio −1:
    an external mesh), an ``[[air_cylinder]]`` on the crank, an ``[[air_valve]]`` per side on the camshaft,
    the ``[[crank_load]]`` (load and friction) and the ``[[starter]]`` on the crank.  A working cycle is one
    revolution (a two-stroke's cycle angle)."""
    e = engine
    g = e.geometry
    head = g.crank_radius + g.rod_length + HEAD_CLEARANCE
    elements = (
        AirCylinder(at="crank", **_fields_of(g, CylinderGeometry), **_fields_of(e.gas, Gas),
                    supply_pressure=e.supply.pressure, supply_temperature=e.supply.temperature,
                    exhaust_pressure=e.exhaust.pressure, exhaust_temperature=e.exhaust.temperature,
                    linear_ratio=e.settings.linear_ratio),
        AirValve(at="camshaft", side="intake", head=head, **_fields_of(e.intake_valve, Valve)),
        AirValve(at="camshaft", side="exhaust", head=head, **_fields_of(e.exhaust_valve, Valve)),
        CrankLoad(at="crank", load_constant=e.load.constant, load_linear=e.load.linear,
                  load_quadratic=e.load.quadratic, friction_constant=e.friction.constant,
                  friction_viscous=e.friction.viscous, smoothing_speed=e.friction.smoothing_speed),
        Starter(at="crank", torque=e.start.torque, duration=e.start.duration),
    )
    return Machine(name=e.name, inertias=(Inertia(name="crank", inertia=g.crank_inertia + g.flywheel_inertia),
                                          Inertia(name="camshaft", inertia=g.camshaft_inertia)),
                   gears=(Gear(between=("crank", "camshaft"), ratio=-1.0),),
                   analysis=AnalysisSettings(strokes=2, flywheel="crank"), source=e.source, elements=elements)
