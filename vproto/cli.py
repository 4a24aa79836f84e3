"""The ``vproto`` command line.

    vproto modes MODEL [--engine lumped|mujoco] [--json]
    vproto sweep MODEL --rpm START:STOP:STEP [--orders 2 4 6] [--json] [--csv FILE]
    vproto run [MODEL ...] [--out DIR]
    vproto export-mjcf MODEL --out DIR

MODEL is a model file or the name of a shipped example (``i4_crank``).
Errors in the input print one line naming the file, element and field and
exit with status 2.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Sequence

from vproto.errors import VprotoError

__all__ = ["main"]


def _model_path(text: str) -> Path:
    p = Path(text)
    if p.exists() or p.suffix == ".toml" or "/" in text:
        return p
    from vproto.assets import example_model

    try:
        return example_model(text)
    except FileNotFoundError:
        return p


def _load(text: str):
    from vproto.modelfile import load_machine

    return load_machine(_model_path(text))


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

    machine = _load(args.model)
    result = vproto.modes(machine, engine=args.engine)
    if args.json:
        print(json.dumps(result.to_dict(), indent=2))
        return 0
    print(f"{machine.name}: natural frequencies ({result.engine} engine), "
          f"{result.rigid_body_modes} rigid-body mode(s)")
    nodes = list(result.node_names)
    widths = [max(7, len(n)) for n in nodes]
    print(f"{'mode':>4} {'f [Hz]':>10} {'zeta [%]':>9}  " + " ".join(f"{n:>{w}}" for n, w in zip(nodes, widths)))
    for k, m in enumerate(result.modes, start=1):
        shape = " ".join(f"{m.shape[n]:>+{w}.3f}" for n, w in zip(nodes, widths))
        print(f"{k:>4} {m.frequency_hz:>10.2f} {100 * m.damping_ratio:>9.3f}  {shape}")
    return 0


def _cmd_sweep(args: argparse.Namespace) -> int:
    from vproto.sweep import order_key, parse_rpm_range, sweep

    machine = _load(args.model)
    rpm = parse_rpm_range(args.rpm)
    result = sweep(machine, rpm, orders=_orders(args.orders))
    if args.csv:
        result.to_csv(args.csv)
    if args.json:
        print(json.dumps(result.to_dict()))
        return 0
    print(f"{machine.name}: order response, {len(result.rpm)} speeds x {len(result.orders)} orders")
    print(f"nose '{result.nose}' amplitude [deg] (limit {result.nose_limit * 57.29577951308232:.3g} deg)")
    shown = list(result.orders)[:12]
    print(f"{'rpm':>7} " + " ".join(f"{order_key(o):>7}" for o in shown) + f" {'total':>8}")
    amp = result.amplitude_deg(result.nose)
    tot = result.total_deg[result.nose]
    for i, r in enumerate(result.rpm):
        print(f"{r:>7.0f} " + " ".join(f"{amp[i, k]:>7.4f}" for k in range(len(shown))) + f" {tot[i]:>8.4f}")
    if len(result.orders) > len(shown):
        print(f"({len(result.orders) - len(shown)} more orders: use --json or --csv for all)")
    over = result.nose_exceedances()
    if over:
        print("orders above the nose limit: " + ", ".join(
            f"{e['order']} (max {e['max_deg']:.3f} deg at {e['at_rpm']:.0f} rev/min)" for e in over))
    return 0


def _cmd_run(args: argparse.Namespace) -> int:
    from vproto.report import run_report

    models = [_model_path(m) for m in args.models] if args.models else None
    out = run_report(models, Path(args.out), progress=not args.quiet)
    print(f"report written to {out.resolve()}")
    print(f"  summary: {(out / 'summary.json').resolve()}")
    return 0


def _cmd_export(args: argparse.Namespace) -> int:
    from vproto.mujoco_build import export_mjcf

    machine = _load(args.model)
    folder = export_mjcf(machine, Path(args.out))
    print(f"MJCF written to {Path(folder).resolve()}")
    return 0


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="vproto", description="Torsional virtual prototypes of drive trains.")
    sub = p.add_subparsers(dest="command", required=True)

    m = sub.add_parser("modes", help="natural frequencies, damping ratios and mode shapes")
    m.add_argument("model", help="model file (.toml) or shipped example name")
    m.add_argument("--engine", choices=("lumped", "mujoco"), default="lumped")
    m.add_argument("--json", action="store_true", help="print JSON to stdout")
    m.set_defaults(func=_cmd_modes)

    s = sub.add_parser("sweep", help="order-response speed sweep (frequency domain)")
    s.add_argument("model")
    s.add_argument("--rpm", required=True, help="START:STOP:STEP in rev/min, STOP included")
    s.add_argument("--orders", nargs="+", help="orders to analyse (default: every excited order)")
    s.add_argument("--json", action="store_true")
    s.add_argument("--csv", help="also write all results as CSV to this file")
    s.set_defaults(func=_cmd_sweep)

    r = sub.add_parser("run", help="the main job: modes, sweep, plots and summary.json")
    r.add_argument("models", nargs="*", help="model files (default: the shipped I4, with and without damper)")
    r.add_argument("--out", default="vproto-report", help="report folder (default: ./vproto-report)")
    r.add_argument("--quiet", action="store_true", help="no progress output")
    r.set_defaults(func=_cmd_run)

    e = sub.add_parser("export-mjcf", help="write the MuJoCo model as a standalone MJCF folder")
    e.add_argument("model")
    e.add_argument("--out", required=True)
    e.set_defaults(func=_cmd_export)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        return int(args.func(args))
    except VprotoError as exc:
        print(f"vproto: error: {exc}", file=sys.stderr)
        return 2
    except FileNotFoundError as exc:
        print(f"vproto: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
