#!/usr/bin/env python3
"""Benchmark of the aerodynamics and the p-k analysis: the fast kernel against panelaero in the same run.

Sections (each prints wall time and CPU time of this process and its threads; the machine is shared, so
the ratio fast / panelaero measured back to back is the robust figure):

1. profile: where the time of one Qhh table goes (panelaero's VLM, DLM per k and its parts; the fast
   kernel's VLM, DLM for all k at once, the linear solves), bkwd1 20x20;
2. Qhh table over the default k list (``default_k_list()``, 26 values in [0, 4]), cold (no cache),
   bkwd1 at 20x20 and 30x30 and the HA145E-type plate (scripts/bench_plates/ha145e_type.yaml, wall image)
   at 20x40; targets 2 s, 5 s and 30 s, >= 10x faster than panelaero at 30x30. panelaero is timed on
   ``--panelaero-k`` of the k values (all by default for <= 400 boxes) and scaled to the list (per-k cost
   is independent of k: the same arrays are evaluated for every k), labelled "scaled";
3. peak memory of the 30x30 table with the wall image (separate process, ru_maxrss);
4. ``vscl-rig flutter bkwd1 --boxes auto --json`` from a cold cache (target < 15 s), once per
   ``--auto-strategies`` (default predictive and directional, alternately, ``--auto-repeats`` rounds), and
   the plate's default run, cold and warm (targets 20 s / 3 s); the p-k sweep alone;
5. ``--before REV`` (run whenever it is given): the fast DLM kernel of git revision REV against the working
   tree's, called alternately (A B A B) in this process on the same grids, so both see the same load.

Every figure is printed with the load average (``os.getloadavg``, 1 minute) at the time it was taken.
"""

from __future__ import annotations

import argparse
import cProfile
import json
import os
import pstats
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
HA145E = REPO / "scripts" / "bench_plates" / "ha145e_type.yaml"


def load() -> str:
    return f"[load {os.getloadavg()[0]:.1f}]"


class Timer:
    def __enter__(self):
        self.wall, self.cpu = time.perf_counter(), time.process_time()
        return self

    def __exit__(self, *exc):
        self.wall = time.perf_counter() - self.wall
        self.cpu = time.process_time() - self.cpu

    def __str__(self):
        return f"{self.wall:7.2f} s wall, {self.cpu:7.2f} s CPU {load()}"


def _model(path, n_modes=4):
    from vscl_rig.model.config import load_plate_config
    from vscl_rig.model.structure.assembly import build_structural_model

    config = load_plate_config(path)
    return config, build_structural_model(config, n_modes=n_modes)


