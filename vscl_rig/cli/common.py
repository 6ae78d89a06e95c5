"""Helpers shared by the subcommands: progress lines, JSON output, common argument parsers."""

from __future__ import annotations

import json
import sys
import time
from contextlib import contextmanager

import numpy as np

from vscl_rig.errors import InputError
from vscl_rig.model.config import load_plate, shipped_plates


def add_plate_argument(parser, option: str | None = None, default: str | None = None) -> None:
    """The plate, given the same way by every subcommand: a shipped name or a path to a plate YAML."""
    text = "plate: a shipped name (" + ", ".join(_shipped_names()) + ") or the path of a plate config YAML"
    if option is None:
        parser.add_argument("plate", metavar="PLATE", help=text)
    else:
        parser.add_argument(option, dest="plate", metavar="PLATE", default=None,
                            help=text + (f" (default {default})" if default else ""))


def _shipped_names() -> list[str]:
    return shipped_plates() or ["bkwd1"]


def add_output_flags(parser, json_what: str = "the result", plot_what: str | None = None,
                     progress_what: str = "progress lines") -> None:
    """``--json``, ``--quiet`` and (figure-writing subcommands) ``--plot DIR``: the same meaning everywhere.

    Progress lines go to stderr (stdout keeps the table or the JSON object) unless ``--quiet``; errors
    are printed with or without ``--quiet``.
    """
    parser.add_argument("--json", action="store_true", help=f"print {json_what} as one JSON object on stdout "
                        "instead of the human summary")
    parser.add_argument("--quiet", action="store_true", help=f"no {progress_what} on stderr (errors still are)")
    if plot_what is not None:
        parser.add_argument("--plot", default=None, metavar="DIR", help=f"write {plot_what} into DIR (created)")


def plate_config(args):
    """The validated plate config that ``args.plate`` names (shipped name or YAML path)."""
    return load_plate(args.plate)


def progress(message: str, quiet: bool = False) -> None:
    """Print a progress line to stderr (stdout is kept for the table or the JSON object)."""
    if not quiet:
        print(f"[vscl-rig] {message}", file=sys.stderr, flush=True)


@contextmanager
def step(message: str, quiet: bool = False):
    """Report a slow step and its duration on stderr."""
    t0 = time.perf_counter()
    progress(f"{message} ...", quiet)
    yield
    progress(f"{message}: done in {time.perf_counter() - t0:.2f} s", quiet)


def _to_jsonable(obj):
    if isinstance(obj, dict):
        return {str(k): _to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _to_jsonable(obj.tolist())
    if isinstance(obj, (np.floating, float)):
        value = float(obj)
        return value if np.isfinite(value) else None
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (np.bool_,)):
        return bool(obj)
    return obj


def print_json(obj) -> None:
    """Print one JSON object on stdout (NaN/Inf become null: JSON has no such numbers)."""
    print(json.dumps(_to_jsonable(obj), indent=1))


def parse_mesh(text: str) -> tuple[int, int]:
    """Parse 'NXxNY' (e.g. '12x24') into two positive integers."""
    try:
        nx_str, ny_str = text.lower().split("x")
        nx, ny = int(nx_str), int(ny_str)
    except ValueError as exc:
        raise InputError(f"--mesh/--boxes: expected NXxNY like 12x24, got {text!r}") from exc
    if nx < 1 or ny < 1:
        raise InputError(f"--mesh/--boxes: counts must be >= 1, got {text!r}")
    return nx, ny


def parse_boxes(text: str | None) -> tuple[bool | None, tuple[int, int] | None]:
    """``--boxes`` of flutter and build: (auto, boxes). Not given: (None, None), the config decides;
    'auto': (True, None); 'NCxNS': (False, that mesh)."""
    if not text:
        return None, None
    if text.strip().lower() == "auto":
        return True, None
    return False, parse_mesh(text)


def parse_range(text: str, name: str) -> np.ndarray:
    """Parse 'start:stop:step' (inclusive stop) or a comma list into a float array."""
    malformed = f"{name}: expected START:STOP:STEP or a comma list, got {text!r}"
    if ":" in text:
        try:
            start, stop, inc = (float(x) for x in text.split(":"))
        except ValueError as exc:
            raise InputError(malformed) from exc
        if inc <= 0:
            raise InputError(f"{name}: step must be > 0, got {text!r}")
        values = np.arange(start, stop + 0.5 * inc, inc)
    else:
        try:
            values = np.array([float(x) for x in text.split(",") if x.strip()])
        except ValueError as exc:
            raise InputError(malformed) from exc
    if values.size == 0:
        raise InputError(f"{name}: empty list from {text!r}")
    return values
