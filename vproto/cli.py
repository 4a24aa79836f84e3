"""The ``vproto`` command line.

    vproto modes MODEL [--engine lumped|mujoco] [--json] [--rpm N] [--crank-angle DEG]
    vproto sweep MODEL --rpm START:STOP:STEP [--orders 2 4 6] [--json] [--csv FILE] [--out FILE.nc]
    vproto run [MODEL ...] [--out DIR]
    vproto export-mjcf MODEL --out DIR
    vproto export-fmu MODEL --out FILE.fmu [--input NODE ...] [--parameter FIELD ...] [--rpm N] [--duration T]
    vproto doe AIR_ENGINE_MODEL [--out DIR] [--executor local|serial|dask] [--workers N]
    vproto study MODEL --vary FIELD=LEVELS ... [--design full|taguchi|lhs N|random N] [--objective NAME ...]
                 [--set FIELD=VALUE ...] [--analysis grey_relational [--weights W ...] [--reference V|best ...]]
                 [--executor serial|local|dask] [--out DIR] [--json]

``vproto doe`` is a preset of ``vproto study``: the air engine's ``[air_engine_runs]`` timing levels on an
orthogonal array, graded by the source's grey relational analysis.

MODEL is a model file or the name of a shipped example (``i4_crank``).
Errors in the input print one line naming the file, element and field and
exit with status 2.
"""

from __future__ import annotations

import argparse
import os
import re
import sys
from pathlib import Path
from typing import Sequence

from vproto.errors import VprotoError

__all__ = ["main", "build_parser", "parse_args"]

_MODEL_HELP = ("model file (.toml) or the name of a shipped example (i4_crank, i4_crank_damper, compressor_startup, "
               "geared_compressor, propulsion_line, air_engine, ...)")


def _model_path(text: str) -> Path:
    from vproto.assets import model_path

    return model_path(text)


def _output_file(text: str | None, option: str, overwrite: bool = False) -> Path | None:
    """Check an output file option before any work: its folder exists or can be made; the path is a new
    file, or (``overwrite``) a regular file to replace; never a folder, a device, a FIFO or a link."""
    if text is None:
        return None
    from vproto.errors import OptionError
    from vproto.io import output_folder, special_file

    allowed = "a file to write (its folder existing or to be created)"
    p = Path(text)
    if not text.strip() or p.is_dir():
        raise OptionError(option, allowed, text, "a folder" if text.strip() else "an empty path")
    what = special_file(p)
    if what is not None:
        raise OptionError(option, allowed + "; only a regular file is ever replaced", text, what)
    if p.exists() and not overwrite:
        raise OptionError(option, "a new file (or --overwrite to replace an existing one)", text, "an existing file")
    for parent in p.parents:
        if parent.exists() and not parent.is_dir():
            raise OptionError(option, allowed, text, f"below the file '{parent}'")
    try:
        output_folder(p.parent, option, whole=False)
    except OptionError as exc:
        raise OptionError(option, allowed, text, exc.why) from None
    return p


def _netcdf_file(text: str | None, option: str = "--out", overwrite: bool = False) -> Path | None:
    """Check a netCDF output option (``F.nc``) and that the optional extra is installed, before any work."""
    if text is None:
        return None
    from vproto.errors import MissingExtraError, OptionError

    allowed = "a netCDF file name ending in .nc"
    if not text.strip().lower().endswith(".nc"):
        raise OptionError(option, allowed, text)
    try:
        from vproto.results.labelled import netcdf_engine, require

        require("pandas")
        require("xarray")
        netcdf_engine()
    except MissingExtraError as exc:
        raise OptionError(option, allowed + ", with the optional extra installed", text, str(exc)) from None
    return _output_file(text, option, overwrite)


#: local worker processes at most this many per core (each holds a model, its kernel and a MuJoCo run)
WORKERS_PER_CORE = 4


def _check_workers(workers: int | None) -> None:
    """``--workers``: 1 to :data:`WORKERS_PER_CORE` x the machine's cores (more only thrash and fill memory)."""
    if workers is None:
        return
    from vproto.errors import OptionError

    cores = os.cpu_count() or 1
    if not 1 <= workers <= WORKERS_PER_CORE * cores:
        raise OptionError("--workers", f"a number of local worker processes from 1 to {WORKERS_PER_CORE * cores} "
                          f"({WORKERS_PER_CORE} per core, {cores} cores here; a larger cluster: --scheduler)",
                          workers)


def _print_json(obj) -> None:
    """JSON on stdout; a non-finite number is an error, never ``NaN`` or ``Infinity`` in the output."""
    from vproto.io import json_text

    print(json_text(obj))


def _load(text: str, args: argparse.Namespace | None = None):
    """The machine of a model argument (any layout: an air engine's file gives its machine of element kinds,
    with its runs), its implausible values said as warnings (``--strict``: an error)."""
    from vproto.model.files import load_machine

    return _prepared(load_machine(_model_path(text)), args)


def _prepared(machine, args: argparse.Namespace | None = None):
    """A loaded machine resolved (a coupling's default damping) and its implausible values said."""
    if not machine.resolved:  # a coupling's default damping: the twin's first mode (vproto.lumped.twin.resolved)
        from vproto.lumped.twin import resolved

        machine = resolved(machine)
    if args is not None:
        from vproto.model.plausibility import check_machine

        _plausible(check_machine(machine), args)
    return machine


def _plausible(found, args: argparse.Namespace) -> None:
    """Print each :class:`~vproto.model.plausibility.Implausible` as a warning, or with ``--strict`` raise
    the first as an error (exit 2)."""
    if not found:
        return
    if getattr(args, "strict", False):
        from vproto.errors import ModelError

        f = found[0]
        raise ModelError(file=f.file, element=f.element, field=f.field,
                         allowed=f"a value inside what {f.practice} (--strict: implausible values are errors; "
                                 f"{f.hint})", given=f.shown)
    held = getattr(args, "held_warnings", None)
    for f in found:
        if held is None:
            print(f"vproto: warning: {f}", file=sys.stderr)
        else:
            held.append(str(f))


def _orders(values: Sequence[str] | None) -> list[float] | None:
    if not values:
        return None
    out: list[float] = []
    for v in values:
        for part in v.replace(",", " ").split():
            try:
                out.append(float(part))
            except ValueError:
                from vproto.errors import ModelError

                raise ModelError(file=None, element="command line", field="--orders",
                                 allowed="positive numbers such as 2 4 6 or 0.5,1,1.5", given=part) from None
    return out


