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

The package is layered along the data flow (see the README's Architecture section):
``model`` (descriptions and files) → ``lumped`` (the analytic twin) | ``mujoco`` (the
multibody build) → ``sim`` (the runtime) → ``results`` → ``studies`` → ``output`` (plots, rerun,
reports).  SI units and radians everywhere inside.
"""

from __future__ import annotations

from pathlib import Path as _Path
from typing import TYPE_CHECKING

from vproto.assets import example_model
from vproto.errors import BuildError, ModelError, SimulationError, UsageError, VprotoError
from vproto.lumped.modes import ModalResult
from vproto.lumped.order_analysis import OrderResult, order_analysis
from vproto.lumped.sweep import SweepResult, parse_rpm_range, sweep
from vproto.lumped.twin import LumpedTwin
from vproto.model.files import load_machine, loads_machine
from vproto.model.machine import (
    AnalysisSettings, Cylinder, Damper, Excitation, Gear, Inertia, Machine, Shaft, TunedDamper,
)
from vproto.results.sim import SimResult

if TYPE_CHECKING:
    from vproto.sim.runtime import SimConfig

__version__ = "0.1.0"

__all__ = [
    "AnalysisSettings", "BuildError", "Cylinder", "Damper", "Excitation", "Gear", "Inertia",
    "LumpedTwin", "Machine", "ModalResult", "ModelError", "OrderResult", "Shaft", "SimConfig", "SimResult",
    "SimulationError", "SweepResult", "TunedDamper", "VprotoError", "example_model", "load", "load_machine",
    "loads_machine", "modes", "order_analysis", "parse_rpm_range", "run", "simulate", "sweep",
]


def load(model: str | _Path):
    """A model file or the name of a shipped example (``"i4_crank"``), of any machine kind: a
    :class:`Machine` (crank trains, motor-driven compressors) or an
    :class:`~vproto.model.air_engine.AirEngine`.  Imports none of MuJoCo, numba, matplotlib, rerun."""
    from vproto.model.air_engine import is_air_engine_file, load_air_engine

    path = _model_path(str(model))
    if is_air_engine_file(path):
        return load_air_engine(path)
    return load_machine(path)


def _model_path(text: str) -> _Path:
    """``text`` as a path, or the shipped example of that name; a ModelError lists the examples."""
    import difflib

    p = _Path(text)
    if p.exists() or p.suffix == ".toml" or "/" in text:
        return p
    from vproto.assets import examples_dir

    try:
        return example_model(text)
    except FileNotFoundError:
        names = sorted(x.stem for x in examples_dir().glob("*.toml"))
        close = difflib.get_close_matches(text, names, n=1)
        raise ModelError(file=None, element="command line", field="MODEL",
                         allowed=("a model file or a shipped example: " + ", ".join(names)
                                  + (f" (did you mean '{close[0]}'?)" if close else "")), given=text) from None


def modes(machine: Machine, *, engine: str = "lumped") -> ModalResult:
    """Natural frequencies, damping ratios and shapes, from the lumped twin or the MuJoCo model."""
    if engine == "lumped":
        return LumpedTwin.from_machine(machine).modes()
    if engine == "mujoco":
        from vproto.mujoco.linearise import mujoco_modes

        return mujoco_modes(machine)
    raise UsageError(f"engine must be 'lumped' or 'mujoco', got {engine!r}")


def simulate(machine: Machine, config: "SimConfig", *, controllers=None, probes=None, callbacks=()) -> SimResult:
    """A MuJoCo time-domain run of ``machine`` (see :func:`vproto.sim.runtime.simulate`): ``controllers``
    default to the machine's own, ``probes`` are glob patterns of the signals to keep, ``callbacks``
    are user torque functions ``f(t, angle, speed) -> {node: torque}``."""
    from vproto.sim.runtime import simulate as _simulate

    return _simulate(machine, config, controllers=controllers, probes=probes, callbacks=callbacks)


def run(models=None, out: str | _Path = "report", *, progress: bool = True) -> _Path:
    """The report of ``vproto run``: modes, sweeps, time domain, scenarios and studies of each model,
    written under ``out``; returns the folder."""
    from vproto.output.report import run_report

    return run_report(models, _Path(out), progress=progress)


def __getattr__(name: str):
    if name == "SimConfig":  # lazily: keeps `import vproto` free of MuJoCo
        from vproto.sim.runtime import SimConfig

        return SimConfig
    raise AttributeError(f"module 'vproto' has no attribute {name!r}")
