"""FMI 2.0 co-simulation FMUs of a model: ``vproto export-fmu MODEL --out F.fmu``.

The FMU is built with pythonfmu (``pip install "vproto[fmu]"``): its binary embeds the Python that
loads it, and its slave (:class:`vproto.output.fmu_slave.VprotoSlave`) runs the model through
:class:`vproto.sim.cosim.CoSimulation`, that is :func:`vproto.simulate` with its compiled kernel, stepped
by the master.  So the FMU needs vproto (of the version it was made with) in the Python that runs it.

Its variables (FMI structured names, a part that is no identifier quoted):

- **inputs**: ``torque.<node>`` [N m] on each node given with ``--input`` (zero-order hold over each
  communication step);
- **outputs**: ``node.<n>.angle`` [rad], ``node.<n>.speed`` [rad/s] of every node and
  ``shaft.<s>.torque`` [N m] of every shaft, the run's probes at each communication point;
- **parameters**: ``rpm`` [rev/min], the run's speed, and each model-file field given with
  ``--parameter`` (as ``vproto study`` names it: ``shaft.K1.stiffness``) in SI, applied to the model
  file at initialisation.

The model file and the files it reads (pressure tables) travel in the FMU's resources with a
description of the variables (``resources/vproto_fmu/fmu.json``).  The communication step is a whole
number of the run's samples (``sample_time`` in that file, the default experiment's step); the stop
time sets the run's length.
"""

from __future__ import annotations

import json
import re
import shutil
import sys
import tempfile
from pathlib import Path
from typing import Sequence

from vproto.errors import ModelError, UsageError

__all__ = ["export_fmu", "fmi_name", "SPEC_FILE", "FOLDER"]

FOLDER = "vproto_fmu"  # the FMU's resources folder of vproto's files
SPEC_FILE = "fmu.json"
_IDENT = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


def fmi_name(*parts: str) -> str:
    """An FMI structured name of ``parts``: identifiers as they are, any other part quoted (``'shaft.3'``)."""
    return ".".join(p if _IDENT.match(p) else "'" + p.replace("\\", "\\\\").replace("'", "\\'") + "'"
                    for p in parts)


def _identifier(name: str) -> str:
    """The FMU's model identifier (a C identifier) of a machine's name."""
    words = re.split(r"[^A-Za-z0-9]+", name)
    ident = "".join(w[:1].upper() + w[1:] for w in words if w) or "Model"
    return ident if ident[0].isalpha() else f"M{ident}"


def _parameters(doc: dict, fields: Sequence[str]) -> list[dict]:
    """Each ``--parameter`` field: its FMI name, SI start value and unit (numbers with a unit only)."""
    from vproto.studies.study import parse_factor, resolve_field
    from vproto.units import DIMENSIONS

    out = []
    for field in fields:
        table, index, key, element, spec = resolve_field(doc, field, option="--parameter")
        if spec.kind not in DIMENSIONS:
            raise UsageError(f"--parameter {field}: expected a field that is a number with a unit (an FMU's Real "
                             f"parameter), got {element}'s '{key}', a {spec.kind}")
        entry = doc[table][index] if index is not None else doc.get(table, {})
        raw = entry.get(key, spec.default)
        if raw is None:
            raise UsageError(f"--parameter {field}: {element} gives no '{key}' and it has no default")
        factor = parse_factor(doc, f"{field}={raw}", option="--parameter")
        out.append({"field": field, "name": fmi_name(*field.split(".")), "start": float(factor.si[0]),
                    "unit": factor.si_unit})
    return out