def _cmd_modes(args: argparse.Namespace) -> int:
    import vproto
    from vproto.errors import OptionError

    machine = _load(args.model, args)
    if machine.air_engine is not None:  # its runs' own analysis: the lumped twin at an operating point
        return _air_engine_modes(machine, args)
    if args.crank_angle is not None:
        raise OptionError("--crank-angle", "an air-engine model with it (it sets the operating point of its lumped "
                          "twin); a crank train's modes take none", args.crank_angle)
    speed_dependent = machine.speed_dependent
    if args.rpm is not None and not (speed_dependent and args.engine == "lumped"):
        raise OptionError("--rpm", "an air-engine model, or a lumped twin with speed-dependent elements (a "
                          "[[pendulum_absorber]], a traction contact: the speed they are linearised about); this "
                          "model's modes take none", args.rpm)
    import math

    from vproto.model.machine import MAX_RPM

    if args.rpm is not None and not (math.isfinite(args.rpm) and 0.0 < args.rpm <= MAX_RPM):
        raise OptionError("--rpm", f"a speed above 0 and up to {MAX_RPM:g} rev/min", args.rpm)
    if args.engine == "mujoco":  # its progress bar on stderr (drawn once the work takes a second), or none: --quiet
        from vproto.mujoco.linearise import mujoco_modes

        result = mujoco_modes(machine, progress=not args.quiet)
    else:
        result = vproto.modes(machine, engine=args.engine, rpm=args.rpm)
    from vproto.model.plausibility import check_modes

    _plausible(check_modes(result.modes, machine), args)
    if args.json:
        _print_json(result.to_dict())
        return 0
    at = ""
    if speed_dependent and args.engine == "lumped":
        rpm = args.rpm if args.rpm is not None else machine.analysis.sweep_rpm[1]
        at = f" at {rpm:g} rev/min (speed-dependent elements linearised there; --rpm sets it)"
    print(f"{machine.name}: natural frequencies ({result.engine} engine), "
          f"{result.rigid_body_modes} rigid-body mode(s){at}")
    _print_modes(result)
    roots = result.meta.get("real_roots")
    if roots:  # non-oscillatory roots (a traction contact's junctions): one growing is an instability
        grow = [r for r in roots if r > 0]
        print(f"real roots [1/s]: {', '.join(f'{r:.4g}' for r in roots)}"
              + (f" ({len(grow)} growing: unstable)" if grow else " (all decaying)"))
    return 0


def _air_engine_modes(machine, args: argparse.Namespace) -> int:
    """The air engine's lumped twin at an operating point (:mod:`vproto.lumped.air_engine`)."""
    import math

    from vproto.errors import OptionError
    from vproto.lumped.air_engine import air_engine_twin
    from vproto.model.air_engine_machine import air_engine_of
    from vproto.units import RPM_PER_RAD_S

    if args.engine != "lumped":
        raise OptionError("--engine", "lumped for an air-engine model (its modes come from the lumped twin at an "
                          "operating point; tests/test_air_engine_modes.py compares it with the MuJoCo model)",
                          args.engine)
    if args.rpm is not None and not (math.isfinite(args.rpm) and 0.0 <= args.rpm <= 6000.0):
        raise OptionError("--rpm", "a speed from 0 to 6000 rev/min (it sets the crank's load and friction damping)",
                          args.rpm)
    if args.crank_angle is not None and not (math.isfinite(args.crank_angle) and abs(args.crank_angle) <= 3600.0):
        raise OptionError("--crank-angle", "a crank angle [deg] from TDC, within ±3600", args.crank_angle)
    engine = air_engine_of(machine)
    twin = air_engine_twin(engine, crank_angle=None if args.crank_angle is None else math.radians(args.crank_angle),
                           rpm=args.rpm)
    result = twin.modes()
    if args.json:
        _print_json(result.to_dict())
        return 0
    closed = [c for c, f in twin.contact_forces.items() if f > 0.0]
    print(f"{engine.name}: natural frequencies (lumped twin), {result.rigid_body_modes} rigid-body mode(s) (the "
          f"crank train), at crank angle {math.degrees(twin.crank_angle):.1f} deg, "
          f"{twin.speed * RPM_PER_RAD_S:.0f} rev/min; contacts closed: {', '.join(closed)}")
    _print_modes(result)
    return 0


def _print_modes(result) -> None:
    nodes = list(result.node_names)
    widths = [max(7, len(n)) for n in nodes]
    print(f"{'mode':>4} {'f [Hz]':>10} {'zeta [%]':>9}  " + " ".join(f"{n:>{w}}" for n, w in zip(nodes, widths)))
    for k, m in enumerate(result.modes, start=1):
        shape = " ".join(f"{m.shape[n]:>+{w}.3f}" for n, w in zip(nodes, widths))
        print(f"{k:>4} {m.frequency_hz:>10.2f} {100 * m.damping_ratio:>9.3f}  {shape}")


