#!/usr/bin/env python3
"""Benchmark of design-space sweeps (``vscl-rig sweep``).

1. Per-point cost of ``flutter`` (bkwd1, its own 10x10 boxes, 50:300:5 m/s) in one process: cold (empty
   AIC and Qhh caches), warm AIC cache with a new laminate (the Qhh projection and everything else
   recomputed, the AICs read), and a repeat of an identical point (Qhh cached too). Interleaved repeats,
   medians.
2. Throughput of a 20-point sweep (bkwd1 outer-ply T0 x T1, 5 x 4, flutter) on a local cluster of 1 and
   of 2 worker processes, AIC cache warm, measured from the first task submitted to the last result
   stored (cluster start-up reported apart). Target: 2 workers >= 1.7 x the throughput of 1.
3. Scale-out figures: Dask's overhead per task (no-op tasks through the same cluster), the data per point
   (record as sent back, Parquet bytes per row, config YAML).

The machine is shared: every figure is printed with the load average at the time.
"""

from __future__ import annotations

import argparse
import json
import os
import pickle
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from vscl_rig.blas import limit_blas_threads

REPO = Path(__file__).resolve().parents[1]


def _load() -> str:
    return "load average " + " ".join(f"{x:.1f}" for x in os.getloadavg())


def _point_analysis():
    return {"compute": ["flutter", "modes"], "speeds": "50:300:5", "control_speeds": "30:320:5", "sigma": None,
            "disturbance_speed_factor": 1.1, "constraints": {"curvature": True, "max_mass_kg": None}}


def per_point_cost(plate: Path, repeats: int) -> dict:
    from vscl_rig.model.config import load_plate_config
    from vscl_rig.sweep.evaluate import evaluate_point

    base = load_plate_config(plate).model_dump(mode="json")
    analysis = _point_analysis()
    cold, warm_aic, warm_all = [], [], []
    for r in range(repeats):
        with tempfile.TemporaryDirectory() as cache:
            os.environ["VSCL_RIG_CACHE"] = cache
            cfg = json.loads(json.dumps(base))
            cfg["laminate"]["plies"][0]["T1_deg"] = 60.0 - r  # a laminate no earlier repeat computed
            rec = evaluate_point(cfg, analysis)
            assert rec["status"] == "ok" and rec["aic_computed"] == rec["n_k"], rec
            cold.append(rec)
            cfg2 = json.loads(json.dumps(cfg))
            cfg2["laminate"]["plies"][0]["T0_deg"] = 85.0  # new laminate, same planform: AICs from the cache
            rec = evaluate_point(cfg2, analysis)
            assert rec["aic_from_cache"] == rec["n_k"] and not rec["qhh_from_cache"], rec
            warm_aic.append(rec)
            rec = evaluate_point(cfg2, analysis)  # the same point again: Qhh from the cache too
            assert rec["qhh_from_cache"], rec
            warm_all.append(rec)

    def med(recs, key):
        return statistics.median(r[key] for r in recs)

    out = {}
    for name, recs in (("cold", cold), ("warm_aic", warm_aic), ("warm_qhh", warm_all)):
        out[name] = {k: med(recs, k) for k in ("wall_s", "t_structure_s", "t_qhh_s", "t_pk_s")}
    out["n_k"] = cold[0]["n_k"]
    return out


def _sweep_file(tmp: Path, plate: Path) -> Path:
    import yaml

    doc = {"name": "bench20", "base": str(plate), "compute": ["modes", "flutter"],
           "parameters": [{"path": "laminate.plies[0].T0_deg", "range": {"start": 70, "stop": 90, "num": 5}},
                          {"path": "laminate.plies[0].T1_deg", "range": {"start": 45, "stop": 60, "num": 4}}]}
    path = tmp / "bench20.yaml"
    path.write_text(yaml.safe_dump(doc))
    return path


def throughput(plate: Path, workers: int, tmp: Path, tag: str) -> dict:
    from vscl_rig.sweep.runner import run_sweep
    from vscl_rig.sweep.spec import load_sweep

    sweep = load_sweep(_sweep_file(tmp, plate))
    t0 = time.perf_counter()
    summary = run_sweep(sweep, tmp / f"out_{tag}", workers=workers, quiet=True)
    assert summary.completed == 20 and summary.failed == 0, summary
    total = time.perf_counter() - t0
    per_point = statistics.median(r["wall_s"] for r in summary.rows)
    return {"workers": workers, "compute_wall_s": summary.compute_wall_s, "total_wall_s": total,
            "startup_s": total - summary.compute_wall_s, "points_per_s": 20 / summary.compute_wall_s,
            "median_point_s": per_point, "load": _load(), "rows": summary.rows, "out": summary.out_dir}


