"""The air engine as a :class:`~vproto.model.machine.Machine` of its element kinds: :func:`air_engine_machine`."""

from __future__ import annotations

from vproto.model.air_engine import AirEngine
from vproto.model.air_engine_kinds.air_cylinder import AirCylinder
from vproto.model.air_engine_kinds.air_valve import HEAD_CLEARANCE, AirValve
from vproto.model.air_engine_kinds.crank_load import CrankLoad
from vproto.model.air_engine_kinds.starter import Starter
from vproto.model.machine import AnalysisSettings, Gear, Inertia, Machine

__all__ = ["air_engine_machine"]


def air_engine_machine(engine: AirEngine) -> Machine:
    """``engine`` as a machine of element kinds (:mod:`vproto.model.air_engine_kinds`): two nodes, ``crank``
    (the crankshaft with its flywheel) and ``camshaft``, joined by the 1:1 timing gears (ratio −1: an
    external mesh), the cylinder on the crank, the two valve trains on the camshaft, the load and friction
    and the starter on the crank.  A working cycle is one revolution (a two-stroke's cycle angle)."""
    e = engine
    g = e.geometry
    head = g.crank_radius + g.rod_length + HEAD_CLEARANCE
    elements = (
        AirCylinder(at="crank", geometry=g, gas=e.gas, supply=e.supply, exhaust=e.exhaust, atmosphere=e.atmosphere,
                    linear_ratio=e.settings.linear_ratio),
        AirValve(at="camshaft", side="intake", valve=e.intake_valve, head=head),
        AirValve(at="camshaft", side="exhaust", valve=e.exhaust_valve, head=head),
        CrankLoad(at="crank", load=e.load, friction=e.friction),
        Starter(at="crank", torque=e.start.torque, duration=e.start.duration),
    )
    return Machine(name=e.name, inertias=(Inertia(name="crank", inertia=g.crank_inertia + g.flywheel_inertia),
                                          Inertia(name="camshaft", inertia=g.camshaft_inertia)),
                   gears=(Gear(between=("crank", "camshaft"), ratio=-1.0),),
                   analysis=AnalysisSettings(strokes=2, flywheel="crank"), source=e.source, elements=elements)