def _cmd_sweep(args: argparse.Namespace) -> int:
    from vproto.lumped.sweep import order_key, parse_rpm_range, sweep

    csv = _output_file(args.csv, "--csv", args.overwrite)
    nc = _netcdf_file(args.out, "--out", args.overwrite)
    machine = _load(args.model, args)
    if machine.air_engine is not None:  # no periodic excitation to sweep: say what analyses it
        from vproto.errors import ModelFileError

        f = machine.source or machine.name
        raise ModelFileError(f"{f} is an air engine's model file ([air_engine_runs]): `vproto run {f}` and "
                             f"`vproto doe {f}` analyse it; sweep takes machines with a periodic excitation "
                             "([[cylinder]] or [[excitation]])", file=machine.source, element="model file",
                             field="air_engine_runs")
    if args.misfire:  # that cylinder on its motored tables or misfire harmonics
        machine = machine.with_misfire(args.misfire)
    if args.rpm is None:  # the model's own speeds: [analysis] sweep_rpm
        a, b, c = machine.analysis.sweep_rpm
        args.rpm = f"{a:g}:{b:g}:{c:g}"
    rpm = parse_rpm_range(args.rpm)
    result = sweep(machine, rpm, orders=_orders(args.orders))
    _plausible(list(result.implausible), args)
    if args.json:
        _print_json(result.to_dict())
    if csv:
        result.to_csv(csv)
    if nc:
        result.to_netcdf(nc)
    if args.json:
        return 0
    misfiring = f", {args.misfire} misfiring" if args.misfire else ""
    print(f"{machine.name}: order response, {len(result.rpm)} speeds x {len(result.orders)} orders{misfiring}")
    limit = ("no limit set: [analysis] nose_limit" if result.nose_limit is None
             else f"limit {result.nose_limit * 57.29577951308232:.3g} deg per order")
    print(f"nose '{result.nose}' amplitude [deg] ({limit})")
    shown = list(result.orders)[:12]
    print(f"{'rpm':>7} " + " ".join(f"{order_key(o):>7}" for o in shown) + f" {'total':>8}")
    amp = result.amplitude_deg(result.nose)
    tot = result.total_deg[result.nose]
    for i, r in enumerate(result.rpm):
        print(f"{r:>7.0f} " + " ".join(f"{amp[i, k]:>7.4f}" for k in range(len(shown))) + f" {tot[i]:>8.4f}")
    files = [str(f) for f in (csv, nc) if f]
    if files:
        print(f"all {len(result.orders)} orders written to {' and '.join(files)}")
    elif len(result.orders) > len(shown):
        print(f"({len(result.orders) - len(shown)} more orders: use --json, --csv FILE or --out FILE.nc for all)")
    over = result.nose_exceedances()
    if over:
        print("orders above the nose limit: " + ", ".join(
            f"{e['order']} (max {e['max_deg']:.3f} deg at {e['at_rpm']:.0f} rev/min)" for e in over))
    return 0


def _cmd_run(args: argparse.Namespace) -> int:
    from vproto.errors import OptionError
    from vproto.io import output_folder
    from vproto.output.report import run_report

    # every argument is checked before any work
    _check_workers(args.workers)
    models = [_model_path(m) for m in args.models] if args.models else None
    machines = [_load(str(path), args) for path in models or ()]
    if any(m.air_engine is not None for m in machines):  # an air engine's runs have their own report
        if len(machines) != 1:
            from vproto.errors import ModelError

            raise ModelError(file=None, element="command line", field="models",
                             allowed="one air-engine model file per `vproto run` (it has its own report)",
                             given=[str(m) for m in models])
        return _run_air_engine(machines[0], args)
    for opt, value in (("--workers", args.workers), ("--no-doe", args.no_doe or None)):
        if value is not None:
            raise OptionError(opt, "an air-engine model with it (it sets the air engine's studies)", value,
                              "the models are crank-train or compressor models")
    out = output_folder(args.out, "--out")
    out = run_report(models, out, progress=not args.quiet)
    print(f"report written to {out.resolve()}")
    print(f"  summary: {(out / 'summary.json').resolve()}")
    return 0


def _run_air_engine(machine, args: argparse.Namespace) -> int:
    from vproto.model.air_engine_machine import air_engine_of
    from vproto.output.air_engine_report import air_engine_report
    from vproto.studies.air_engine import check_studies
    from vproto.io import output_folder

    engine = air_engine_of(machine)
    check_studies(engine, timing=not args.no_doe)  # every case of every study, before any work
    out = output_folder(args.out, "--out")
    s = air_engine_report(engine, out, progress=not args.quiet, workers=args.workers, timing=not args.no_doe)
    print(f"{engine.name}: {s['mean_speed_rpm']:.1f} rev/min, mean torque {s['mean_torque_nm']:.3f} N m, "
          f"ideal power {s['ideal_power_w']:.1f} W, efficiency {100 * s['efficiency']:.1f} %, "
          f"mean gas temperature {s['mean_gas_temperature_k']:.1f} K")
    print(f"report written to {out.resolve()}")
    print(f"  summary: {(out / 'summary.json').resolve()}")
    return 0


def _check_executor(args: argparse.Namespace) -> None:
    """``--executor``, ``--workers`` and ``--scheduler`` of ``doe`` and ``study``, before any work."""
    from vproto.errors import OptionError

    _check_workers(args.workers)
    if args.scheduler is not None and args.executor != "dask":
        raise OptionError("--scheduler", "--executor dask with it", args.scheduler, f"--executor is {args.executor}")
    if args.workers is not None and args.executor == "serial":
        raise OptionError("--workers", "no --workers with --executor serial (one case after the other, here)",
                          args.workers)
    if args.workers is not None and args.scheduler is not None:
        raise OptionError("--workers", "no --workers with --scheduler (its cluster has its own workers)",
                          args.workers)
    if args.executor == "dask":
        try:
            import dask.distributed  # noqa: F401
        except ImportError as exc:
            raise OptionError("--executor", "an installed executor", "dask",
                              f"dask.distributed is not installed: pip install 'vproto[dask]' ({exc})") from None


def _cmd_doe(args: argparse.Namespace) -> int:
    from vproto.model.load import load_air_engine
    from vproto.output.air_engine_report import timing_report
    from vproto.studies.air_engine import check_studies
    from vproto.studies.doe import SCHEDULER_TIMEOUT, connect_scheduler
    from vproto.io import output_folder

    # every argument, the model and every case of the design are checked before any work
    _check_executor(args)
    engine = load_air_engine(_model_path(args.model))
    check_studies(engine, timing=True, others=False)
    # a running scheduler must answer within SCHEDULER_TIMEOUT (5 s), not Dask's 30 s
    client = connect_scheduler(args.scheduler, timeout=SCHEDULER_TIMEOUT, option="--scheduler") \
        if args.scheduler else None
    try:
        out = output_folder(args.out, "--out")
        block = timing_report(engine, out, executor=args.executor, workers=args.workers, client=client,
                              progress=not args.quiet)
    finally:
        if client is not None:
            client.close()
    b = block["best_indicators"]
    print(f"{engine.name}: best of {block['array_runs']} runs (grey relational grade): run {block['best_run']} "
          + ", ".join(f"{k} {v:.4g}" for k, v in block["best_combination"].items()))
    print(f"  -> {b['ideal_power_w']:.0f} W, efficiency {100 * b['efficiency']:.1f} %, mean gas temperature "
          f"{b['mean_gas_temperature_k']:.0f} K at {b['mean_speed_rpm']:.0f} rev/min")
    print("  source optimum: 1 MPa, 5 / 46 / - / 124 deg -> 1.31 kW, 51.1 %, 234 K")
    print(f"results in {out.resolve()} (timing.json, timing.png, manifest.json; the study in timing/: "
          "results.csv, results.json, main_effects.png, grey_relational.png, cases/*.json)")
    return 0


