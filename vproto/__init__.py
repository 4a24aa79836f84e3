"""vproto: virtual prototypes of machinery drive trains on MuJoCo.

Typical use::

    import vproto
    machine = vproto.load("i4_crank")              # a model file or a shipped example
    modes = vproto.modes(machine)                  # ModalResult
    result = vproto.sweep(machine, vproto.parse_rpm_range("750:6500:250"))
    result.plot().savefig("sweep.png")
    run = vproto.simulate(machine, vproto.SimConfig(rpm=3000, cycles=12))   # MuJoCo time domain
    orders = vproto.order_analysis(run, machine)
    vproto.run(["i4_crank"], "report")             # the full report of `vproto run`

The package is layered along the data flow (see docs/developer/architecture.md):
``model`` (descriptions and files) → ``lumped`` (the analytic twin) | ``mujoco`` (the
multibody build) → ``sim`` (the runtime) → ``results`` → ``studies`` → ``output`` (plots, rerun,
reports).  SI units and radians everywhere inside.
"""

from __future__ import annotations

import math as _math
from pathlib import Path as _Path
from typing import TYPE_CHECKING

from vproto.assets import model_path
from vproto.errors import BuildError, ModelError, SimulationError, UsageError, VprotoError

if TYPE_CHECKING:  # the names below are imported on first use (PEP 562), so that importing one
    # layer of the package does not import all of them
    from vproto.assets import example_model
    from vproto.results.base import Result, load_result
    from vproto.results.modal import ModalResult
    from vproto.lumped.order_analysis import OrderResult, order_analysis
    from vproto.lumped.sweep import SweepResult, parse_rpm_range, sweep
    from vproto.lumped.twin import LumpedTwin
    from vproto.model.files import load_machine, loads_machine
    from vproto.model.kinds.damper import Damper
    from vproto.model.kinds.excitation import Excitation
    from vproto.model.kinds.mount import Mount
    from vproto.model.kinds.load import Load
    from vproto.model.kinds.pendulum_absorber import PendulumAbsorber
    from vproto.model.kinds.valve_train import ValveTrain
    from vproto.model.machine import (
        AnalysisSettings, Bearing, Cylinder, Gear, Inertia, Machine, Mesh, Shaft, TunedDamper,
    )
    from vproto.results.sim import SimResult
    from vproto.sim.runtime import SimConfig

_LAZY = {
    "example_model": "vproto.assets",
    "ModalResult": "vproto.results.modal", "Result": "vproto.results.base", "load_result": "vproto.results.base",
    "OrderResult": "vproto.lumped.order_analysis", "order_analysis": "vproto.lumped.order_analysis",
    "SweepResult": "vproto.lumped.sweep", "parse_rpm_range": "vproto.lumped.sweep", "sweep": "vproto.lumped.sweep",
    "LumpedTwin": "vproto.lumped.twin",
    "load_machine": "vproto.model.files", "loads_machine": "vproto.model.files",
    **{n: "vproto.model.machine" for n in ("AnalysisSettings", "Bearing", "Cylinder",
                                           "Gear", "Inertia", "Machine", "Mesh", "Shaft", "TunedDamper")},
    "Damper": "vproto.model.kinds.damper", "Excitation": "vproto.model.kinds.excitation", "Mount": "vproto.model.kinds.mount",
    "PendulumAbsorber": "vproto.model.kinds.pendulum_absorber", "ValveTrain": "vproto.model.kinds.valve_train",
    "Load": "vproto.model.kinds.load",
    "SimResult": "vproto.results.sim",
    "SimConfig": "vproto.sim.runtime",
}

from vproto.version import __version__  # noqa: E402 - re-exported

__all__ = [
    "AnalysisSettings", "Bearing", "BuildError", "Cylinder", "Damper", "Excitation", "Gear", "Inertia",
    "Load", "LumpedTwin", "Machine", "Mesh", "ModalResult", "Mount", "PendulumAbsorber", "ValveTrain", "Result", "load_result", "ModelError", "OrderResult", "Shaft", "SimConfig", "SimResult",
    "SimulationError", "SweepResult", "TunedDamper", "VprotoError", "example_model", "load", "load_machine",
    "loads_machine", "modes", "order_analysis", "parse_rpm_range", "run", "simulate", "sweep",
]


def load(model: str | _Path):
    """A model file or the name of a shipped example (``"i4_crank"``), of any machine kind: its
    :class:`Machine` (crank trains, motor-driven compressors, drivelines, and the air engine as a machine of
    element kinds with its runs, ``Machine.air_engine``).  Imports none of MuJoCo, numba, matplotlib, rerun."""
    from vproto.model.files import load_machine

    machine = load_machine(model_path(str(model)))
    if getattr(machine, "resolved", True):
        return machine
    from vproto.lumped.twin import resolved  # a coupling's default damping: the twin's first mode

    return resolved(machine)


