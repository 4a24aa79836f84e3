"""vproto: virtual prototypes of machinery drive trains on MuJoCo.

Typical use::

    import vproto
    machine = vproto.load("i4_crank")              # a model file or a shipped example
    modes = vproto.modes(machine)                  # ModalResult
    result = vproto.sweep(machine, vproto.parse_rpm_range("750:6500:250"))
    result.plot().savefig("sweep.png")

    from vproto.simulate import simulate        # time domain on the MuJoCo model
    run = simulate(machine, vproto.SimConfig(rpm=3000, cycles=12))
    orders = vproto.order_analysis(run, machine)

SI units and radians everywhere inside; see the README for conventions.
"""

from __future__ import annotations

from pathlib import Path as _Path

# In a source checkout the top-level ``controllers/`` folder is the
# ``vproto.controllers`` subpackage (the wheel installs it there).
if not (_Path(__file__).parent / "controllers").is_dir() and (
    _Path(__file__).parent.parent / "controllers" / "__init__.py"
).is_file():
    __path__.append(str(_Path(__file__).parent.parent))  # type: ignore[name-defined]  # noqa: F821

from vproto.assets import example_model
from vproto.errors import BuildError, ModelError, SimulationError, UsageError, VprotoError
from vproto.lumped import LumpedTwin
from vproto.machine import (
    AnalysisSettings, Cylinder, Damper, Excitation, Gear, Inertia, Machine, Shaft, TunedDamper,
)
from vproto.modelfile import load_machine, loads_machine
from vproto.order_analysis import OrderResult, order_analysis
from vproto.simresult import SimResult
from vproto.modes import ModalResult
from vproto.sweep import SweepResult, parse_rpm_range, sweep

__version__ = "0.1.0"

__all__ = [
    "AnalysisSettings", "BuildError", "Cylinder", "Damper", "Excitation", "Gear", "Inertia",
    "LumpedTwin", "Machine", "ModalResult", "ModelError", "OrderResult", "Shaft", "SimResult", "SimulationError",
    "SweepResult", "order_analysis", "SimConfig",
    "TunedDamper", "VprotoError", "example_model", "load_machine", "loads_machine", "modes",
    "parse_rpm_range", "sweep", "load",
]


def load(model: str | _Path):
    """A model file or the name of a shipped example (``"i4_crank"``), of any machine kind: a
    :class:`Machine` (crank trains, motor-driven compressors) or an
    :class:`~vproto.airengine.model.AirEngine`.  Imports none of MuJoCo, numba, matplotlib, rerun."""
    from vproto.airengine import is_air_engine_file

    path = _model_path(str(model))
    if is_air_engine_file(path):
        from vproto.airengine.model import load_air_engine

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
        from vproto.mujoco_modes import mujoco_modes

        return mujoco_modes(machine)
    raise UsageError(f"engine must be 'lumped' or 'mujoco', got {engine!r}")


def __getattr__(name: str):
    if name == "SimConfig":  # lazily: keeps `import vproto` free of MuJoCo
        from vproto.simulate import SimConfig

        return SimConfig
    raise AttributeError(f"module 'vproto' has no attribute {name!r}")