def _values_text(values: dict) -> str:
    """``field = value, ...`` of a study's case (floats to 6 significant digits)."""
    return ", ".join(f"{k} = {v:.6g}" if isinstance(v, float) else f"{k} = {v}" for k, v in values.items())


def _analysis(args: argparse.Namespace):
    """The analysis step of ``vproto study`` (``--analysis`` with ``--grade``, ``--weights``, ``--reference``,
    ``--projection``), or None."""
    from vproto.errors import OptionError

    extra = [o for o, v in (("--grade", args.grade), ("--weights", args.weights), ("--reference", args.reference),
                            ("--projection", args.projection or None)) if v is not None]
    if args.analysis is None:
        if extra:
            raise OptionError(extra[0], "with --analysis grey_relational", extra[0])
        return None
    from vproto.studies.analysis import GreyRelational

    ref = None
    if args.reference is not None:
        ref = []
        for text in args.reference:
            if text.strip().lower() == "best":
                ref.append(None)
                continue
            try:
                ref.append(float(text))
            except ValueError:
                raise OptionError("--reference", "expected values (numbers in each objective's unit) or 'best'",
                                  text) from None
    return GreyRelational(objectives=None if args.grade is None else tuple(args.grade),
                          weights=None if args.weights is None else tuple(args.weights),
                          reference=None if ref is None else tuple(ref), projection=bool(args.projection))


def _cmd_study(args: argparse.Namespace) -> int:
    """``vproto study``: a parameter study on any crank-train or drive-train model (:mod:`vproto.studies.study`)."""
    from vproto.errors import OptionError

    if args.list_objectives:
        from vproto.studies.study import OBJECTIVES

        for o in OBJECTIVES.values():
            name = o.base + (f".{o.args}" if o.args else "")
            print(f"{name:<36} [{o.unit}]  {o.doc}")
        return 0
    if args.model is None:
        raise OptionError("MODEL", "a model file or shipped example to study (or --list-objectives)", None)
    design, n = args.design[0], None
    if len(args.design) > 2:
        raise OptionError("--design", "full, taguchi, lhs N or random N", " ".join(args.design))
    if len(args.design) == 2:
        try:
            n = int(args.design[1])
        except ValueError:
            raise OptionError("--design", f"{design} N with N a whole number of cases", " ".join(args.design)) \
                from None
    elif design in ("lhs", "random"):
        raise OptionError("--design", f"{design} N: the number of cases, e.g. --design {design} 200", design)
    _check_executor(args)
    from vproto.io import output_folder
    from vproto.studies.doe import SCHEDULER_TIMEOUT, connect_scheduler
    from vproto.studies.study import format_table, plan_study, run_plan

    objectives = args.objective or ["first_mode_hz"]
    plan = plan_study(_model_path(args.model), args.vary or [], design=design, cases=n,
                      objectives=objectives, seed=args.seed, maximize=args.maximize,
                      rpm=args.rpm, fixed=args.set or [], analysis=_analysis(args))
    out = output_folder(args.out, "--out")
    client = connect_scheduler(args.scheduler, timeout=SCHEDULER_TIMEOUT, option="--scheduler") \
        if args.scheduler else None
    try:
        result = run_plan(plan, out, executor=args.executor, workers=args.workers, client=client,
                          progress=not args.quiet)
    finally:
        if client is not None:
            client.close()
    if args.json:
        _print_json(result.to_dict())
        return 0
    ok, bad = len(result.ok_cases), len(result.failed_cases)
    print(f"{result.model}: {result.design} design, {len(result.cases)} cases ({ok} ok, {bad} failed), "
          f"objectives {', '.join(result.objective_names)}")
    print(format_table(result))
    best = result.best
    sense = "largest" if result.maximize else "smallest"
    if best is not None and result.analysis:
        a = result.analysis
        print(f"best (largest grey relational grade of {', '.join(a['objectives'])}): case {best['id']}: "
              + _values_text(best["values"]) + f" -> grade {a['grades'][a['best']]:.4f}"
              + ("; best levels by main effects: " + _values_text(a["best_levels"]) if a["best_levels"] else ""))
    elif best is not None:
        first = result.objective_names[0]
        print(f"best ({sense} {first}): case {best['id']}: " + _values_text(best["values"])
              + f" -> {first} = {best['results'][first]:.6g}")
    for td in result.reference.get("tuned_dampers", []):
        print(f"Den Hartog optimum of tuned damper '{td['damper']}' (mass ratio mu = {td['mass_ratio']:.4f} on the "
              f"{td['first_mode_hz']:.1f} Hz mode): tuning ratio 1/(1+mu) = {td['den_hartog_tuning_ratio']:.4f}, "
              f"damping ratio {td['den_hartog_damping_ratio']:.4f} (dynamic magnifier ~ "
              f"{td['equivalent_dynamic_magnifier']:.2f})")
    written = [n for n in ("results.csv", "results.json", "main_effects.png", "response_surface.png",
                           "grey_relational.png")
               if (out / n).exists()]
    print(f"results in {out.resolve()} ({', '.join(written)}, cases/*.json, manifest.json)")
    return 0


