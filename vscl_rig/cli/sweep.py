"""``vscl-rig sweep SWEEP.yaml``: a design-space sweep on Dask (local cluster or a scheduler address)."""

from __future__ import annotations

import argparse
import json
import shutil
from pathlib import Path
from typing import Any

from vscl_rig.cli.common import print_json, progress
from vscl_rig.errors import InputError


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("sweep", help="design-space sweep (fibre paths, planform, patches ...) on Dask",
                       description="Vary plate-config fields as the sweep file says, compute modes / flutter / "
                                   "control per point on a Dask cluster, store one Parquet row per point.")
    p.add_argument("sweep", help="sweep file (YAML; e.g. config/sweeps/bkwd1_outer_ply.yaml)")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int, default=None, metavar="N",
                       help="local cluster of N single-threaded worker processes (default 1)")
    where.add_argument("--scheduler", default=None, metavar="ADDRESS",
                       help="run on an existing Dask scheduler, e.g. tcp://10.0.0.5:8786")
    p.add_argument("--out", default=None, metavar="DIR", help="results folder (default out/sweeps/<name>)")
    p.add_argument("--resume", action="store_true", help="complete a run in --out: compute only what is missing")
    p.add_argument("--max-points", type=int, default=None, metavar="N",
                   help="run only the first N points (a quick look; --resume completes the rest later)")
    p.add_argument("--plot", default=None, metavar="DIR",
                   help="write maps, the Pareto front and the sensitivity table to DIR")
    p.add_argument("--best", nargs="?", const="", default=None, metavar="FILE",
                   help="write the best design's plate YAML (default <out>/best.yaml), ready for vscl-rig build")
    p.add_argument("--json", action="store_true", help="print one JSON object (progress stays on stderr)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    # here, not at the top: the sweep imports the physics and Dask (+1.5 s on `vscl-rig --help`)
    from vscl_rig.sweep.report import best_point, sensitivity, sensitivity_markdown, write_report
    from vscl_rig.sweep.runner import run_sweep
    from vscl_rig.sweep.spec import load_sweep

    if args.workers is not None and args.workers < 1:
        raise InputError(f"--workers must be >= 1, got {args.workers}")
    if args.max_points is not None and args.max_points < 1:
        raise InputError(f"--max-points must be >= 1, got {args.max_points}")
    sweep = load_sweep(args.sweep)  # validated before any work: one line and exit 2 on a mistake
    out = Path(args.out) if args.out else Path("out") / "sweeps" / sweep.name
    say = lambda m: progress(m, args.json)  # noqa: E731
    summary = run_sweep(sweep, out, workers=args.workers, scheduler=args.scheduler, resume=args.resume,
                        max_points=args.max_points, quiet=False, say=say)
    meta = json.loads((out / "sweep.json").read_text())
    objectives = meta["spec"]["objectives"]
    best = best_point(summary.rows, objectives)
    result: dict[str, Any] = {
        "points": summary.points, "completed": summary.completed, "failed": summary.failed,
        "computed_now": summary.computed_now, "skipped": summary.skipped, "remaining": summary.remaining,
        "wall_s": summary.wall_s, "compute_wall_s": summary.compute_wall_s,
        "results_path": str(summary.results_path), "out": str(out),
        "best": None,
    }
    if best is not None:
        result["best"] = {"config_path": str(out / best["config_path"]), "index": best["index"],
                          **{o["name"]: best.get(o["name"]) for o in objectives},
                          "values": {p["path"]: best.get(p["path"]) for p in meta["parameters"]}}
    if args.best is not None:
        if best is None:
            raise InputError("--best: no computed point meets the constraints with a value of "
                             f"{objectives[0]['name']}")
        target = Path(args.best) if args.best else out / "best.yaml"
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(out / best["config_path"], target)
        result["best"]["written_to"] = str(target)
        say(f"best design ({objectives[0]['name']} = {best.get(objectives[0]['name'])}) written to {target}")
    if args.plot:
        result["plots"] = write_report(summary.rows, meta, Path(args.plot), sweep.plot_parameters())
        say(f"maps and tables written to {args.plot}")
    if args.json:
        print_json(result)
        return 0
    print(f"{sweep.name}: {summary.points} points, {summary.completed} completed, {summary.failed} failed, "
          f"{summary.remaining} remaining ({summary.computed_now} computed now, {summary.wall_s:.1f} s)")
    print(f"results: {summary.results_path}")
    if best is not None:
        vals = ", ".join(f"{k} = {v}" for k, v in result["best"]["values"].items())
        objs = ", ".join(f"{o['name']} = {best.get(o['name'])}" for o in objectives)
        print(f"best: {vals}: {objs} ({result['best']['config_path']})")
    names = list(dict.fromkeys([o["name"] for o in objectives]))
    print()
    print(sensitivity_markdown(sensitivity(summary.rows, meta["parameters"], names)), end="")
    return 0
