"""The main job: the default rig experiment (README's first command).

Steps, each skipped with a message when its brick is not there yet:
1. modes of the default plate (bkwd1);
2. build the plant model file (``vscl-rig build``) into ``out/bkwd1.npz``;
3. run the rig graph in lockstep with a closed-loop ramp through the flutter speed, recording a bag;
4. analyse the bag into a report.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from vscl_rig.cli import SUBCOMMANDS
from vscl_rig.cli import main as cli_main

REPO = Path(__file__).resolve().parents[1]
DEFAULT_PLATE = "bkwd1"


def _available(name: str) -> bool:
    import importlib

    try:
        importlib.import_module(f"vscl_rig.cli.{name}")
        return True
    except ModuleNotFoundError:
        return False


def _run(argv: list[str]) -> int:
    print(f"\n$ vscl-rig {' '.join(argv)}", flush=True)
    return cli_main(argv)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--plate", default=DEFAULT_PLATE)
    parser.add_argument("--out", default=str(REPO / "out"), help="output folder (model file, bag, report)")
    args = parser.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    plate = str(REPO / "config" / "plates" / f"{args.plate}.yaml")
    model_file = out / f"{args.plate}.npz"
    bag = out / f"{args.plate}_closed_loop_bag"
    report = out / f"{args.plate}_report"
    steps = [["modes", plate]]
    if _available("build"):
        steps.append(["build", plate, "-o", str(model_file)])
    if _available("up") and _available("build"):
        steps.append(["up", "--plate", args.plate, "--model", str(model_file), "--lockstep", "--record", str(bag)])
    if _available("analyze") and _available("up"):
        steps.append(["analyze", str(bag), "--model", str(model_file), "--report", str(report)])
    missing = [s for s in SUBCOMMANDS if not _available(s)]
    if missing:
        print(f"[experiment] not built yet, skipped: {', '.join(missing)}", flush=True)
    for argv_step in steps:
        rc = _run(argv_step)
        if rc != 0:
            print(f"[experiment] step `vscl-rig {argv_step[0]}` failed with exit code {rc}", file=sys.stderr)
            return rc
    print("\n[experiment] done.")
    if model_file.exists():
        print(f"  model file: {model_file}")
    if bag.exists():
        print(f"  bag:        {bag}")
    if report.exists():
        print(f"  report:     {report}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