def _cmd_simulate(args: argparse.Namespace) -> int:
    from vproto.model.files import load_machine

    machine = load_machine(_model_path(args.model))
    if machine.air_engine is not None:  # an air engine's runs: held at --rpm as on a dynamometer
        return _simulate_air_engine(machine, args)
    from vproto.lumped.order_analysis import order_analysis, settling_cycles
    from vproto.sim.runtime import SimConfig, simulate

    rerun = _output_file(args.rerun, "--rerun", args.overwrite)
    from vproto.io import output_folder

    nc = _netcdf_file(args.out, "--out", args.overwrite) if args.out and args.out.strip().lower().endswith(".nc") else None
    folder = output_folder(args.out, "--out") if args.out and nc is None else None
    machine = _prepared(machine, args)
    kw = {"rpm": args.rpm, "cycles": args.cycles, "duration": args.duration, "misfire": tuple(args.misfire or ()),
          "progress": not args.quiet}
    if args.dt is not None:
        kw["timestep"] = args.dt
    if args.integrator is not None:
        kw["integrator"] = args.integrator
    if args.formulation is not None:
        kw["formulation"] = args.formulation
    if args.rpm_end is not None or args.ramp_time is not None:
        kw.update(rpm_end=args.rpm_end, ramp_time=args.ramp_time)
    config = SimConfig(**kw)
    from vproto.sim.callbacks import load_callback

    callbacks = [load_callback(spec) for spec in args.callback or ()]
    shot = None
    if args.steady:
        from vproto.sim.steady import periodic_start

        if not args.quiet:
            print("vproto: shooting for the periodic state (one simulated cycle per Newton iteration)...",
                  file=sys.stderr, flush=True)
        shot = periodic_start(machine, config, callbacks=callbacks)
        if not shot.converged:
            from vproto.errors import SimulationError

            raise SimulationError(f"{machine.name}: {shot.describe()}; simulate without --steady and analyse a "
                                  "long run")
    result = simulate(machine, config, callbacks=callbacks, initial=shot.state if shot is not None else None)
    out = {"rpm": args.rpm}
    orders = None
    warnings_ = []
    if shot is not None:  # started on the periodic orbit: every simulated cycle is steady
        orders = order_analysis(result, machine, discard=0, orders=_orders(args.orders))
        out.update(orders.to_dict())
        out["steady"] = {"method": "shooting", "iterations": shot.iterations, "cycles_simulated": shot.cycles_simulated,
                         "residual": shot.residuals[-1], "tolerance": shot.tolerance}
        warnings_ = list(orders.warnings)
        out["warnings"] = warnings_
    elif config.rpm_end is None:  # the settling the slowest transient needs (a short run: its last cycle, warned)
        orders = order_analysis(result, machine, orders=_orders(args.orders))
        out.update(orders.to_dict())
        warnings_ = list(orders.warnings)
        out["warnings"] = warnings_
    meta = result.meta
    out["simulation"] = {k: meta[k] for k in ("timestep", "integrator", "formulation", "steps", "wall_time_s",
                                              "cpu_time_s", "real_time_factor", "real_time_factor_cpu")}
    out["health"] = result.health()
    if folder is not None:
        from vproto.io import ReportManifest, file_sha256, json_text, model_inputs, write_text_atomic
        from vproto.output.figures import save_figure

        sources = sorted({spec.rpartition(":")[0] for spec in args.callback or ()})
        manifest = ReportManifest(folder, command="vproto simulate", inputs={
            "models": [model_inputs(machine, _model_path(args.model))],
            "callbacks": {src: file_sha256(src) for src in sources}}).start()
        result.save(folder / "simulation.npz")
        save_figure(result.plot(), folder / "time_history.png")
        if orders is not None:
            write_text_atomic(folder / "orders.json", json_text(out, indent=2) + "\n")
        manifest.finish()
    if nc is not None:
        result.to_netcdf(nc, orders=orders)
    if args.rerun:
        from vproto.mujoco.build import build_spec
        from vproto.output.recording import record_simulation

        build = build_spec(machine, timestep=meta["timestep"], integrator=meta["integrator"], driver=True,
                           formulation=meta["formulation"])
        record_simulation(result, build, rerun)
    if args.json:
        for w in warnings_:
            print("vproto: warning: " + w, file=sys.stderr)
        _print_json(out)
        return 0
    print(f"{machine.name}: simulated {meta['steps'] * meta['timestep']:.3f} s of machine time ({meta['steps']} "
          f"steps of {meta['timestep']:.3g} s, {meta['integrator']}) in {meta['wall_time_s']:.2f} s of wall time "
          f"(real-time factor {meta['real_time_factor']:.2f}; kernel compile not included)")
    if shot is not None:
        print(f"steady state: {shot.describe()}; analysed all {_n(orders.cycles, 'cycle')} of the run; mean speed "
              f"{orders.rpm:.1f} rev/min")
    if orders is not None and shot is None:
        used, gone, need = orders.cycles, orders.discarded_cycles, settling_cycles(machine, args.rpm)
        print(f"steady state: analysed {_n(used, 'cycle')} of the {used + gone} simulated, the first {gone} "
              f"discarded as start-up (the slowest transient needs {_n(need, 'cycle')} to decay to 1 %); mean "
              f"speed {orders.rpm:.1f} rev/min")
        if args.cycles is not None and gone:
            want = max(1, int(args.cycles))
            print(f"  (--cycles counts the simulated cycles, start-up included: --cycles {need + want} analyses "
                  f"{_n(want, 'cycle')})")
    if orders is not None:
        nose = machine.nose
        top = sorted(range(len(orders.orders)), key=lambda k: -abs(orders.response[k, 0]))[:8]
        print(f"{nose} amplitude [deg] by order: " + ", ".join(
            f"{orders.orders[k]:g}: {orders.amplitude_deg(nose, orders.orders[k]):.4f}" for k in sorted(top)))
    for w in warnings_:
        print("vproto: warning: " + w, file=sys.stderr)
    if args.out:
        print(f"results in {Path(args.out).resolve()}")
    if args.rerun:
        print(f"rerun recording: {Path(args.rerun).resolve()}")
    return 0


def _n(k: int, word: str) -> str:
    """``"1 cycle"``, ``"4 cycles"``."""
    return f"{k} {word}" + ("" if k == 1 else "s")


