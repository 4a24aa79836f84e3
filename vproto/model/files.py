"""Model files (TOML): the user's main interface.

Numbers are SI (radians for angles); strings carry units and are parsed with
pint (``"1200 kg*mm^2"``, ``"80 mm"``, ``"0.9 deg"``).  Every bad input fails
with one :class:`~vproto.errors.ModelError` naming the file, the element, the
field, what is allowed and what was given.  See the README for the format.
"""

from __future__ import annotations

import re
import tomllib
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Callable

from vproto.errors import ModelError
from vproto.model.machine import (
    AnalysisSettings, CompressorLoad, Coupling, Cylinder, Damper, Excitation, Gear, Inertia, Load, Machine, Shaft,
    TunedDamper, ViscousDamper,
)
from vproto.model.pressure import load_pressure_tables
from vproto.units import to_si

__all__ = ["load_machine", "loads_machine", "SCHEMA", "COMPRESSOR_FIELDS"]


@dataclass(frozen=True)
class Field:
    kind: str  # a unit kind of vproto.units, or "str", "nodes2", "int"
    required: bool = True
    default: Any = None


_STR = Field("str")
SCHEMA: dict[str, dict[str, Field]] = {
    "inertia": {"name": _STR, "inertia": Field("inertia")},
    "shaft": {"name": _STR, "between": Field("nodes2"), "stiffness": Field("stiffness"),
              "damping": Field("damping", False, 0.0), "allowable_torque": Field("torque", False)},
    "coupling": {"name": _STR, "between": Field("nodes2"), "stiffness": Field("stiffness"),
                 "relative_damping": Field("ratio"), "reference_frequency": Field("frequency", False),
                 "allowable_torque": Field("torque"), "allowable_fault_torque": Field("torque", False)},
    "viscous_damper": {"name": _STR, "at": _STR, "ring_inertia": Field("inertia"), "damping": Field("damping"),
                       "stiffness": Field("stiffness", False, 0.0)},
    "mount": {"at": _STR, "stiffness": Field("stiffness"), "damping": Field("damping", False, 0.0)},
    "load": {"at": _STR, "constant": Field("torque", False, 0.0), "linear": Field("damping", False, 0.0),
             "quadratic": Field("quadratic_damping", False, 0.0)},
    "damper": {"at": _STR, "damping": Field("damping")},
    "gear": {"between": Field("nodes2"), "ratio": Field("ratio")},
    "excitation": {"at": _STR, "order": Field("ratio"), "amplitude": Field("torque"),
                   "phase": Field("angle", False, 0.0)},
    "cylinder": {"name": Field("str", False), "at": _STR, "bore": Field("length"),
                 "throw": Field("length"), "rod_length": Field("length"),
                 "reciprocating_mass": Field("mass"), "tdc_angle": Field("angle"),
                 "offset": Field("length", False, 0.0), "pin_offset": Field("length", False, 0.0),
                 "damping": Field("damping", False, 0.0), "pressure": Field("str", False),
                 "motored_pressure": Field("str", False),
                 # load = "compressor": the pressure table is built from the indicator diagram
                 "load": Field("str", False), "suction_pressure": Field("pressure", False),
                 "discharge_pressure": Field("pressure", False), "pressure_ratio": Field("ratio", False),
                 "polytropic_exponent": Field("ratio", False), "clearance": Field("ratio", False),
                 "double_acting": Field("bool", False), "piston_rod_diameter": Field("length", False),
                 "unloaded": Field("bool", False)},
    "tuned_damper": {"name": Field("str", False), "at": _STR, "ring_inertia": Field("inertia"),
                     "tuning_ratio": Field("ratio", False), "stiffness": Field("stiffness", False),
                     "dynamic_magnifier": Field("ratio")},
}
ANALYSIS: dict[str, Field] = {
    "max_order": Field("ratio", False), "harmonics_points": Field("int", False),
    "nose": Field("str", False), "flywheel": Field("str", False), "twist": Field("nodes2", False),
    "nose_limit": Field("angle", False), "strokes": Field("int", False),
    "sweep_rpm": Field("rpm3", False), "time_domain": Field("bool", False),
}
GOVERNOR: dict[str, Field] = {
    "at": Field("str", False), "type": Field("str", False),
    "stiffness": Field("stiffness", False), "damping": Field("damping", False),
    "ki": Field("stiffness", False), "kp": Field("damping", False),
    "frequency": Field("frequency", False), "damping_ratio": Field("ratio", False),
}
MOTOR: dict[str, Field] = {
    "at": _STR, "stator": Field("str", False), "model": Field("str", False), "poles": Field("int"), "frequency": Field("frequency"),
    "voltage": Field("voltage"), "rated_power": Field("power", False), "rated_speed": Field("speed", False),
    "breakdown_torque_ratio": Field("ratio", False), "locked_rotor_torque_ratio": Field("ratio", False),
    "starting_current_ratio": Field("ratio", False), "efficiency": Field("ratio", False),
    "power_factor": Field("ratio", False), "rotor": Field("str", False),
    "stator_resistance": Field("resistance", False), "rotor_resistance": Field("resistance", False),
    "stator_leakage_inductance": Field("inductance", False), "rotor_leakage_inductance": Field("inductance", False),
    "magnetizing_inductance": Field("inductance", False),
}
SCENARIO: dict[str, Field] = {
    "name": _STR, "kind": Field("str", False), "loaded": Field("bool", False), "duration": Field("time", False),
    "event_time": Field("time", False), "coupling_stiffness": Field("stiffness", False),
    "timestep": Field("time", False),
}
TOP_LEVEL = {"name", "description", "analysis", "governor", "motor", "scenario", *SCHEMA}
COMPRESSOR_FIELDS = ("suction_pressure", "discharge_pressure", "pressure_ratio", "polytropic_exponent", "clearance",
                     "double_acting", "piston_rod_diameter", "unloaded")