def profile(args) -> None:
    import copy

    from panelaero import DLM, VLM

    from vscl_rig.model.aero import dlm_fast
    from vscl_rig.model.aero.dlm import _combined_grid, build_aero_grid, normalwash_matrices
    from vscl_rig.model.aero.gaf import default_k_list

    config, _ = _model(REPO / "config/plates/bkwd1.yaml")
    ks = default_k_list()
    grid = build_aero_grid(config, boxes=(20, 20))
    combined = _combined_grid(grid)
    mach = config.aero.mach
    nb = grid.n_boxes
    print(f"\n[1] profile, bkwd1 20x20 = {nb} boxes, {ks.size} k, Mach {mach}")
    with Timer() as t:
        VLM.calc_Ajj(aerogrid=copy.deepcopy(combined), Ma=mach)
    print(f"  panelaero VLM (steady, once per Mach)            {t}")
    prof = cProfile.Profile()
    with Timer() as t:
        prof.enable()
        DLM.calc_Ajj(aerogrid=copy.deepcopy(combined), Ma=mach, k=1.0, method="parabolic")
        prof.disable()
    print(f"  panelaero DLM, one k                             {t}  "
          f"({t.wall / nb**2 * 1e9:.0f} ns per box pair)")
    stats = pstats.Stats(prof)
    # Stats.stats, the raw {(file, line, function): (cc, nc, tt, ct, callers)}, is not in typeshed
    raw = stats.stats  # type: ignore[attr-defined]
    rows = sorted(((v[3], f"{Path(k[0]).name}:{k[2]}") for k, v in raw.items()), reverse=True)
    total = rows[0][0] if rows else 1.0
    for cum, name in rows[1:7]:
        print(f"      {name:42s} {cum:6.2f} s cumulative ({100 * cum / total:3.0f} %)")
    _warm_up()  # numba loads the compiled kernel at its first call
    cols = np.arange(nb)
    with Timer() as t:
        dlm_fast.vlm_rows(combined["offset_j"][:, :2], combined["offset_P1"][:, :2], combined["offset_P3"][:, :2],
                          combined["A"], combined["l"], mach, cols, nb)
    print(f"  fast VLM                                         {t}")
    pos = 2.0 * ks[ks > 0]
    with Timer() as t:
        dlm_fast.dlm_increment(combined["offset_j"][:, :2], combined["offset_P1"][:, :2],
                               combined["offset_P3"][:, :2], combined["offset_l"][:, :2], combined["l"], pos[:1], mach,
                               "parabolic", cols, nb)
    t_first = t.wall
    print(f"  fast DLM, one k (incl. k-independent terms)      {t}")
    with Timer() as t:
        dlm_fast.dlm_increment(combined["offset_j"][:, :2], combined["offset_P1"][:, :2],
                               combined["offset_P3"][:, :2], combined["offset_l"][:, :2], combined["l"], pos, mach,
                               "parabolic", cols, nb)
    print(f"  fast DLM, all {pos.size} k > 0 at once                  {t}  "
          f"({t.wall / pos.size / nb**2 * 1e9:.0f} ns per box pair and k; one k alone {t_first * 1e9 / nb**2:.0f})")
    mats = [a.copy() for a in normalwash_matrices(grid, mach, ks[:3])]
    rhs = np.ones((nb, 4), complex)
    with Timer() as t:
        for a in mats:
            np.linalg.solve(a, rhs)
    print(f"  LU solve, complex {nb}x{nb}, 4 right-hand sides, per k {t.wall / len(mats):7.3f} s wall")
    per_k = nb * nb * 16
    print(f"  memory: one Ajj(k) {per_k / 2**20:.1f} MiB; the fast kernel holds at most "
          f"{256} MiB of increments (k in chunks) and no per-pair temporaries")


def _warm_up() -> None:
    """One tiny call of the compiled kernel: numba compiles (or loads) it at the first call, not at import."""
    from vscl_rig.model.aero.dlm import build_aero_grid, normalwash_matrices

    config, _ = _model(REPO / "config/plates/bkwd1.yaml", n_modes=2)
    for _ in normalwash_matrices(build_aero_grid(config, boxes=(2, 2)), 0.5, [0.0, 0.5]):
        pass