def scheduler_overhead(n_tasks: int = 400) -> dict:
    import logging

    from distributed import Client, LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0",
                      silence_logs=logging.ERROR) as cluster, Client(cluster) as client:
        client.submit(int, 0).result()  # warm
        t0 = time.perf_counter()
        futures = [client.submit(int, i, pure=False) for i in range(n_tasks)]
        client.gather(futures)
        dt = time.perf_counter() - t0
    return {"tasks": n_tasks, "wall_s": dt, "per_task_ms": 1e3 * dt / n_tasks}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--plate", default=str(REPO / "config/plates/bkwd1.yaml"))
    parser.add_argument("--repeats", type=int, default=3, help="repeats of the per-point cost (medians)")
    parser.add_argument("--pairs", type=int, default=1, help="interleaved (1 worker, 2 workers) throughput runs")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    limit_blas_threads(os.environ)
    plate = Path(args.plate)
    report: dict[str, Any] = {}

    print(f"[1] per-point flutter cost, {Path(plate).stem}, 10x10 boxes ({_load()})", file=sys.stderr)
    cost = per_point_cost(plate, args.repeats)
    report["per_point"] = cost
    for name in ("cold", "warm_aic", "warm_qhh"):
        c = cost[name]
        print(f"  {name:9s} point {c['wall_s']:.2f} s (structure {c['t_structure_s']:.2f}, Qhh {c['t_qhh_s']:.2f}, "
              f"p-k {c['t_pk_s']:.2f}); {cost['n_k']} reduced frequencies")
    print(f"  cold / warm AIC: {cost['cold']['wall_s'] / cost['warm_aic']['wall_s']:.2f} x; Qhh step "
          f"{cost['cold']['t_qhh_s'] / max(cost['warm_aic']['t_qhh_s'], 1e-9):.0f} x faster with warm AICs")

    with tempfile.TemporaryDirectory() as tmp_dir:
        tmp = Path(tmp_dir)
        os.environ["VSCL_RIG_CACHE"] = str(tmp / "cache")
        from vscl_rig.model.config import load_plate_config
        from vscl_rig.sweep.evaluate import evaluate_point

        evaluate_point(load_plate_config(plate).model_dump(mode="json"), _point_analysis())  # warm the AICs
        print(f"[2] 20-point sweep, warm AIC cache ({_load()})", file=sys.stderr)
        runs = []
        for i, n in enumerate((1, 2) * args.pairs):  # interleaved
            runs.append(throughput(plate, n, tmp, f"{n}_{i}"))
            r = runs[-1]
            print(f"  {n} worker(s): {r['compute_wall_s']:.1f} s for 20 points = {r['points_per_s']:.2f} points/s "
                  f"(median point {r['median_point_s']:.2f} s; cluster start-up {r['startup_s']:.1f} s; {r['load']})")
        one = max(r["points_per_s"] for r in runs if r["workers"] == 1)
        two = max(r["points_per_s"] for r in runs if r["workers"] == 2)
        ratios = [b["points_per_s"] / a["points_per_s"] for a, b in zip(runs[0::2], runs[1::2], strict=True)]
        pairs = ", ".join(f"{x:.2f}" for x in ratios)
        print(f"  2 workers / 1 worker: {two / one:.2f} x (best of each), pairs {pairs} (target >= 1.7)")
        report["throughput"] = [{k: v for k, v in r.items() if k not in ("rows", "out")} for r in runs]
        report["speedup"] = {"best": two / one, "pairs": ratios}
        rows = runs[1]["rows"]
        record = {k: v for k, v in rows[0].items()}
        parquet = runs[1]["out"] / "results.parquet"
        yaml_sizes = [p.stat().st_size for p in (runs[1]["out"] / "configs").glob("*.yaml")]
        data = {"record_pickle_bytes": len(pickle.dumps(record)), "parquet_bytes_per_row": parquet.stat().st_size / 20,
                "config_yaml_bytes": statistics.median(yaml_sizes),
                "config_json_bytes": len(json.dumps(load_plate_config(plate).model_dump(mode="json")))}
        report["data_per_point"] = data
        print(f"[3] data per point: task argument (config) {data['config_json_bytes']} B as JSON, result record "
              f"{data['record_pickle_bytes']} B pickled, {data['parquet_bytes_per_row']:.0f} B per Parquet row, "
              f"config YAML {data['config_yaml_bytes']:.0f} B")
    over = scheduler_overhead()
    report["scheduler"] = over
    print(f"    Dask overhead: {over['tasks']} no-op tasks on 2 workers in {over['wall_s']:.2f} s = "
          f"{over['per_task_ms']:.2f} ms per task ({_load()})")
    warm = cost["warm_aic"]["wall_s"]
    print(f"    overhead / warm point: {over['per_task_ms'] / 1e3 / warm:.2%}")
    if args.json:
        print(json.dumps(report, indent=1, default=str))


if __name__ == "__main__":
    main()