def _simulate_air_engine(machine, args: argparse.Namespace) -> int:
    """The air engine held at ``--rpm`` as on a dynamometer (:mod:`vproto.sim.dyno`)."""
    from vproto.model.air_engine_machine import air_engine_of
    from vproto.sim.dyno import held_run
    from vproto.errors import OptionError
    from vproto.io import json_text, output_folder, write_text_atomic

    for option, value in (("--rpm-end", args.rpm_end), ("--ramp-time", args.ramp_time), ("--misfire", args.misfire),
                          ("--dt", args.dt), ("--integrator", args.integrator), ("--callback", args.callback),
                          ("--rerun", args.rerun), ("--formulation", args.formulation), ("--orders", args.orders)):
        if value is not None:
            raise OptionError(option, "no such option for an air-engine model (its run is held at --rpm; "
                              "[air_engine_runs] timestep of the model file sets the step)", value)
    if args.out and args.out.strip().lower().endswith(".nc"):
        raise OptionError("--out", "a folder for an air-engine model (its held run has no netCDF form; "
                          "simulation.npz and held.json are written there)", args.out)
    folder = output_folder(args.out, "--out") if args.out else None
    engine = air_engine_of(machine)
    block, result = held_run(engine, args.rpm, cycles=args.cycles, duration=args.duration, progress=not args.quiet)
    if folder is not None:
        result.save(folder / "simulation.npz")
        write_text_atomic(folder / "held.json", json_text(block, indent=2) + "\n")
    if args.json:
        _print_json(block)
        return 0
    print(f"{engine.name}: held at {block['mean_rpm']:.2f} rev/min (set {args.rpm:g}) for {block['cycles']} "
          f"revolutions after {block['discarded_cycles']}: indicated torque {block['indicated_torque_nm']:.4g} N m, "
          f"output torque {block['output_torque_nm']:.4g} N m, output power {block['output_power_w']:.4g} W, "
          f"efficiency {100 * block['efficiency']:.1f} %, peak pressure {block['peak_pressure_mpa']:.3f} MPa")
    if folder is not None:
        print(f"results in {folder.resolve()}")
    return 0


def _cmd_export(args: argparse.Namespace) -> int:
    import vproto
    from vproto.io import output_folder

    from vproto.mujoco.build import export_mjcf

    model = vproto.load(args.model)  # any machine kind (an air engine: its machine of element kinds)
    out = output_folder(args.out, "--out")
    folder = export_mjcf(model, out)
    print(f"MJCF written to {Path(folder).resolve()}")
    return 0


def _cmd_upgrade(args: argparse.Namespace) -> int:
    from vproto.io import write_text_atomic
    from vproto.model.air_engine_legacy import upgrade

    old = Path(args.model)
    out = _output_file(args.out or str(old.with_name(old.stem + ".machine.toml")), "--out", args.overwrite)
    text = upgrade(old)  # read and checked before anything is written
    out.parent.mkdir(parents=True, exist_ok=True)
    write_text_atomic(out, text)
    print(f"{old} in the machine layout written to {out.resolve()} (`vproto run {out}` runs it)")
    return 0


def _cmd_export_fmu(args: argparse.Namespace) -> int:
    from vproto.output.fmu import export_fmu

    path = export_fmu(args.model, args.out, inputs=args.input, parameters=args.parameter, rpm=args.rpm,
                      duration=args.duration)
    print(f"FMU written to {Path(path).resolve()}")
    return 0


def _version_text() -> str:
    """``vproto X (mujoco Y, numpy Z, python W)``: what a bug report needs, without importing MuJoCo."""
    import platform
    from importlib.metadata import PackageNotFoundError, version

    from vproto.version import __version__

    def of(name: str) -> str:
        try:
            return version(name)
        except PackageNotFoundError:
            return "not installed"

    return (f"vproto {__version__} (mujoco {of('mujoco')}, numpy {of('numpy')}, numba {of('numba')}, "
            f"python {platform.python_version()})")