def _qhh(model, boxes, kernel, ks, use_k=None):
    from vscl_rig.model.aero.gaf import compute_gaf

    k_run = ks if use_k is None else ks[:: max(1, ks.size // use_k)][:use_k]
    with Timer() as t:
        table = compute_gaf(model, k_run, boxes=boxes, kernel=kernel, use_cache=False)
    scale = ks.size / k_run.size
    return t, scale, table


def qhh_tables(args) -> dict:
    from vscl_rig.model.aero.gaf import default_k_list

    _warm_up()  # numba compilation (or loading it from its on-disk cache) is not part of the table's time
    ks = default_k_list()
    print(f"\n[2] Qhh table over the default k list ({ks.size} k in [0, {ks[-1]:g}]), cold (no cache)")
    cases = [("bkwd1", REPO / "config/plates/bkwd1.yaml", (20, 20), 2.0),
             ("bkwd1", REPO / "config/plates/bkwd1.yaml", (30, 30), 5.0),
             ("ha145e_type + wall image", HA145E, (20, 40), 30.0)]
    out = {}
    for name, path, boxes, target in cases:
        _, model = _model(path)
        t_fast, _, fast = _qhh(model, boxes, "fast", ks)
        nb = boxes[0] * boxes[1]
        n_pa = args.panelaero_k if args.panelaero_k else (ks.size if nb <= 400 else 3)
        t_pa, scale, pa = _qhh(model, boxes, "panelaero", ks, use_k=n_pa)
        idx = np.searchsorted(ks, pa.k)
        err = float(np.max(np.abs(fast.qhh[idx] - pa.qhh)) / np.max(np.abs(pa.qhh)))
        label = "" if scale == 1 else f", scaled from {pa.k.size} k"
        ratio_wall = t_pa.wall * scale / t_fast.wall
        ratio_cpu = t_pa.cpu * scale / t_fast.cpu
        status = "ok" if t_fast.wall < target else "OVER TARGET (wall)"
        print(f"  {name} {boxes[0]}x{boxes[1]}: fast {t_fast}; panelaero {t_pa.wall * scale:7.1f} s wall, "
              f"{t_pa.cpu * scale:7.1f} s CPU{label}")
        print(f"      ratio panelaero/fast {ratio_wall:5.1f}x wall, {ratio_cpu:5.1f}x CPU; target < {target:g} s: "
              f"{status}; Qhh max rel. difference {err:.1e} {load()}")
        out[f"{name} {boxes}"] = dict(fast_wall=t_fast.wall, fast_cpu=t_fast.cpu, pa_wall=t_pa.wall * scale,
                                      pa_cpu=t_pa.cpu * scale, err=err)
    return out


_MEMORY_CHILD = """
import resource, sys, time
import numpy as np
sys.path.insert(0, sys.argv[1])
from vscl_rig.model.config import load_plate_config, plate_config_from_dict
from vscl_rig.model.structure.assembly import build_structural_model
from vscl_rig.model.aero.gaf import compute_gaf, default_k_list
data = load_plate_config(sys.argv[2]).model_dump(mode="json")
data["aero"]["wall_image"] = True
model = build_structural_model(plate_config_from_dict(data), n_modes=4)
base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
compute_gaf(model, default_k_list(), boxes=(30, 30), kernel=sys.argv[3], use_cache=False)
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
print(base / 1024, peak / 1024)
"""


def memory(args) -> None:
    print("\n[3] peak memory, bkwd1 30x30 boxes + wall image, Qhh over the default k list (ru_maxrss)")
    kernels = ("fast", "panelaero") if args.memory_panelaero else ("fast",)
    for kernel in kernels:
        proc = subprocess.run([sys.executable, "-c", _MEMORY_CHILD, str(REPO), str(REPO / "config/plates/bkwd1.yaml"),
                               kernel], capture_output=True, text=True, cwd=REPO)
        if proc.returncode:
            print(f"  {kernel}: FAILED {proc.stderr.strip()[-300:]}")
            continue
        base, peak = (float(x) for x in proc.stdout.split())
        print(f"  {kernel}: peak {peak:.0f} MiB (before the table {base:.0f} MiB, so {peak - base:.0f} MiB for it) "
              f"{load()}")
    nb = 900
    print(f"  bound (fast): Ajj chunk <= 256 MiB (two at a chunk boundary when streamed) + steady "
          f"{nb * nb * 8 / 2**20:.0f} MiB + one LU copy per solver thread {nb * nb * 16 / 2**20:.0f} MiB; "
          f"for 2000 boxes + image: 2 x 256 + 31 + 2 x 61 MiB (no boxes^2 x k array)")


def _auto_run(config_path: Path) -> tuple[float, float, dict | None, str]:
    """One cold ``vscl-rig flutter CONFIG --boxes auto --json`` (empty cache directory): wall, CPU, result."""
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, VSCL_RIG_CACHE=cache, MPLBACKEND="Agg")
        cmd = [sys.executable, "-m", "vscl_rig.cli", "flutter", str(config_path), "--boxes", "auto", "--json"]
        t0 = time.perf_counter()
        usage0 = resource.getrusage(resource.RUSAGE_CHILDREN)
        proc = subprocess.run(cmd, env=env, capture_output=True, text=True, cwd=REPO)
        elapsed = time.perf_counter() - t0
        usage1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    child_cpu = (usage1.ru_utime + usage1.ru_stime) - (usage0.ru_utime + usage0.ru_stime)
    if proc.returncode:
        return elapsed, child_cpu, None, proc.stderr.strip()[-400:]
    return elapsed, child_cpu, json.loads(proc.stdout)["mesh_convergence"], ""


def cli_runs(args) -> None:
    import yaml

    from vscl_rig.model.config import load_plate_config

    print("\n[4] vscl-rig flutter (separate processes, cold = empty cache directory)")
    bkwd1 = REPO / "config/plates/bkwd1.yaml"
    with tempfile.TemporaryDirectory() as folder:
        # the same plate with each --boxes auto strategy, alternately (A B A B), so both see the same load
        configs = {}
        for strategy in args.auto_strategies.split(","):
            data = load_plate_config(bkwd1).model_dump(mode="json")
            data["aero"]["boxes_auto_strategy"] = strategy
            configs[strategy] = Path(folder) / f"bkwd1_{strategy}.yaml"
            configs[strategy].write_text(yaml.safe_dump(data))
        walls: dict[str, list[float]] = {name: [] for name in configs}
        for _ in range(args.auto_repeats):
            for strategy, path in configs.items():
                elapsed, child_cpu, conv, error = _auto_run(path)
                if conv is None:
                    print(f"  --boxes auto ({strategy}) FAILED: {error}")
                    continue
                walls[strategy].append(elapsed)
                seq = ", ".join(f"{lv['boxes'][0]}x{lv['boxes'][1]} {lv['speed_m_s']:.2f}" for lv in conv["levels"])
                print(f"  bkwd1 --boxes auto ({strategy}, cold): {elapsed:.1f} s wall, {child_cpu:.1f} s CPU "
                      f"(target < 15 s wall) {'ok' if elapsed < 15 else 'OVER TARGET'} {load()}; "
                      f"converged={conv['converged']} at {conv['boxes'][0]}x{conv['boxes'][1]}: "
                      f"{conv['speed_m_s']:.2f} m/s ({len(conv['levels'])} meshes: {seq} m/s); "
                      f"Richardson {conv['richardson_first_order_m_s']:.2f} m/s")
        best = {name: min(w) for name, w in walls.items() if w}
        if "predictive" in best and len(best) > 1:
            print("  best wall time per strategy: " + ", ".join(
                f"{name} {w:.1f} s ({w / best['predictive']:.2f}x predictive)" for name, w in best.items()))
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, VSCL_RIG_CACHE=cache, MPLBACKEND="Agg")
        for kernel in ("fast", "panelaero"):
            cmd = [sys.executable, "-m", "vscl_rig.cli", "flutter", str(REPO / "config/plates/bkwd1.yaml"), "--json",
                   "--kernel", kernel, "--no-cache"]
            t0 = time.perf_counter()
            proc = subprocess.run(cmd, env=env, capture_output=True, text=True, cwd=REPO)
            elapsed = time.perf_counter() - t0
            ok = "ok" if proc.returncode == 0 and elapsed < 20 else "OVER TARGET" if proc.returncode == 0 else "FAILED"
            print(f"  vscl-rig flutter bkwd1.yaml --kernel {kernel} (cold): {elapsed:.2f} s (target < 20 s) {ok} "
                  f"{load()}")
        cmd = [sys.executable, "-m", "vscl_rig.cli", "flutter", str(REPO / "config/plates/bkwd1.yaml"), "--json"]
        subprocess.run(cmd, env=env, capture_output=True, text=True, cwd=REPO)
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, env=env, capture_output=True, text=True, cwd=REPO)
        elapsed = time.perf_counter() - t0
        print(f"  vscl-rig flutter bkwd1.yaml (warm cache): {elapsed:.2f} s (target < 3 s) "
              f"{'ok' if proc.returncode == 0 and elapsed < 3 else 'OVER TARGET'} {load()}")

    from vscl_rig.model.aero.gaf import compute_gaf, default_k_list
    from vscl_rig.model.aeroelastic.flutter import pk_sweep

    config, model = _model(REPO / "config/plates/bkwd1.yaml")
    gaf = compute_gaf(model, default_k_list(6.0), use_cache=False)
    with Timer() as t:
        pk_sweep(model.modal_stiffness, gaf, np.linspace(50.0, 300.0, 51), config.aero.air_density_kg_m3)
    print(f"  p-k sweep, 4 modes x 51 airspeeds (with bisection of the crossings): {t}")