def modes(machine: Machine, *, engine: str = "lumped", crank_angle: float | None = None,
          rpm: float | None = None) -> ModalResult:
    """Natural frequencies, damping ratios and shapes, from the lumped twin or the MuJoCo model.

    An air engine (a machine with ``air_engine`` runs, or its :class:`~vproto.model.air_engine.AirEngine`
    description) gets its lumped twin at an operating point
    (:func:`vproto.lumped.air_engine.air_engine_twin`): ``crank_angle`` [rad] (default: both valves
    seated), ``rpm`` for the crank's damping (default the ``[air_engine_runs] validation_speed``).  A crank train's
    lumped modes are linearised at ``rpm`` [rev/min of the first node] where an element depends on the mean
    speed (a pendulum absorber; default the top of ``[analysis] sweep_rpm``)."""
    from vproto.lumped.twin import LumpedTwin

    air = _air_engine(machine)
    if air is not None:
        if engine != "lumped":
            raise UsageError(f"engine must be 'lumped' for an air engine (its modes come from the lumped twin at an "
                             f"operating point), got {engine!r}")
        from vproto.lumped.air_engine import air_engine_modes

        return air_engine_modes(air, crank_angle=crank_angle, rpm=rpm)
    if crank_angle is not None:
        raise UsageError("crank_angle sets the operating point of an air engine's modes; a crank train's modes "
                         "take rpm only (the speed its speed-dependent elements are linearised about)")
    if rpm is not None and not machine.speed_dependent:
        raise UsageError(f"rpm sets the speed the lumped twin's speed-dependent elements (pendulum absorbers) are "
                         f"linearised about; machine {machine.name!r} has none, its modes take no rpm")
    if engine == "lumped":
        speed = None if rpm is None else float(rpm) * _math.pi / 30.0
        return LumpedTwin.from_machine(machine, speed=speed).modes()
    if rpm is not None:
        raise UsageError("rpm sets the speed of the lumped twin's linearisation; engine 'mujoco' takes none")
    if engine == "mujoco":
        from vproto.mujoco.linearise import mujoco_modes

        return mujoco_modes(machine)
    raise UsageError(f"engine must be 'lumped' or 'mujoco', got {engine!r}")


def simulate(machine: Machine, config: "SimConfig", *, controllers=None, probes=None, callbacks=()) -> SimResult:
    """A MuJoCo time-domain run of ``machine`` (see :func:`vproto.sim.runtime.simulate`): ``controllers``
    default to the machine's own, ``probes`` are glob patterns of the signals to keep, ``callbacks``
    are user torque functions ``f(t, angle, speed) -> {node: torque}``."""
    air = _air_engine(machine)
    if air is not None:  # an air engine's runs: held at config.rpm as on a dynamometer
        return _held_air_engine(air, config, controllers, probes, callbacks)
    from vproto.sim.runtime import simulate as _simulate

    return _simulate(machine, config, controllers=controllers, probes=probes, callbacks=callbacks)


def _air_engine(machine):
    """The :class:`~vproto.model.air_engine.AirEngine` description of an air engine's machine (or the one
    given), else ``None``: its modes, held run and report are its own."""
    from vproto.model.air_engine import AirEngine

    if isinstance(machine, AirEngine):
        return machine
    if getattr(machine, "air_engine", None) is None:
        return None
    from vproto.model.air_engine_machine import air_engine_of

    return air_engine_of(machine)


def _held_air_engine(engine, config, controllers, probes, callbacks):
    """An air engine held at ``config.rpm`` as on a dynamometer (``vproto simulate air_engine --rpm N``):
    its :class:`~vproto.results.air_engine.AirEngineResult`."""
    from vproto.sim.dyno import held_run

    given = [name for name, v in (("controllers", controllers), ("probes", probes)) if v] + \
        [name for name in ("rpm_end", "ramp_time") if getattr(config, name) is not None]
    if config.misfire:
        given.append("misfire")
    if given:
        raise UsageError(f"vproto.simulate of an air engine: {given[0]} is not taken (it is held at config.rpm "
                         "with cycles or duration, as on a dynamometer; its machine of kinds, "
                         "vproto.model.air_engine_machine.air_engine_machine, runs with any of them)")
    if not config.rpm > 0:
        raise UsageError("vproto.simulate of an air engine holds it at config.rpm > 0 (a start-up from its [start] "
                         "state: vproto.sim.air_engine.simulate)")
    return held_run(engine, config.rpm, cycles=config.cycles, duration=config.duration, callbacks=callbacks)[1]


def run(models=None, out: str | _Path = "report", *, progress: bool = True) -> _Path:
    """The report of ``vproto run``: modes, sweeps, time domain, scenarios and studies of each model
    (model files or shipped example names; default the I4 pair), written under ``out``; returns the
    folder.  An air engine's machine (its runs, ``Machine.air_engine``) gets its own report (start-up,
    validation, flywheel and valve-timing studies) as ``vproto run air_engine`` does."""
    from vproto.model.files import load_machine

    paths = [model_path(str(m)) for m in ([models] if isinstance(models, (str, _Path)) else models or [])]
    machines = [load_machine(p) for p in paths]  # every input checked before any work
    if any(m.air_engine is not None for m in machines):  # an air engine's runs have their own report
        if len(paths) != 1:
            raise ModelError(file=None, element="vproto.run", field="models",
                             allowed="one air-engine model per report (it has its own report)",
                             given=[str(p) for p in paths])
        from vproto.model.air_engine_machine import air_engine_of
        from vproto.output.air_engine_report import air_engine_report

        from vproto.io import output_folder

        folder = output_folder(out, "out")
        air_engine_report(air_engine_of(machines[0]), folder, progress=progress)
        return folder
    from vproto.io import output_folder
    from vproto.output.report import run_report

    return run_report(paths or None, output_folder(out, "out"), progress=progress)


def __getattr__(name: str):
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'vproto' has no attribute {name!r}")
    import importlib

    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))