def build_parser() -> argparse.ArgumentParser:
    """The command line's parser (what ``vproto --help`` prints)."""
    p = argparse.ArgumentParser(prog="vproto", description="Torsional virtual prototypes of drive trains.")
    p.add_argument("--version", action="version", version=_version_text())
    sub = p.add_subparsers(dest="command", required=True)

    m = sub.add_parser("modes", help="natural frequencies, damping ratios and mode shapes")
    m.add_argument("model", help=_MODEL_HELP)
    m.add_argument("--engine", choices=("lumped", "mujoco"), default="lumped",
                   help="lumped: the analytic twin (default); mujoco: the linearised MuJoCo model (a progress "
                        "bar on stderr on large trains)")
    m.add_argument("--json", action="store_true", help="print JSON to stdout")
    m.add_argument("--rpm", type=float, help="air engine: speed for the crank's damping (default "
                   "[air_engine_runs] validation_speed); a train with speed-dependent elements (pendulum absorbers): the speed "
                   "they are linearised about (default the top of [analysis] sweep_rpm)")
    m.add_argument("--crank-angle", type=float, help="air engine: crank angle of the operating point [deg from "
                   "TDC] (default: both valves seated)")
    m.add_argument("--quiet", action="store_true", help="no progress output on stderr")
    m.set_defaults(func=_cmd_modes)

    s = sub.add_parser("sweep", help="order-response speed sweep (frequency domain)")
    s.add_argument("model", help=_MODEL_HELP)
    s.add_argument("--rpm", help="START:STOP:STEP in rev/min, STOP included (default: the model's [analysis] "
                                 "sweep_rpm)")
    s.add_argument("--orders", nargs="+", help="orders to analyse (default: every excited order)")
    s.add_argument("--misfire", metavar="CYLINDER", help="that cylinder misfiring (its motored_pressure or "
                                                           "misfire_harmonics), the others firing")
    s.add_argument("--json", action="store_true",
                   help="print every order, node and shaft as JSON to stdout (docs/reference/commands.md: JSON contracts) instead "
                        "of the table")
    s.add_argument("--csv", metavar="FILE", help="also write all results as long-format CSV to this file")
    s.add_argument("--out", metavar="FILE.nc",
                   help="also write all results as netCDF (dimensions rpm, order, node, shaft; units in the "
                        "attributes); needs pip install \"vproto[data]\"")
    s.add_argument("--overwrite", action="store_true", help="replace an existing --csv or --out file")
    s.set_defaults(func=_cmd_sweep)

    r = sub.add_parser("run", help="the main job: modes, sweep, plots and summary.json")
    r.add_argument("models", nargs="*", help="model files (default: the shipped I4, with and without damper)")
    r.add_argument("--out", default="vproto-report", help="report folder (default: ./vproto-report)")
    r.add_argument("--quiet", action="store_true", help="no progress output")
    r.add_argument("--workers", type=int, help="air engine: local worker processes for the studies")
    r.add_argument("--no-doe", action="store_true", help="air engine: skip the valve-timing study")
    r.set_defaults(func=_cmd_run)

    d = sub.add_parser("doe", help="air engine: valve-timing study, a preset of `vproto study` (the [air_engine_runs] "
                       "timing levels on an orthogonal array, --analysis grey_relational)")
    d.add_argument("model", help="air-engine model file (.toml) or shipped example name (air_engine)")
    d.add_argument("--out", default="vproto-doe", help="results folder; finished cases are kept and reused")
    d.add_argument("--executor", choices=("local", "serial", "dask"), default="local",
                   help="local processes (default), this process, or a Dask cluster")
    d.add_argument("--workers", type=int, help="worker processes (local, or a Dask LocalCluster)")
    d.add_argument("--scheduler", help="dask: address of a running scheduler (default: a LocalCluster)")
    d.add_argument("--quiet", action="store_true", help="no progress bar")
    d.set_defaults(func=_cmd_doe)

    st = sub.add_parser("study", help="parameter study on any model: vary model-file values, evaluate objectives")
    st.add_argument("model", nargs="?", help="model file (.toml) or shipped example name")
    st.add_argument("--vary", nargs="+", action="extend", metavar="FIELD=LEVELS",
                    help="a model-file value and its levels: table.element.field (or table.field) = a,b,c or "
                         "START:STOP:N, numbers SI or with units, e.g. shaft.K2.stiffness=1e6,2e6")
    st.add_argument("--design", nargs="+", default=["full"], metavar="full|taguchi|lhs|random [N]",
                    help="full factorial (default), Taguchi orthogonal array, Latin hypercube of N cases or N "
                         "random cases")
    st.add_argument("--objective", nargs="+", action="extend", metavar="NAME",
                    help="named results of each case (default first_mode_hz); the best case is by the first; "
                         "see --list-objectives")
    st.add_argument("--maximize", action="store_true", help="the best case has the largest first objective (and "
                    "larger is better for every objective of --analysis)")
    st.add_argument("--set", nargs="+", action="extend", metavar="FIELD=VALUE",
                    help="a model-file value set in every case (as --vary, with one value)")
    st.add_argument("--analysis", choices=("grey_relational",),
                    help="an analysis step on the finished cases: grey_relational ranks the cases by the grey "
                         "relational grade of the objectives (Deng; with --reference the variant of Xu et al. "
                         "2014) and gives the main effects of the grade (grey_relational.png)")
    st.add_argument("--grade", nargs="+", metavar="OBJECTIVE", help="--analysis: the objectives graded (default "
                    "all)")
    st.add_argument("--weights", nargs="+", type=float, metavar="W", help="--analysis: a weight per graded "
                    "objective (default equal)")
    st.add_argument("--reference", nargs="+", metavar="VALUE|best", help="--analysis: the expected value of each "
                    "graded objective (its unit), or best (the best case's): deviations |1 - D/D*|")
    st.add_argument("--projection", action="store_true", help="--analysis: the grade as the projection on the "
                    "weight vector (Xu et al. 2014)")
    st.add_argument("--list-objectives", action="store_true", help="print the objectives and exit")
    st.add_argument("--rpm", help="sweep speeds START:STOP:STEP [rev/min] of the sweep objectives "
                    "(default [analysis] sweep_rpm)")
    st.add_argument("--seed", type=int, default=0, help="seed of the lhs and random designs (default 0)")
    st.add_argument("--executor", choices=("serial", "local", "dask"), default="serial",
                    help="this process (default), local processes, or a Dask cluster")
    st.add_argument("--workers", type=int, help="worker processes (local, or a Dask LocalCluster)")
    st.add_argument("--scheduler", help="dask: address of a running scheduler (default: a LocalCluster)")
    st.add_argument("--out", default="vproto-study", help="results folder; finished cases are kept and reused")
    st.add_argument("--json", action="store_true", help="print the cases and the best case as JSON")
    st.add_argument("--quiet", action="store_true", help="no progress bar")
    st.set_defaults(func=_cmd_study)

    t = sub.add_parser("simulate", help="time-domain run of the MuJoCo model with its controllers")
    t.add_argument("model", help=_MODEL_HELP)
    t.add_argument("--rpm", type=float, required=True,
                   help="mean speed [rev/min]: held by the cycle-mean speed hold, or by the model's [governor] "
                        "if it has one (a ramp, --rpm-end, follows the driver with a soft default governor)")
    g = t.add_mutually_exclusive_group(required=True)
    g.add_argument("--cycles", type=float, help="working cycles to simulate; the first ones are discarded as "
                   "start-up (as many as the slowest transient needs to decay to 1 %%), the rest analysed")
    g.add_argument("--duration", type=float, help="simulated time [s]")
    t.add_argument("--rpm-end", type=float, help="ramp the driver to this speed [rev/min] ...")
    t.add_argument("--ramp-time", type=float, help="... over this time [s]")
    t.add_argument("--misfire", nargs="+", help="cylinders that misfire (their motored pressure trace)")
    t.add_argument("--orders", nargs="+", help="orders to analyse (default: every order of the cycle up to "
                   "[analysis] max_order and every excited order)")
    t.add_argument("--steady", action="store_true",
                   help="start on the periodic steady state, found by shooting (Newton on the one-cycle map, a "
                        "simulated cycle per iteration; needs a [governor]), and analyse every simulated cycle: "
                        "--cycles 10 gives what a long run gives after its start-up")
    t.add_argument("--dt", type=float, help="largest time step [s] (default 8e-5 with RK4)")
    t.add_argument("--integrator", choices=("RK4", "implicitfast", "Euler", "implicit"),
                   help="MuJoCo's integrator (default RK4; docs/guides/time-domain.md)")
    t.add_argument("--formulation", choices=("auto", "relative", "absolute"),
                   help="MuJoCo coordinates: absolute node angles with shafts as tendons (O(n) per step), or "
                        "nested twist hinges; default auto: absolute with RK4, relative with the Euler-type "
                        "integrators (docs/guides/time-domain.md)")
    t.add_argument("--callback", action="append", metavar="FILE.py:NAME",
                   help="a torque callback f(t, angle, speed) -> {node: torque} (or numba f(t, angle, speed, "
                        "torque)) from a Python file, called at every evaluation of the dynamics; repeatable")
    t.add_argument("--rerun", help="write a rerun recording (.rrd) of the run")
    t.add_argument("--out", metavar="DIR|FILE.nc",
                   help="folder for simulation.npz, time_history.png and orders.json; or a FILE.nc: the signals "
                        "and the steady-state orders as netCDF (needs pip install \"vproto[data]\")")
    t.add_argument("--json", action="store_true", help="print the steady-state order amplitudes as JSON")
    t.add_argument("--overwrite", action="store_true", help="replace an existing --rerun or --out FILE.nc")
    t.add_argument("--quiet", action="store_true", help="no progress bar nor kernel-compile note on stderr")
    t.set_defaults(func=_cmd_simulate)

    e = sub.add_parser("export-mjcf", help="write the MuJoCo model as a standalone MJCF folder")
    e.add_argument("model", help=_MODEL_HELP)
    e.add_argument("--out", required=True, metavar="DIR",
                   help="folder to write (created if missing): <name>.xml, scene.xml, README.md and assets/ (meshes)")
    e.set_defaults(func=_cmd_export)
    f = sub.add_parser("export-fmu", help="write an FMI 2.0 co-simulation FMU of the MuJoCo model (pythonfmu; "
                       "pip install \"vproto[fmu]\")")
    f.add_argument("model", help=_MODEL_HELP)
    f.add_argument("--out", required=True, metavar="FILE.fmu", help="the FMU file to write")
    f.add_argument("--input", nargs="+", default=[], metavar="NODE",
                   help="nodes that take an input torque torque.<node> [N m] (default none)")
    f.add_argument("--parameter", nargs="+", default=[], metavar="FIELD",
                   help="model-file fields that become the FMU's parameters, named as vproto study names them "
                        "(shaft.K1.stiffness), in SI; the run's speed rpm is always one")
    f.add_argument("--rpm", type=float, default=None,
                   help="the run's speed [rev/min] (a parameter; default the middle of [analysis] sweep_rpm)")
    f.add_argument("--duration", type=float, default=None,
                   help="the default experiment's stop time [s] (default 20 working cycles at --rpm)")
    f.set_defaults(func=_cmd_export_fmu)
    u = sub.add_parser("upgrade", help="rewrite an air-engine model file of the old layout ([air_engine], "
                       "[geometry], [valve.*] tables) as a machine file of element kinds")
    u.add_argument("model", help="the model file in the old layout (.toml)")
    u.add_argument("--out", metavar="FILE", help="the file to write (default MODEL.machine.toml beside it)")
    u.add_argument("--overwrite", action="store_true", help="replace --out if it exists")
    u.set_defaults(func=_cmd_upgrade)
    for each in (m, s, r, t):  # the commands that read crank-train models and say what is implausible
        each.add_argument("--strict", action="store_true",
                          help="implausible values (a coupling below 1 N*m/rad, a mode damped above 100 %%, ...: "
                               "likely unit slips, warned of) are errors")
    return p


