"""The force elements of the compiled time-domain kernel: one module per element kind.

Each kind's module declares

- its **controller**, the frozen dataclass a run is given (``simulate(..., controllers=[...])``;
  :func:`vproto.sim.runtime.default_controllers` picks them from the machine);
- ``NAME``: the kind's key in :attr:`vproto.sim.kernel.KernelPlan.records`;
- ``DTYPE``: the numpy structured dtype of its parameter **record**, one record per element of the
  kind (the module docstring lists the fields and their units);
- ``records(d: RunDescription) -> (records, data)``: the records filled from the run's description,
  and a float64 array of bulk data the records refer into (the cylinders' pressure tables; empty for
  the other kinds);
- ``apply(recs, data, s)``: the force law adapter (compiled with numba): for each record it reads
  the state ``s`` (:class:`State`), calls the pure physics core in :mod:`vproto.controllers` and
  adds the generalised forces into ``s.qfrc``.

The kernel runs ``apply`` of every kind in the order of :data:`KINDS` (the order of the additions
into ``qfrc``).  Adding an element kind is one module here and one entry in :data:`KINDS`; a field
the Python side changes during a run (the hold torque, the motor's supply) is a field of the record
written in place (:meth:`vproto.sim.kernel.KernelPlan.set`).

Importing this package imports neither numba nor MuJoCo: the adapters are compiled when the kernel is.

The air engine's kinds (``air_engine_valve_train``, ``air_engine_cylinder``, ``air_engine_crank``,
``air_engine_starter``) are modules of the same form, run by the air engine's own kernel
(:mod:`vproto.sim.air_engine_kernel`, in the order of its ``KINDS``); their ``records(b)`` read the
air engine's MuJoCo build (:class:`~vproto.mujoco.air_engine.AirEngineBuild`) and their state is
:data:`~vproto.sim.air_engine_kernel.AirEngineState` (with the probe record ``out``).
"""

from __future__ import annotations

from vproto.sim.elements.state import (
    NO_DATA, RunDescription, State, add_torque, node_angle, node_speed, table,
)

__all__ = ["KINDS", "State", "RunDescription", "CONTROLLERS", "NO_DATA", "node_angle", "node_speed", "add_torque",
           "table"]

from vproto.sim.elements import (
    clutch, cylinder, drive_torque, engine, excitation, governor, hold, load, mesh, motor, ramp, reference_damping,
    road_load, valve_train, variator,
)

KINDS = (ramp, governor, hold, reference_damping, excitation, cylinder, load, valve_train, motor, mesh, drive_torque,
         variator, clutch, road_load, engine)
CONTROLLERS = tuple(k.CONTROLLER for k in KINDS if getattr(k, "CONTROLLER", None) is not None)