def load_machine(path: str | Path) -> Machine:
    """Read a model file into a :class:`Machine` (pressure tables beside it)."""
    path = Path(path)
    return loads_machine(read_text_file(path, "model file", "a readable TOML file"), base_dir=path.parent,
                         file=str(path))


MAX_FILE_BYTES = 16 * 2**20  # a model file or pressure table larger than this is not one


def read_text_file(path: Path, element: str, allowed: str) -> str:
    """The UTF-8 text of a user's file, or a ModelError naming it (missing, a folder, binary, too large)."""
    try:
        size = path.stat().st_size
        if path.is_dir():
            raise IsADirectoryError(21, "is a folder")
        if size > MAX_FILE_BYTES:
            raise ModelError(file=str(path), element=element, field=None,
                             allowed=f"{allowed} of at most {MAX_FILE_BYTES // 2**20} MiB", given=f"<{size} bytes>")
        data = path.read_bytes()
    except OSError as exc:
        raise ModelError(file=str(path), element=element, field=None, allowed=allowed,
                         given=f"<{exc.strerror or exc}>") from None
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        utf16 = data[:2] in (b"\xff\xfe", b"\xfe\xff")
        raise ModelError(file=str(path), element=element, field=None,
                         allowed="UTF-8 text" + (" (this file is UTF-16: save it as UTF-8)" if utf16 else ""),
                         given=f"<byte {data[exc.start]:#04x} at offset {exc.start}"
                               + (">" if utf16 else ", not UTF-8: a binary file?>")) from None


def loads_machine(text: str, *, base_dir: str | Path = ".", file: str | None = None) -> Machine:
    """Parse model-file text; ``base_dir`` is where pressure tables are looked up."""
    return _Loader(file, Path(base_dir)).machine(parse_toml(text, file))


MAX_KEY_PARTS = 64  # parts of one dotted key (tomllib takes quadratic time in them: 50000 parts, minutes)
_DOTTED = re.compile(r"""(?:\.[ \t]*(?:[A-Za-z0-9_-]+|"[^"\n]*"|'[^'\n]*')[ \t]*)+""")


def parse_toml(text: str, file: str | None) -> dict:
    """``tomllib.loads`` with every failure a ModelError naming the file (syntax, nesting, sizes)."""
    for m in _DOTTED.finditer(text):
        if m.group().count(".") >= MAX_KEY_PARTS:
            raise ModelError(file=file, element="model file", field=None,
                             allowed=f"valid TOML with dotted keys of at most {MAX_KEY_PARTS} parts",
                             given=f"<a dotted key of {m.group().count('.') + 1} or more parts>")
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ModelError(file=file, element="model file", field=None, allowed="valid TOML",
                         given=f"<{exc}>") from None
    except RecursionError:
        raise ModelError(file=file, element="model file", field=None, allowed="TOML nested to a sane depth",
                         given="<arrays or tables nested too deeply to read>") from None
    except ValueError as exc:  # an integer of more than 4300 digits
        raise ModelError(file=file, element="model file", field=None, allowed="valid TOML with numbers a "
                         "double can hold", given=f"<{str(exc).split(':')[0]}>") from None