def export_fmu(model: str | Path, out: str | Path, *, inputs: Sequence[str] = (), parameters: Sequence[str] = (),
               rpm: float | None = None, duration: float | None = None) -> Path:
    """Write the co-simulation FMU of ``model`` (a model file or a shipped example's name) to ``out``
    (a ``.fmu`` file); returns its path.  ``rpm``: the run's speed (default the middle of ``[analysis]
    sweep_rpm``); ``duration``: the default experiment's stop time [s] (default 20 working cycles)."""
    try:
        from pythonfmu.builder import FmuBuilder
    except ImportError as err:  # an optional extra
        from vproto.errors import MissingExtraError

        raise MissingExtraError("vproto export-fmu needs pythonfmu: pip install \"vproto[fmu]\"") from err
    from vproto.assets import model_path
    from vproto.model.files import machine_from_doc, parse_toml
    from vproto.model.text_file import read_text_file
    from vproto.sim.runtime import SimConfig, run_sampling
    from vproto.version import __version__

    path = model_path(str(model))
    doc = parse_toml(read_text_file(path, "model file", "a readable TOML file"), str(path))
    machine = machine_from_doc(doc, base_dir=path.parent, file=str(path))  # the file read once
    out = Path(out)
    if out.suffix != ".fmu":
        raise UsageError(f"--out {out}: expected a file name ending in .fmu")
    unknown = [n for n in inputs if n not in machine.node_names]
    if unknown:
        raise ModelError(file=str(path), element="command line", field="--input",
                         allowed=f"nodes of the machine, of {list(machine.node_names)}", given=unknown)
    if rpm is None:
        a, b, _ = machine.analysis.sweep_rpm
        rpm = 0.5 * (float(a) + float(b))
    cycle = machine.cycle_angle / (float(rpm) * 3.141592653589793 / 30.0)
    duration = 20.0 * cycle if duration is None else float(duration)
    config = SimConfig(rpm=float(rpm), duration=duration)
    h, every, samples = run_sampling(machine, config)
    outputs = ([(f"node/{n}/angle", fmi_name("node", n, "angle"), "rad") for n in machine.node_names]
               + [(f"node/{n}/speed", fmi_name("node", n, "speed"), "rad/s") for n in machine.node_names]
               + [(f"shaft/{s.name}/torque", fmi_name("shaft", s.name, "torque"), "N*m") for s in machine.shafts])
    base = path.resolve().parent
    files = {path.name: path}
    for f in machine.input_files():
        p = Path(f).resolve()
        try:
            files[p.relative_to(base).as_posix()] = p
        except ValueError:  # a table outside the model's folder: refused (the FMU keeps the relative layout)
            raise UsageError(f"{path}: reads {p}, outside the model file's folder {base}; an FMU carries the "
                             "model's folder's files only") from None
    ident = _identifier(machine.name)
    spec = {
        "vproto": __version__, "model": path.name, "machine": machine.name, "identifier": ident,
        "description": str(doc.get("description") or f"vproto model {machine.name}").replace(chr(34), chr(39)),
        "inputs": [{"node": n, "name": fmi_name("torque", n), "unit": "N*m"} for n in inputs],
        "outputs": [{"label": lbl, "name": name, "unit": unit} for lbl, name, unit in outputs],
        "parameters": _parameters(doc, parameters), "rpm": float(rpm), "duration": duration,
        "timestep": h, "sample_every": every, "sample_time": h * every, "samples": samples,
    }
    with tempfile.TemporaryDirectory(prefix="vproto_fmu_") as tmp:
        project = Path(tmp) / FOLDER
        for rel, src in files.items():
            target = project / "model" / rel
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, target)
        (project / SPEC_FILE).write_text(json.dumps(spec, indent=2) + "\n")
        script = Path(tmp) / f"{ident}.py"
        script.write_text(
            f'"""vproto co-simulation FMU of the model {machine.name!r} (written by vproto export-fmu {__version__};\n'
            f'it runs with vproto {__version__} installed in the Python that loads it)."""\n\n'
            "from vproto.output.fmu_slave import VprotoSlave\n\n"
            "# pythonfmu 0.7 releases a reference to this module's namespace that it does not own each time an instance\n"
            "# is made; this one, and one more per instance (VprotoSlave), keep the namespace alive\n"
            "_NAMESPACE = [globals()]\n\n\n"
            f"class {ident}(VprotoSlave):\n"
            f'    """{spec["description"]}"""\n')
        out.parent.mkdir(parents=True, exist_ok=True)
        sys.modules.pop(ident, None)  # an FMU of the same name run in this process imported its own script
        try:
            built = FmuBuilder.build_FMU(script, dest=out, project_files=[project])
        finally:  # pythonfmu imports the script from the folder to describe it: leave no trace of either
            sys.modules.pop(ident, None)
            while tmp in sys.path:
                sys.path.remove(tmp)
    return Path(built)