def kernel_before_after(args) -> None:
    """The fast kernel of git revision ``args.before`` against the working tree's, interleaved."""
    import importlib.util

    from vscl_rig.model.aero import dlm_fast
    from vscl_rig.model.aero.dlm import _fast_layout, build_aero_grid
    from vscl_rig.model.aero.gaf import default_k_list

    source = subprocess.run(["git", "show", f"{args.before}:vscl_rig/model/aero/dlm_fast.py"], cwd=REPO,
                            capture_output=True, text=True)
    if source.returncode:
        print(f"\n[5] kernel before/after: cannot read revision {args.before!r}: {source.stderr.strip()}")
        return
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "dlm_fast_before.py"
        path.write_text(source.stdout)
        spec = importlib.util.spec_from_file_location("dlm_fast_before", path)
        if spec is None or spec.loader is None:
            raise SystemExit(f"[5] kernel before/after: cannot load {path} as a module")
        before = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(before)
        config, _ = _model(REPO / "config/plates/bkwd1.yaml")
        k_pa = 2.0 * default_k_list()[1:]
        print(f"\n[5] fast DLM kernel, revision {args.before} (before) against the working tree (after), "
              f"{k_pa.size} k > 0, alternately in this process (numba compilation excluded)")
        for boxes in ((20, 20), (30, 30)):
            grid = build_aero_grid(config, boxes=boxes)
            combined, receivers, columns, n_columns = _fast_layout(grid, False)
            call = (receivers, combined["offset_P1"][:, :2], combined["offset_P3"][:, :2],
                    combined["offset_l"][:, :2], combined["l"], k_pa, config.aero.mach, "parabolic", columns, n_columns)
            before.dlm_increment(*call[:5], k_pa[:1], *call[6:])  # compile / load both
            dlm_fast.dlm_increment(*call[:5], k_pa[:1], *call[6:])
            times: dict[str, list[Timer]] = {"before": [], "after": []}
            results = {}
            for _ in range(2):
                for name, module in (("before", before), ("after", dlm_fast)):
                    with Timer() as t:
                        results[name] = module.dlm_increment(*call)
                    times[name].append(t)
            diff = float(np.max(np.abs(results["after"] - results["before"])) / np.max(np.abs(results["before"])))
            cpu = {name: min(t.cpu for t in ts) for name, ts in times.items()}
            wall = {name: min(t.wall for t in ts) for name, ts in times.items()}
            print(f"  bkwd1 {boxes[0]}x{boxes[1]}: before {wall['before']:.2f} s wall / {cpu['before']:.2f} s CPU, "
                  f"after {wall['after']:.2f} s wall / {cpu['after']:.2f} s CPU (best of 2 each); ratio "
                  f"{wall['before'] / wall['after']:.1f}x wall, {cpu['before'] / cpu['after']:.1f}x CPU; "
                  f"max rel. difference {diff:.1e} {load()}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--sections", default="profile,qhh,memory,cli",
                        help="comma list of profile, qhh, memory, cli (default all)")
    parser.add_argument("--panelaero-k", type=int, default=0,
                        help="k values on which panelaero is timed (default: all up to 400 boxes, else 3)")
    parser.add_argument("--memory-panelaero", action="store_true", help="also measure panelaero's peak memory")
    parser.add_argument("--auto-strategies", default="predictive,directional",
                        help="--boxes auto strategies timed alternately in section cli (comma list)")
    parser.add_argument("--auto-repeats", type=int, default=1, help="rounds of the alternating --boxes auto runs")
    parser.add_argument("--before", default="",
                        help="git revision whose fast kernel is timed against the working tree's (section kernel)")
    args = parser.parse_args()
    sections = {s.strip() for s in args.sections.split(",")}
    print(f"bench_flutter: {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.1f}")
    if "profile" in sections:
        profile(args)
    if "qhh" in sections:
        qhh_tables(args)
    if "memory" in sections:
        memory(args)
    if "cli" in sections:
        cli_runs(args)
    if args.before:
        kernel_before_after(args)
    print(f"\nload average at the end {os.getloadavg()[0]:.1f}; resource usage: "
          f"{resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MiB peak (this process)")


if __name__ == "__main__":
    main()