class _Loader:
    def __init__(self, file: str | None, base_dir: Path) -> None:
        self.file = file
        self.base_dir = base_dir

    def err(self, element: str, field: str | None, allowed: str, given: Any) -> ModelError:
        return ModelError(file=self.file, element=element, field=field, allowed=allowed, given=given)

    def machine(self, doc: dict) -> Machine:
        from vproto.model.air_engine import ModelFileError, air_engine_hint

        if (hint := air_engine_hint(doc, self.file)) is not None:
            raise ModelFileError(hint, file=self.file, element="model file", field="air_engine")
        for key in doc:
            if key not in TOP_LEVEL:
                raise self.err("model file", key, f"one of the keys {sorted(TOP_LEVEL)}", key)
        name = doc.get("name")
        if not isinstance(name, str) or not name.strip() or not name.isprintable():
            raise self.err("model file", "name", "a non-empty string of printable characters", name)
        if not isinstance(doc.get("description", ""), str):
            raise self.err("model file", "description", "a string", doc["description"])
        tables = {k: self.array(doc, k) for k in SCHEMA}
        inertias = tuple(self.build(Inertia, "inertia", i, t) for i, t in enumerate(tables["inertia"]))
        if not inertias:
            raise self.err("model file", "inertia", "at least one [[inertia]] table", "none")
        shafts = tuple(self.build(Shaft, "shaft", i, t) for i, t in enumerate(tables["shaft"]))
        dampers = tuple(self.build(Damper, "damper", i, t) for i, t in enumerate(tables["damper"]))
        gears = tuple(self.build(Gear, "gear", i, t) for i, t in enumerate(tables["gear"]))
        excit = tuple(self.build(Excitation, "excitation", i, t) for i, t in enumerate(tables["excitation"]))
        cyls = tuple(self.build(Cylinder, "cylinder", i, t, self.cylinder_extra)
                     for i, t in enumerate(tables["cylinder"]))
        tds = tuple(self.build(TunedDamper, "tuned_damper", i, t, self.damper_extra)
                    for i, t in enumerate(tables["tuned_damper"]))
        couplings = tuple(self.build(Coupling, "coupling", i, t) for i, t in enumerate(tables["coupling"]))
        vds = tuple(self.build(ViscousDamper, "viscous_damper", i, t)
                    for i, t in enumerate(tables["viscous_damper"]))
        loads = tuple(self.build(Load, "load", i, t) for i, t in enumerate(tables["load"]))
        from vproto.model.machine import Mount

        mounts = tuple(self.build(Mount, "mount", i, t) for i, t in enumerate(tables["mount"]))
        raw_analysis = doc.get("analysis", {})
        analysis = self.analysis(raw_analysis)
        if any(c.compressor is not None for c in cyls) and isinstance(raw_analysis, dict) \
                and "strokes" not in raw_analysis:
            analysis = replace(analysis, strokes=2)  # a compressor cycle is one revolution
        from vproto.lumped.twin import assemble_machine

        machine = self.wrap(lambda: assemble_machine(
            name=name, inertias=inertias, shafts=shafts, dampers=dampers, gears=gears,
            excitations=excit, cylinders=cyls, tuned_dampers=tds, analysis=analysis, source=self.file,
            loads=loads, mounts=mounts, couplings=couplings, viscous_dampers=vds,
        ), {})
        if "governor" in doc:
            gov = self.governor(doc["governor"], machine)
            machine = self.wrap(lambda: replace(machine, governor=gov), doc["governor"])
        if "motor" in doc or "scenario" in doc:
            motor = self.motor(doc["motor"]) if "motor" in doc else None
            scenarios = tuple(self.scenario(i, t) for i, t in enumerate(self.array(doc, "scenario")))
            machine = self.wrap(lambda: replace(machine, motor=motor, scenarios=scenarios), {})
        return machine

    def motor(self, table: Any):
        """``[motor]``: nameplate data (fitted to an equivalent circuit) or the circuit itself."""
        from vproto.model.motor import CIRCUIT, MotorSpec

        if not isinstance(table, dict):
            raise self.err("model file", "motor", "a table [motor]", table)
        at = table.get("at")
        el = f"[motor] at '{at}'" if isinstance(at, str) and at.isprintable() else "[motor]"
        kw = self.fields(MOTOR, table, el)
        circuit = {k: kw.pop(k) for k in CIRCUIT if k in kw}
        if circuit and len(circuit) != len(CIRCUIT):
            missing = [k for k in CIRCUIT if k not in circuit]
            raise self.err(el, missing[0], f"all of the circuit fields {list(CIRCUIT)}", "<missing>")
        spec = self.wrap(lambda: MotorSpec(circuit=circuit or None, source=self.file, **kw), table)
        try:
            spec.params  # fit now: a bad nameplate is a model-file error
        except ModelError:
            raise
        return spec

    def scenario(self, index: int, table: dict):
        from vproto.studies.scenarios import Scenario

        el = self.label("scenario", index, table)
        kw = self.fields(SCENARIO, table, el)
        return self.wrap(lambda: Scenario(**kw), table)

    def governor(self, table: Any, machine: Machine):
        """``[governor]``: spring/damper (stiffness, damping), PI (kp, ki), or (frequency, damping_ratio)
        of the rigid train on the governor spring."""
        from vproto.model.machine import Governor

        if not isinstance(table, dict):
            raise self.err("model file", "governor", "a table [governor]", table)
        kw = self.fields(GOVERNOR, table, "[governor]")
        kind = kw.pop("type", "spring")
        if kind not in ("spring", "pi"):
            raise self.err("[governor]", "type", "'spring' or 'pi'", kind)
        at = kw.pop("at", machine.flywheel)
        if at not in machine.node_names:
            raise self.err("[governor]", "at", f"one of the nodes {sorted(machine.node_names)}", at)
        groups = {"spring": ("stiffness", "damping"), "pi": ("ki", "kp"), "tuned": ("frequency", "damping_ratio")}
        given = [g for g, keys in groups.items() if any(k in kw for k in keys)]
        if len(given) != 1:
            raise self.err("[governor]", None, "one of: stiffness and damping; kp and ki (type = 'pi'); "
                           "frequency and damping_ratio", sorted(kw) or "none")
        g = given[0]
        a, b = groups[g]
        if g == "tuned":
            if a not in kw:
                raise self.err("[governor]", a, "a governor frequency, e.g. '2 Hz'", "<missing>")
            if not kw[a] > 0:
                raise self.err("[governor]", a, "a positive governor frequency [Hz], e.g. '2 Hz'", table[a])
            zeta = kw.get(b, 0.7)
            if not 0 <= zeta <= 10:
                raise self.err("[governor]", b, "a damping ratio from 0 to 10", table[b])
            from vproto.lumped.governor import tuned_governor
            from vproto.model.rigid_motion import rigid_motion

            if not rigid_motion(machine)[machine.node_names.index(at)]:
                raise self.err("[governor]", a, "a train that turns freely (frequency and damping_ratio tune the "
                               "rigid train on the governor spring, and [[mount]] springs hold this one): give "
                               "stiffness and damping, or kp and ki", table[a])
            k, c = tuned_governor(machine, kw[a], kw.get(b, 0.7), at)
        else:
            k, c = kw.get(a, 0.0), kw.get(b, 0.0)
        return self.wrap(lambda: Governor(at=at, stiffness=k, damping=c), table)

    def array(self, doc: dict, key: str) -> list[dict]:
        v = doc.get(key, [])
        if isinstance(v, dict) or not isinstance(v, list) or not all(isinstance(t, dict) for t in v):
            raise self.err("model file", key, f"an array of tables [[{key}]]", v)
        return v

    def label(self, kind: str, index: int, table: dict) -> str:
        name = table.get("name")
        if isinstance(name, str) and name.isprintable():  # a newline in a name would break the one-line error
            return f"[[{kind}]] '{name}'"
        at = table.get("at")
        tail = f" (at '{at}')" if isinstance(at, str) and at.isprintable() else ""
        return f"[[{kind}]] #{index + 1}{tail}"

    def fields(self, schema: dict[str, Field], table: dict, element: str) -> dict[str, Any]:
        for key in table:
            if key not in schema:
                raise self.err(element, key, f"one of the fields {sorted(schema)}", key)
        out: dict[str, Any] = {}
        for key, f in schema.items():
            if key not in table:
                if f.required:
                    raise self.err(element, key, f"a value (required field '{key}' is missing)", "<missing>")
                if f.default is not None:
                    out[key] = f.default
                continue
            out[key] = self.value(element, key, f.kind, table[key])
        return out

    def value(self, element: str, key: str, kind: str, raw: Any) -> Any:
        if kind == "str":
            if not isinstance(raw, str) or not raw.strip():
                raise self.err(element, key, "a non-empty string", raw)
            if not raw.isprintable():  # names and prefixes end up in messages, file names and plots
                raise self.err(element, key, "a string of printable characters (no newlines, tabs or other "
                               "control characters)", raw)
            return raw
        if kind == "bool":
            if not isinstance(raw, bool):
                raise self.err(element, key, "true or false", raw)
            return raw
        if kind == "int":
            if isinstance(raw, bool) or not isinstance(raw, int):
                raise self.err(element, key, "an integer", raw)
            return raw
        if kind == "nodes2":
            if not (isinstance(raw, list) and len(raw) == 2 and all(isinstance(x, str) for x in raw)):
                raise self.err(element, key, 'two node names, e.g. ["a", "b"]', raw)
            return tuple(raw)
        if kind == "rpm3":
            if not (isinstance(raw, list) and len(raw) == 3
                    and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in raw)):
                raise self.err(element, key, "[start, stop, step] in rev/min, e.g. [750, 6500, 250]", raw)
            return tuple(float(x) for x in raw)
        if kind == "quadratic_damping":  # N*m*s^2/rad^2 has the dimension of an inertia
            try:
                return to_si(raw, "inertia")
            except ValueError:
                raise self.err(element, key, "a quadratic coefficient [N*m*s^2/rad^2], a number or a string "
                               "with a unit such as '0.2 N*m*s^2'", raw) from None
        try:
            return to_si(raw, kind)
        except ValueError as exc:
            raise self.err(element, key, str(exc), raw) from None

    def build(self, cls: type, kind: str, index: int, table: dict,
              extra: Callable[[dict, dict, str, int], None] | None = None):
        element = self.label(kind, index, table)
        kw = self.fields(SCHEMA[kind], table, element)
        if extra is not None:
            extra(kw, table, element, index)
        return self.wrap(lambda: cls(**kw), table)

    def wrap(self, make: Callable[[], Any], table: dict):
        """Construct, re-raising element checks with this file and the value as written."""
        try:
            return make()
        except ModelError as exc:
            numeric = isinstance(exc.given, (int, float)) and not isinstance(exc.given, bool)
            given = table.get(exc.field, exc.given) if (exc.field and numeric) else exc.given
            raise ModelError(file=self.file, element=exc.element, field=exc.field,
                             allowed=exc.allowed, given=given) from None

    def cylinder_extra(self, kw: dict, table: dict, element: str, index: int) -> None:
        kw.setdefault("name", f"cyl{index + 1}")
        load = kw.pop("load", None)
        comp = {k: kw.pop(k) for k in COMPRESSOR_FIELDS if k in kw}
        if load is None:
            if comp:
                raise self.err(element, next(iter(comp)), "this field only with load = \"compressor\"",
                               table[next(iter(comp))])
        elif load != "compressor":
            raise self.err(element, "load", "\"compressor\" (the only cylinder load besides pressure tables)", load)
        else:
            kw["compressor"] = self.compressor(comp, table, element)
            for key in ("pressure", "motored_pressure"):
                if key in kw:
                    raise self.err(element, key, "no pressure tables with load = \"compressor\" (the table is "
                                   "built from the indicator diagram)", table[key])
        for key in ("pressure", "motored_pressure"):
            prefix = kw.pop(key, None)
            if prefix is not None:
                kw[key] = load_pressure_tables(prefix, self.base_dir, model_file=self.file, element=element,
                                               field=key)

    def compressor(self, kw: dict, table: dict, element: str) -> CompressorLoad:
        """``load = "compressor"`` settings of a cylinder (see :class:`~vproto.model.machine.CompressorLoad`)."""
        if "suction_pressure" not in kw:
            raise self.err(element, "suction_pressure", "a value (required with load = \"compressor\")", "<missing>")
        if ("discharge_pressure" in kw) == ("pressure_ratio" in kw):
            raise self.err(element, "discharge_pressure",
                           "exactly one of 'discharge_pressure' and 'pressure_ratio' with load = \"compressor\"",
                           "both" if "pressure_ratio" in kw else "neither")
        if "pressure_ratio" in kw:
            ratio = kw.pop("pressure_ratio")
            if not ratio > 1.0:
                raise self.err(element, "pressure_ratio", "a pressure ratio > 1 (discharge / suction)",
                               table["pressure_ratio"])
            kw["discharge_pressure"] = ratio * kw["suction_pressure"]
        try:
            return CompressorLoad(**kw)
        except ModelError as exc:  # name the cylinder, show the value as written
            numeric = isinstance(exc.given, (int, float)) and not isinstance(exc.given, bool)
            given = table.get(exc.field, exc.given) if (exc.field and numeric) else exc.given
            raise self.err(element, exc.field, exc.allowed, given) from None

    def damper_extra(self, kw: dict, table: dict, element: str, index: int) -> None:
        kw.setdefault("name", f"{kw['at']}_damper_ring")

    def analysis(self, table: Any) -> AnalysisSettings:
        if not isinstance(table, dict):
            raise self.err("model file", "analysis", "a table [analysis]", table)
        kw = self.fields(ANALYSIS, table, "[analysis]")
        return self.wrap(lambda: AnalysisSettings(**kw), table)
