"""Model files (TOML): the user's main interface.

Numbers are SI (radians for angles); strings carry units and are parsed with
pint (``"1200 kg*mm^2"``, ``"80 mm"``, ``"0.9 deg"``).  Every bad input fails
with one :class:`~vproto.errors.ModelError` naming the file, the element, the
field, what is allowed and what was given.  See docs/model-files/index.md for the format.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any, Callable

from vproto.errors import ModelError
from vproto.model import fields
from vproto.model.fields import Spec, keys, made, read
from vproto.model.machine import (
    AnalysisSettings, Bearing, CompressorLoad, Coupling, Cylinder, Gear, Governor, Inertia,
    Machine, Mesh, Shaft, TunedDamper, ViscousDamper,
)
from vproto.model.driveline import Clutch, EngineMap, Planetary, Variator, Vehicle
from vproto.model.air_engine_runs import AirEngineRuns
from vproto.model.cvt_runs import CvtRuns
from vproto.model.gear_set import GearSet
from vproto.model.motor import CIRCUIT_FIELDS, MotorSpec
from vproto.model.pressure import load_pressure_tables
from vproto.model.text_file import MAX_FILE_BYTES, parse_toml, read_text_file  # noqa: F401 - part of this API
from vproto.model.scenario import Scenario
from vproto.model.kinds import kinds

__all__ = ["load_machine", "loads_machine", "SCHEMA", "COMPRESSOR_FIELDS", "TABLES", "field_tables", "field_blocks"]

# Keys of tables that the loader resolves into their record's fields (the fields themselves are declared
# on the records, vproto.model.machine).
_OPTIONAL = {k: replace(s, required=False) for k, s in fields.specs(CompressorLoad).items()}
CYLINDER_EXTRA: dict[str, Spec] = {
    "load": Spec("str", choices=("compressor",), hint="the only cylinder load besides pressure tables",
                 doc='"compressor": the pressure table is built from the indicator diagram'),
    **_OPTIONAL,
    "pressure_ratio": Spec("ratio", 1.0, open_lo=True, what="pressure ratio", hint="discharge / suction",
                           doc="instead of discharge_pressure"),
}
GOVERNOR_EXTRA: dict[str, Spec] = {
    "type": Spec("str", choices=("spring", "pi"), doc="spring: stiffness and damping; pi: kp and ki"),
    "ki": Spec("stiffness", 0.0, doc="PI integral gain (= stiffness)"),
    "kp": Spec("damping", 0.0, doc="PI proportional gain (= damping)"),
    "frequency": Spec("frequency", 0.0, open_lo=True, what="governor frequency",
                      doc="or: the rigid train on the governor spring tuned to this frequency"),
    "damping_ratio": Spec("ratio", 0.0, 10.0, what="damping ratio", doc="with frequency; default 0.7"),
}
#: model-file table -> (its record class, keys the loader resolves); [[kind]] arrays first
TABLES: dict[str, tuple[type, dict[str, Spec]]] = {
    "inertia": (Inertia, {}), "shaft": (Shaft, {}), "coupling": (Coupling, {}),
    "viscous_damper": (ViscousDamper, {}),
    "gear": (Gear, {}), "mesh": (Mesh, {}), "bearing": (Bearing, {}),
    "cylinder": (Cylinder, CYLINDER_EXTRA),
    "tuned_damper": (TunedDamper, {}),
    "variator": (Variator, {}), "clutch": (Clutch, {}), "planetary": (Planetary, {}),
    **{table: (kind, {}) for table, kind in kinds().items()},  # the element protocol's kinds (vproto.model.kinds)
    "vehicle": (Vehicle, {}), "engine_map": (EngineMap, {}), "scenario": (Scenario, {}), "gear_set": (GearSet, {}),
    "cvt_runs": (CvtRuns, {}), "air_engine_runs": (AirEngineRuns, {}),
    "analysis": (AnalysisSettings, {}), "governor": (Governor, GOVERNOR_EXTRA), "motor": (MotorSpec, CIRCUIT_FIELDS),
}
_ARRAYS = ("inertia", "shaft", "coupling", "viscous_damper", "gear", "mesh", "bearing",
           "cylinder", "tuned_damper", "variator", "clutch", "planetary", *kinds())
#: the keys of every [[kind]] array of elements
SCHEMA: dict[str, dict[str, Spec]] = {k: keys(*TABLES[k]) for k in _ARRAYS}
ANALYSIS, GOVERNOR, MOTOR, SCENARIO = (keys(*TABLES[k]) for k in ("analysis", "governor", "motor", "scenario"))
SINGLE = ("analysis", "governor", "motor", "vehicle", "engine_map", "gear_set", "cvt_runs",
          "air_engine_runs")  # [table]s
TOP_LEVEL = {"name", "description", "analysis", "governor", "motor", "scenario", "vehicle", "engine_map", "gear_set",
             "cvt_runs", "air_engine_runs", *SCHEMA}
COMPRESSOR_FIELDS = (*_OPTIONAL, "pressure_ratio")


def field_blocks() -> dict[str, list[str]]:
    """The reference tables of the crank-train, compressor and driveline model files (from the
    declarations): per model-file table, its field table and those of the records it holds
    (a stepped shaft's ``sections``, a variator's ``ratio_map``, ...)."""
    from vproto.model.shaft_geometry import ShaftSection

    from vproto.model.cvt_runs import ThrottlePoint
    from vproto.model.driveline import EngagementPoint, EngineHarmonic, EngineMapRow, RatioPoint, TractionPoint

    head = {k: f"`[{k}]`" if k in SINGLE else f"`[[{k}]]`" for k in TABLES}
    blocks = {k: [f"{head[k]}\n\n{fields.markdown_table(*TABLES[k])}"] for k in TABLES}
    blocks["shaft"].append(f"`[[shaft]]` `sections = [{{...}}, ...]`, each\n\n{fields.markdown_table(ShaftSection)}")
    for owner, key, record in (("variator", "ratio_map", RatioPoint), ("variator", "traction_curve", TractionPoint),
                               ("clutch", "engagement", EngagementPoint),
                               ("engine_map", "harmonics", EngineHarmonic), ("engine_map", "rows", EngineMapRow),
                               ("cvt_runs", "throttle_map", ThrottlePoint)):
        blocks[owner].append(f"{head[owner]} `{key} = [{{...}}, ...]`, each\n\n{fields.markdown_table(record)}")
    return blocks


def field_tables() -> str:
    """Every table of :func:`field_blocks`, in the order of :data:`TABLES`."""
    return "\n\n".join(b for blocks in field_blocks().values() for b in blocks)


def load_machine(path: str | Path) -> Machine:
    """Read a model file into a :class:`Machine` (pressure tables beside it)."""
    path = Path(path)
    return loads_machine(read_text_file(path, "model file", "a readable TOML file"), base_dir=path.parent,
                         file=str(path))


def loads_machine(text: str, *, base_dir: str | Path = ".", file: str | None = None) -> Machine:
    """Parse model-file text; ``base_dir`` is where pressure tables are looked up."""
    return machine_from_doc(parse_toml(text, file), base_dir=base_dir, file=file)


def machine_from_doc(doc: dict, *, base_dir: str | Path = ".", file: str | None = None) -> Machine:
    """The :class:`Machine` of a parsed model file (:func:`parse_toml`)."""
    return _Loader(file, Path(base_dir)).machine(doc)


class _Loader:
    def __init__(self, file: str | None, base_dir: Path) -> None:
        self.file = file
        self.base_dir = base_dir

    def err(self, element: str, field: str | None, allowed: str, given: Any) -> ModelError:
        return ModelError(file=self.file, element=element, field=field, allowed=allowed, given=given)

    def machine(self, doc: dict) -> Machine:
        from vproto.model.kind import old_air_engine_layout

        old_air_engine_layout(doc, self.file)
        for key in doc:
            if key not in TOP_LEVEL:
                raise self.err("model file", key, f"one of the keys {sorted(TOP_LEVEL)}", key)
        name = doc.get("name")
        if not isinstance(name, str) or not name.strip() or not name.isprintable():
            raise self.err("model file", "name", "a non-empty string of printable characters", name)
        if not isinstance(doc.get("description", ""), str):
            raise self.err("model file", "description", "a string", doc["description"])
        built = {k: tuple(self.build(k, i, t) for i, t in enumerate(self.array(doc, k))) for k in SCHEMA}
        inertias, cyls = built["inertia"], built["cylinder"]
        if not inertias:
            raise self.err("model file", "inertia", "at least one [[inertia]] table", "none")
        raw_analysis = doc.get("analysis", {})
        analysis = self.analysis(raw_analysis)
        if any(c.compressor is not None for c in cyls) and isinstance(raw_analysis, dict) \
                and "strokes" not in raw_analysis:
            analysis = replace(analysis, strokes=2)  # a compressor cycle is one revolution
        from vproto.model.assemble import assemble_machine

        vehicle = self.single(doc, "vehicle")
        engine_map = self.single(doc, "engine_map")
        if vehicle is not None:  # the vehicle's node
            if any(i.name == vehicle.name for i in inertias):
                raise self.err(f"[vehicle] '{vehicle.name}'", "name", "a new node name for the vehicle (not an "
                               "[[inertia]]: the vehicle adds its node, inertia mass * wheel_radius^2)", vehicle.name)
            inertias += (Inertia(name=vehicle.name, inertia=vehicle.inertia),)
        machine = self.wrap(lambda: assemble_machine(
            name=name, inertias=inertias, shafts=built["shaft"], gears=built["gear"],
            cylinders=cyls, tuned_dampers=built["tuned_damper"], analysis=analysis,
            source=self.file, couplings=built["coupling"],
            elements=tuple(e for table in kinds() for e in built[table]),
            viscous_dampers=built["viscous_damper"], meshes=built["mesh"], bearings=built["bearing"],
            variators=built["variator"], clutches=built["clutch"], planetaries=built["planetary"],
            vehicle=vehicle, engine_map=engine_map,
        ), {})
        if "governor" in doc:
            gov = self.governor(doc["governor"], machine)
            machine = self.wrap(lambda: replace(machine, governor=gov), doc["governor"])
        if "cvt_runs" in doc:
            runs = self.single(doc, "cvt_runs")
            machine = self.wrap(lambda: replace(machine, cvt_runs=runs), doc["cvt_runs"])
        if "air_engine_runs" in doc:
            machine = self.air_engine(doc, machine)
        if "motor" in doc or "scenario" in doc or "gear_set" in doc:
            motor = self.motor(doc["motor"]) if "motor" in doc else None
            scenarios = tuple(self.scenario(i, t) for i, t in enumerate(self.array(doc, "scenario")))
            gear_set = self.single(doc, "gear_set")
            machine = self.wrap(lambda: replace(machine, motor=motor, scenarios=scenarios, gear_set=gear_set),
                                doc.get("gear_set", {}))
        return machine

    def air_engine(self, doc: dict, machine: Machine) -> Machine:
        """The machine with its ``[air_engine_runs]``, checked to be an air engine's (its nodes and kinds)."""
        from vproto.model.air_engine_machine import air_engine_of

        runs = self.single(doc, "air_engine_runs")
        runs = self.wrap(lambda: replace(runs, description=doc.get("description", "")), doc["air_engine_runs"])
        machine = replace(machine, air_engine=runs)
        try:
            air_engine_of(machine)
        except ModelError as exc:
            raise self.err("[air_engine_runs]", exc.field, f"{exc.allowed} (an air engine's runs need its machine)",
                           exc.given) from None
        return machine

    def single(self, doc: dict, key: str):
        """A ``[vehicle]`` or ``[engine_map]`` table's record, or ``None`` when the file has none."""
        if key not in doc:
            return None
        table = doc[key]
        if not isinstance(table, dict):
            raise self.err("model file", key, f"a table [{key}]", table)
        name = table.get("name", table.get("at"))
        el = f"[{key}] '{name}'" if isinstance(name, str) and name.isprintable() else f"[{key}]"
        if key == "vehicle" and "name" not in table:
            el = "[vehicle] 'vehicle'"
        if key == "engine_map":
            el = f"[engine_map] at '{name}'" if isinstance(name, str) and name.isprintable() else "[engine_map]"
        kw = self.read(key, table, el)
        return self.wrap(lambda: TABLES[key][0](**kw), table)

    def motor(self, table: Any):
        """``[motor]``: nameplate data (fitted to an equivalent circuit) or the circuit itself."""
        from vproto.model.motor import CIRCUIT

        if not isinstance(table, dict):
            raise self.err("model file", "motor", "a table [motor]", table)
        at = table.get("at")
        el = f"[motor] at '{at}'" if isinstance(at, str) and at.isprintable() else "[motor]"
        kw = self.read("motor", table, el)
        circuit = {k: kw.pop(k) for k in CIRCUIT if k in kw}
        if circuit and len(circuit) != len(CIRCUIT):
            missing = [k for k in CIRCUIT if k not in circuit]
            raise self.err(el, missing[0], f"all of the circuit fields {list(CIRCUIT)}", "<missing>")
        spec = self.wrap(lambda: MotorSpec(circuit=circuit or None, source=self.file, **kw), table)
        spec.params  # fit now: a bad nameplate is a model-file error
        return spec

    def scenario(self, index: int, table: dict):
        el = self.label("scenario", index, table)
        kw = self.read("scenario", table, el)
        return self.wrap(lambda: Scenario(**kw), table)

    def governor(self, table: Any, machine: Machine):
        """``[governor]``: spring/damper (stiffness, damping), PI (kp, ki), or (frequency, damping_ratio)
        of the rigid train on the governor spring."""
        if not isinstance(table, dict):
            raise self.err("model file", "governor", "a table [governor]", table)
        kw = self.read("governor", table, "[governor]")
        kw.pop("type", None)  # the keys given say which kind (checked above: "spring" or "pi")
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
            from vproto.model.rigid_motion import rigid_motion, tuned_governor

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

    def read(self, kind: str, table: dict, element: str) -> dict[str, Any]:
        cls, extra = TABLES[kind]
        return read(cls, table, element, file=self.file, extra=extra)

    def build(self, kind: str, index: int, table: dict):
        element = self.label(kind, index, table)
        kw = self.read(kind, table, element)
        if kind == "cylinder":
            self.cylinder_extra(kw, table, element, index)
        elif kind == "tuned_damper":
            kw.setdefault("name", f"{kw['at']}_damper_ring")
        record = self.wrap(lambda: TABLES[kind][0](**kw), table)
        if hasattr(record, "file_checks"):  # an element kind's checks of the file's values
            self.wrap(record.file_checks, table)
        return record

    def wrap(self, make: Callable[[], Any], table: dict):
        """Construct, re-raising element checks with this file and the value as written."""
        return made(make, table, self.file)

    def cylinder_extra(self, kw: dict, table: dict, element: str, index: int) -> None:
        kw.setdefault("name", f"cyl{index + 1}")
        load = kw.pop("load", None)
        comp = {k: kw.pop(k) for k in COMPRESSOR_FIELDS if k in kw}
        if load is None:
            if comp:
                raise self.err(element, next(iter(comp)), "this field only with load = \"compressor\"",
                               table[next(iter(comp))])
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
        for key in ("harmonics", "misfire_harmonics"):
            if kw.get(key) is not None:
                from vproto.model.harmonics import read_harmonics

                kw[key] = read_harmonics(kw[key], self.base_dir, model_file=self.file, element=element, field=key)

    def compressor(self, kw: dict, table: dict, element: str) -> CompressorLoad:
        """``load = "compressor"`` settings of a cylinder (see :class:`~vproto.model.machine.CompressorLoad`)."""
        if "suction_pressure" not in kw:
            raise self.err(element, "suction_pressure", "a value (required with load = \"compressor\")", "<missing>")
        if ("discharge_pressure" in kw) == ("pressure_ratio" in kw):
            raise self.err(element, "discharge_pressure",
                           "exactly one of 'discharge_pressure' and 'pressure_ratio' with load = \"compressor\"",
                           "both" if "pressure_ratio" in kw else "neither")
        if "pressure_ratio" in kw:
            kw["discharge_pressure"] = kw.pop("pressure_ratio") * kw["suction_pressure"]
        try:
            return made(lambda: CompressorLoad(**kw), table, self.file)
        except ModelError as exc:  # name the cylinder
            raise self.err(element, exc.field, exc.allowed, exc.given) from None

    def analysis(self, table: Any) -> AnalysisSettings:
        if not isinstance(table, dict):
            raise self.err("model file", "analysis", "a table [analysis]", table)
        kw = self.read("analysis", table, "[analysis]")
        return self.wrap(lambda: AnalysisSettings(**kw), table)