def single_threaded_blas() -> None:
    """One BLAS thread for a fresh ``vproto`` process, unless the user chose a number.

    vproto's dense algebra is small (matrices of a few hundred rows at most); OpenBLAS's worker threads
    gain nothing on it and spin on the other cores after every call (0.4 s of CPU in a 2 s I4 run,
    measured with ``benchmarks/startup.py``), and in the local and Dask executors' worker processes
    they would oversubscribe the cores.  Only effective before numpy is imported, so a program that
    calls ``main()`` after importing numpy keeps its own setting.
    """
    if "numpy" in sys.modules or any(v in os.environ for v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS")):
        return
    os.environ["OPENBLAS_NUM_THREADS"] = "1"


_NEGATIVE = re.compile(r"-(\d|\.\d)")  # "-1e-5", "-100:200:10": a value, not an option


def _negative_values(argv: Sequence[str]) -> list[str]:
    """``--dt -1e-5`` as ``--dt=-1e-5``: argparse takes a token that starts with ``-`` and is not a plain
    decimal for an option, so a negative value in exponent or range form would be "expected one argument"
    rather than the value's own range check."""
    out: list[str] = []
    for tok in argv:
        if out and out[-1].startswith("--") and "=" not in out[-1] and _NEGATIVE.match(tok):
            out[-1] = f"{out[-1]}={tok}"
        else:
            out.append(tok)
    return out


def _warning_text(message, category) -> str:
    """A warning's message on one line (its category where it is not ours)."""
    text = " ".join(str(message).split())
    text = text[len("vproto: "):] if text.startswith("vproto: ") else text
    return ("" if category is UserWarning else f"{category.__name__}: ") + text


def _error_line(exc: BaseException, held: list[str]) -> str:
    """The one line of an error, with the warnings held back before it summed up in it."""
    if not held:
        return f"vproto: error: {exc}"
    return (f"vproto: error: {exc} ({len(held)} warning{'s' if len(held) > 1 else ''} before it, the first: "
            f"{held[0]})")


def parse_args(argv: Sequence[str]) -> argparse.Namespace:
    """``argv`` (without the program's name) as the command line reads it; a usage error exits with status 2."""
    return build_parser().parse_args(_negative_values(list(argv)))


def main(argv: Sequence[str] | None = None) -> int:
    """The ``vproto`` command.  Warnings (Python's and the plausibility checks') are held back until the
    command ends: printed one line each after a success (a repeated one once, with its count), summed up in
    the one line of an error."""
    single_threaded_blas()
    args = parse_args(sys.argv[1:] if argv is None else argv)
    import warnings

    held: list[str] = []
    args.held_warnings = held
    try:
        with warnings.catch_warnings():
            warnings.showwarning = lambda message, category, *_, **__: held.append(_warning_text(message, category))
            code = int(args.func(args))
        for w, n in {w: held.count(w) for w in held}.items():  # each once, in the order first given
            print(f"vproto: warning: {w}" + (f" ({n} times)" if n > 1 else ""), file=sys.stderr)
        return code
    except VprotoError as exc:
        print(_error_line(exc, held), file=sys.stderr)
        return 2
    except BrokenPipeError:  # `vproto ... --json | head`: the reader left; no traceback
        try:
            sys.stdout = open(os.devnull, "w")
        except OSError:
            pass
        return 0
    except OSError as exc:  # a file the user named cannot be read or written
        name = f" {exc.filename}" if exc.filename else ""
        print(_error_line(f"cannot access{name}: {exc.strerror or exc}", held), file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("vproto: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
