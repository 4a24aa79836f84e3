"""The ``vproto run`` report of an air engine: runs, studies, plots, ``summary.json``, ``report.md``, ``.rrd``.

Folder layout::

    summary.json        mean_torque_nm, mean_speed_rpm, ideal_power_w, efficiency, mean_gas_temperature_k
                        (steady running after the start-up), and one block per study
    report.md           the tables, next to the source's numbers
    startup.png pv.png ptheta.png startup.npz startup.rrd
    flywheel.png timing.png impact.png rise.png
    timing.json         the valve-timing study against the source's optimum
    timing/             the valve-timing study (a `vproto study`: results.csv, results.json,
                        main_effects.png, grey_relational.png, cases/<id>.json, manifest.json)
    cases/<study>/<case id>.json   one record per finished case of the other studies (resumable)
    manifest.json       written first with "complete": false, last with "complete": true, the model file's
                        hash and every file of the run (vproto.io.ReportManifest)

Before anything runs, every case of every study is built and checked
(:func:`vproto.studies.air_engine.check_studies`): a bad level of ``[air_engine_runs]`` is
refused in milliseconds, not after the cases before it ran.  No file name
comes from the model's name.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

from vproto.output.air_engine_plots import study_figure, study_rows
from vproto.output.figures import save_figure
from vproto.output.mechanism import mechanism_block
from vproto.model.air_engine import AirEngine
from vproto.studies.air_engine import FACTOR_UNITS, SOURCE
from vproto.units import RPM_PER_RAD_S

__all__ = ["air_engine_report", "timing_report"]


def _say(progress: bool):
    def say(msg: str) -> None:
        if progress:
            print(msg, file=sys.stderr, flush=True)
    return say


def _inputs(engine: AirEngine) -> dict:
    """What the report was made from: the model file's and the whole description's SHA-256."""
    import hashlib
    from dataclasses import asdict

    from vproto.studies.air_engine import flatten
    from vproto.io import file_sha256

    desc = json.dumps({"engine": flatten(engine), "studies": asdict(engine.studies)}, sort_keys=True, default=float)
    src = Path(engine.source) if engine.source else None
    return {"model": engine.name, "file": engine.source,
            "sha256": file_sha256(src) if src is not None and src.is_file() else None,
            "description_sha256": hashlib.sha256(desc.encode()).hexdigest()}


def _records(cases, folder: Path) -> list[Path]:
    """The record files of these cases (as :func:`vproto.studies.doe.run_cases` names them)."""
    from vproto.studies.doe import case_id

    return [folder / f"{case_id(c)}.json" for c in cases]


def air_engine_report(engine: AirEngine, out: Path, *, progress: bool = True, executor: str = "local",
                      workers: int | None = None, timing: bool = True, client: Any = None) -> dict:
    """Run everything for ``engine`` into ``out``; returns the summary written to ``out/summary.json``.

    Every case of the studies is checked first (:func:`~vproto.studies.air_engine.check_studies`);
    ``out/manifest.json`` marks the folder complete only once everything is written.
    """
    from vproto.output.air_engine_recording import record_simulation
    from vproto.sim.air_engine import simulate
    from vproto.studies.air_engine import (
        adjust_load,
        check_studies,
        flywheel_cases,
        flywheel_study,
        preload_cases,
        preload_study,
        rise_cases,
        rise_study,
    )
    from vproto.io import ReportManifest, output_folder, write_text_atomic

    check_studies(engine, timing=timing)
    out = output_folder(out, option="out")
    manifest = ReportManifest(out, command="vproto run", inputs=_inputs(engine)).start()
    say = _say(progress)
    st = engine.studies
    kw = {"executor": executor, "workers": workers, "progress": progress, "client": client}
    rpm_t = st.validation_speed * RPM_PER_RAD_S
    say(f"{engine.name}: validation point — load adjusted to {rpm_t:.0f} rev/min at "
        f"{st.validation_pressure / 1e6:.3g} MPa")
    adj = adjust_load(engine, st.validation_speed, pressure=st.validation_pressure)
    eng = adj.engine.replace(**{"start.speed": engine.start.speed, "start.torque": engine.start.torque})
    say(f"{engine.name}: start-up from rest with {eng.start.torque:g} N m for {eng.start.duration:g} s, "
        f"{eng.settings.duration:g} s simulated")
    r = simulate(eng, progress=progress)
    s = r.steady()
    r.save(out / "startup.npz")
    save_figure(r.plot("overview"), out / "startup.png")
    save_figure(r.plot("pv"), out / "pv.png")
    save_figure(r.plot("ptheta"), out / "ptheta.png")
    record_simulation(r, out / "startup.rrd")
    summary: dict[str, Any] = {"model": engine.name, "source_file": engine.source, **r.summary(),
                               **mechanism_block(engine, out)}
    summary["validation"] = {
        "supply_pressure_mpa": st.validation_pressure / 1e6, "target_speed_rpm": rpm_t,
        "load_linear_nm_s_per_rad": adj.engine.load.linear, "iterations": adj.iterations,
        "mean_speed_rpm": s.mean_speed_rpm, "mean_torque_nm": s.mean_torque, "load_torque_nm": s.load_torque,
        "source": {k: v for k, v in SOURCE.items() if k.startswith("validation")},
    }
    say(f"{engine.name}: flywheel study, {len(st.flywheel_inertias)} start-ups")
    fw = flywheel_study(eng, out / "cases" / "flywheel", **kw)
    save_figure(study_figure(fw), out / "flywheel.png")
    fit = {k: fw.analysis[k] for k in ("exponent", "log_a", "r2")}
    summary["flywheel"] = {"rows": [{k: v for k, v in row.items() if not k.startswith("cycle_")}
                                    for row in study_rows(fw)], "fluctuation_fit": fit}
    say(f"{engine.name}: spring preload study (rise/return 15 deg, 1 MPa)")
    pre = preload_study(engine, out / "cases" / "preload", **kw)
    save_figure(study_figure(pre), out / "impact.png")
    say(f"{engine.name}: rise-angle study")
    rise = rise_study(engine, out / "cases" / "rise", **kw)
    save_figure(study_figure(rise), out / "rise.png")
    summary["preload"] = study_rows(pre)
    summary["rise"] = study_rows(rise)
    manifest.use(_records(flywheel_cases(eng), out / "cases" / "flywheel")
                 + _records(preload_cases(engine), out / "cases" / "preload")
                 + _records(rise_cases(engine), out / "cases" / "rise"))
    if timing:
        summary["timing"] = _timing_block(engine, out, manifest, **kw)
    write_text_atomic(out / "summary.json", json.dumps(summary, indent=2, default=float) + "\n")
    write_text_atomic(out / "report.md", _markdown(engine, summary))
    manifest.finish()
    return summary


def timing_report(engine: AirEngine, out: Path, *, executor: str = "local", workers: int | None = None,
                  client: Any = None, progress: bool = True) -> dict:
    """The valve-timing study (orthogonal array + grey relational analysis) into ``out`` (``vproto doe``).

    Every case of the design is checked before the first runs; ``out/manifest.json`` as in
    :func:`air_engine_report`.
    """
    from vproto.studies.air_engine import check_studies
    from vproto.io import ReportManifest, output_folder

    check_studies(engine, timing=True, others=False)
    out = output_folder(out, option="out")
    manifest = ReportManifest(out, command="vproto doe", inputs=_inputs(engine)).start()
    block = _timing_block(engine, out, manifest, executor=executor, workers=workers, client=client,
                          progress=progress)
    manifest.finish()
    return block


def _timing_block(engine: AirEngine, out: Path, manifest, *, executor: str = "local", workers: int | None = None,
                  client: Any = None, progress: bool = True) -> dict:
    """The valve-timing study (:func:`vproto.studies.air_engine.timing_plan`, a ``vproto study`` preset)
    into ``out/timing/``, its source comparison into ``out/timing.json`` and ``out/timing.png``."""
    from vproto.output.study_plots import grey_relational_figure
    from vproto.studies.air_engine import TIMING_FACTORS, TIMING_OBJECTIVES, file_field, timing_study
    from vproto.io import write_text_atomic

    say = _say(progress)
    n = len(engine.studies.levels)
    say(f"{engine.name}: valve-timing study, orthogonal array over {n} factors")
    folder = Path(out) / "timing"
    t = timing_study(engine, folder, executor=executor, workers=workers, client=client, progress=progress)
    name_of = {file_field(v): k for k, v in TIMING_FACTORS.items()}  # file field -> the study's factor name
    display = {f: (name_of[f], *FACTOR_UNITS[name_of[f]]) for f in t.fields}
    save_figure(grey_relational_figure(t, display=display, title="valve timing study: main effects on the grey "
                                       "relational grade (one scale for all factors)"), Path(out) / "timing.png")
    a = t.analysis

    def conv(values: dict) -> dict:
        return {f"{name_of[f]}_{FACTOR_UNITS[name_of[f]][0].lower()}": round(v * FACTOR_UNITS[name_of[f]][1], 9)
                for f, v in values.items()}

    def indicators(case: dict) -> dict:
        return {k: case["results"][k] for k in (*TIMING_OBJECTIVES, "mean_speed_rpm")}

    cases = t.cases
    best = cases[a["best"]]
    block = {
        "array_runs": len(cases), "weights": list(engine.studies.weights),
        "expected_indicators": dict(zip(TIMING_OBJECTIVES, a["reference_used"])),
        "best_run": a["best"] + 1, "best_combination": conv(best["values"]),
        "best_indicators": indicators(best),
        "best_levels_main_effects": conv(a["best_levels"]),
        "main_effect_rank": {name_of[f]: r for f, r in a["rank"].items()},
        "source_optimum": SOURCE["timing_optimum"], "source_optimum_indicators": SOURCE["timing_optimum_indicators"],
        "runs": [{"run": i + 1, **conv(c["values"]), **indicators(c), "grade": g}
                 for i, (c, g) in enumerate(zip(cases, a["grades"]))],
        "study": str(folder.relative_to(out)),
    }
    # the source designs for 1 MPa: the best-graded run at the highest supply level of the array
    p = file_field(TIMING_FACTORS["supply_pressure"])
    p_top = max(c["values"][p] for c in cases)
    at_top = [i for i in a["ranking"] if cases[i]["values"][p] == p_top]
    if at_top:
        i = at_top[0]
        block["best_at_design_pressure"] = {"run": i + 1, **conv(cases[i]["values"]), **indicators(cases[i])}
    write_text_atomic(Path(out) / "timing.json", json.dumps(block, indent=2, default=float) + "\n")
    manifest.use(p for p in folder.rglob("*") if p.is_file())
    return block



def _fmt(v, d=3):
    return "–" if v is None else (f"{v:.{d}g}" if isinstance(v, float) else str(v))


def _markdown(engine: AirEngine, s: dict) -> str:
    L = [f"# {engine.name}: air-engine virtual prototype", ""]
    L += [f"Steady running after the start-up (supply {engine.studies.validation_pressure / 1e6:.3g} MPa, load "
          f"adjusted to {s['validation']['target_speed_rpm']:.0f} rev/min):", "",
          "| quantity | value |", "|---|---|"]
    for k in ("mean_speed_rpm", "mean_torque_nm", "load_torque_nm", "ideal_power_w", "efficiency",
              "mean_gas_temperature_k", "peak_pressure_mpa", "speed_fluctuation_rpm", "startup_time_s",
              "wall_s_per_cycle"):
        L.append(f"| {k} | {_fmt(s[k], 4)} |")
    v = s["validation"]
    L += ["", "## Validation point", "",
          f"Mean indicated torque {v['mean_torque_nm']:.3f} N m, mean load (output) torque {v['load_torque_nm']:.3f} N m "
          f"at {v['mean_speed_rpm']:.1f} rev/min; source: 2.11 N m (its basic model), about 2 N m measured, "
          "2.35 N m ideal average torque of its virtual prototype.", ""]
    f = s["flywheel"]
    L += ["## Flywheel", "", "| I [kg m²] | start-up time [s] | fluctuation [rev/min] | mean speed [rev/min] |",
          "|---|---|---|---|"]
    for row in f["rows"]:
        L.append(f"| {row['flywheel_inertia']:.2f} | {row['startup_time_s']:.2f} | {row['speed_fluctuation_rpm']:.2f} "
                 f"| {row['mean_speed_rpm']:.1f} |")
    L += ["", f"Fitted exponent of the fluctuation vs inertia: {f['fluctuation_fit']['exponent']:.3f} "
          f"(R² {f['fluctuation_fit']['r2']:.4f}); the source: inversely proportional (−1).", ""]
    if "timing" in s:
        t = s["timing"]
        L += ["## Valve timing (orthogonal array, grey relational analysis)", "",
              f"Best run {t['best_run']} of {t['array_runs']}: {t['best_combination']} → "
              f"{t['best_indicators']['ideal_power_w']:.0f} W, {100 * t['best_indicators']['efficiency']:.1f} %, "
              f"{t['best_indicators']['mean_gas_temperature_k']:.0f} K at {t['best_indicators']['mean_speed_rpm']:.0f} "
              "rev/min.", f"Best levels by main effects: {t['best_levels_main_effects']}.",
              "Source optimum: 1 MPa, intake advance 5°, intake duration 46°, exhaust duration 124° → 1.31 kW, "
              "51.1 %, 234 K.", ""]
        if "best_at_design_pressure" in t:
            b = t["best_at_design_pressure"]
            L += [f"Best run at the design pressure: run {b['run']}: " + ", ".join(
                f"{k} {v:.4g}" for k, v in b.items() if k.endswith(("_mpa", "_deg"))) +
                f" → {b['ideal_power_w']:.0f} W, {100 * b['efficiency']:.1f} %, {b['mean_gas_temperature_k']:.0f} K "
                f"at {b['mean_speed_rpm']:.0f} rev/min.", ""]
    L += ["## Spring preload (intake, rise/return 15°)", "", "| preload [N] | peak pushrod–rocker force [N] |",
          "|---|---|"]
    for row in s["preload"]:
        L.append(f"| {row['spring_preload_n']:.0f} | {row['peak_push_force_n']:.1f} |")
    L += ["", "## Rise angle", "", "| rise = return [deg] | efficiency [%] | power [W] | peak force [N] |",
          "|---|---|---|---|"]
    for row in s["rise"]:
        L.append(f"| {row['rise_deg']:.0f} | {100 * row['efficiency']:.2f} | {row['ideal_power_w']:.0f} | "
                 f"{row['peak_push_force_n']:.1f} |")
    return "\n".join(L) + "\n"
