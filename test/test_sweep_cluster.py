"""A sweep on a real Dask cluster: `dask scheduler` and two `dask worker` processes on localhost, started
as separate processes the way a user starts them on several machines; one worker is killed in the
middle of the sweep and nothing is lost; --resume recomputes nothing; a point's numbers equal those of
`vscl-rig flutter` on the generated config exactly; the AIC cache is shared across laminates."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
import yaml
from conftest import PLATES

VENV_BIN = Path(sys.executable).parent


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _small_plate(tmp_path: Path) -> Path:
    data = yaml.safe_load((PLATES / "bkwd1.yaml").read_text())
    data["name"] = "bkwd1_coarse"
    data["mesh"] = {"nx": 4, "ny": 8}
    data["aero"].update({"boxes_chordwise": 5, "boxes_spanwise": 5})
    path = tmp_path / "bkwd1_coarse.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def _sweep_file(tmp_path: Path, plate: Path, n_t0: int = 4, t1=(55, 60), speeds: str = "100:300:10") -> Path:
    doc = {"name": "cluster_test", "base": str(plate),
           "parameters": [{"path": "laminate.plies[0].T0_deg", "range": {"start": 75, "stop": 90, "num": n_t0}},
                          {"path": "laminate.plies[0].T1_deg", "values": list(t1)}],
           "compute": ["modes", "flutter"], "analysis": {"speeds": speeds},
           "objectives": [{"name": "flutter_speed_m_s"}, {"name": "f1_hz", "goal": "max"}]}
    path = tmp_path / "sweep.yaml"
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


@pytest.fixture
def cluster(tmp_path):
    """`dask scheduler` + two `dask worker` processes (one thread each) sharing one cache folder."""
    env = dict(os.environ, VSCL_RIG_CACHE=str(tmp_path / "cache"), PYTHONUNBUFFERED="1", MPLBACKEND="Agg")
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    logs = tmp_path / "logs"
    logs.mkdir()
    procs = []

    def start(name, args):
        fh = open(logs / f"{name}.log", "w")
        procs.append((subprocess.Popen([str(VENV_BIN / "dask"), *args], env=env, stdout=fh, stderr=subprocess.STDOUT,
                                       start_new_session=True), fh))

    try:
        start("scheduler", ["scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"])
        for i in range(2):
            start(f"worker{i}", ["worker", address, "--nworkers", "1", "--nthreads", "1", "--no-dashboard",
                                 "--name", f"w{i}"])
        from distributed import Client

        client = Client(address, timeout="60s")
        client.wait_for_workers(2, timeout=120)
        yield address, client, env
        client.close()
    finally:
        for proc, _fh in procs:
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGTERM)
        for proc, fh in procs:
            try:
                proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()
            fh.close()


def _run_cli(args, env, **kw):
    return subprocess.Popen([str(VENV_BIN / "vscl-rig"), *args], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, **kw)


@pytest.mark.slow
def test_sweep_on_scheduler_and_workers_survives_a_killed_worker(tmp_path, cluster):
    address, client, env = cluster
    plate = _small_plate(tmp_path)
    # enough work that a worker is still busy after the first results are flushed (every 2 s): with the
    # fast aerodynamics a point of this coarse plate takes ~0.1 s at 10 m/s steps, and eight of them were
    # done before the first flush on a quick CI host; 24 points at 0.5 m/s steps take ~0.5 s each
    speeds, n_points = "100:300:0.5", 24
    sweep = _sweep_file(tmp_path, plate, n_t0=6, t1=(50, 55, 60, 65), speeds=speeds)
    out = tmp_path / "out"
    proc = _run_cli(["sweep", str(sweep), "--scheduler", address, "--out", str(out), "--json"], env)
    # kill a worker process while it computes a point (SIGKILL: no chance to hand anything back)
    killed = None
    deadline = time.monotonic() + 300
    while killed is None and time.monotonic() < deadline and proc.poll() is None:
        busy = {w: tasks for w, tasks in client.processing().items() if tasks}
        done = len(list((out / "results").glob("part-*.parquet"))) if out.exists() else 0
        if busy and done >= 1:
            worker = sorted(busy)[0]
            pid = client.run(os.getpid, workers=[worker])[worker]
            os.kill(pid, signal.SIGKILL)
            killed = (worker, busy[worker])
        time.sleep(0.2)
    stdout, stderr = proc.communicate(timeout=600)
    assert proc.returncode == 0, stderr
    assert killed is not None, "no worker was busy while the sweep ran"
    summary = json.loads(stdout)
    print(f"killed {killed[0]} while it ran {killed[1]}; summary {summary}")
    assert summary["points"] == n_points and summary["completed"] == n_points and summary["failed"] == 0
    assert summary["remaining"] == 0
    assert "done" in stderr and "ETA" in stderr and "remaining" in stderr  # the progress bar
    rows = pq.read_table(summary["results_path"]).to_pylist()
    assert len(rows) == n_points and len({r["point_key"] for r in rows}) == n_points
    assert all(r["status"] == "ok" and r["flutter_speed_m_s"] > 100 for r in rows)
    print(f"worker pids of the rows: {sorted({r['worker_pid'] for r in rows})}")
    assert summary["best"]["flutter_speed_m_s"] == max(r["flutter_speed_m_s"] for r in rows)
    assert Path(summary["best"]["config_path"]).is_file()

    # --resume recomputes nothing already done
    again = _run_cli(["sweep", str(sweep), "--scheduler", address, "--out", str(out), "--resume", "--json",
                      "--best", str(tmp_path / "best.yaml")], env)
    stdout, stderr = again.communicate(timeout=300)
    assert again.returncode == 0, stderr
    resumed = json.loads(stdout)
    assert resumed["computed_now"] == 0 and resumed["skipped"] == n_points and resumed["completed"] == n_points
    best = yaml.safe_load((tmp_path / "best.yaml").read_text())
    assert best["name"] == "bkwd1_coarse"

    # a point's numbers equal vscl-rig flutter on its generated config, exactly
    row = rows[3]
    cfg_path = out / row["config_path"]
    flutter = subprocess.run([str(VENV_BIN / "vscl-rig"), "flutter", str(cfg_path), "--speeds", speeds,
                              "--json"], env=env, capture_output=True, text=True, timeout=300)
    assert flutter.returncode == 0, flutter.stderr
    ref = json.loads(flutter.stdout)
    print(f"point {row['index']}: sweep {row['flutter_speed_m_s']!r} m/s {row['flutter_frequency_hz']!r} Hz; "
          f"vscl-rig flutter {ref['flutter_speed_m_s']!r} m/s {ref['flutter_frequency_hz']!r} Hz")
    assert row["flutter_speed_m_s"] == ref["flutter_speed_m_s"]
    assert row["flutter_frequency_hz"] == ref["flutter_frequency_hz"]
    assert row["divergence_speed_m_s"] == ref["divergence_speed_m_s"]
    assert [row[f"f{i + 1}_hz"] for i in range(4)] == ref["frequencies_hz"]


@pytest.mark.slow
def test_local_cluster_max_points_resume_and_shared_aic_cache(tmp_path):
    """--workers 2 (a local cluster), --max-points then --resume; the AICs of the common planform are
    computed once for the whole sweep (the laminate does not enter their key), and --plot writes the maps."""
    env = dict(os.environ, VSCL_RIG_CACHE=str(tmp_path / "cache"), MPLBACKEND="Agg")
    plate = _small_plate(tmp_path)
    sweep = _sweep_file(tmp_path, plate, n_t0=2)
    out = tmp_path / "out"
    first = _run_cli(["sweep", str(sweep), "--workers", "2", "--out", str(out), "--max-points", "1", "--json"], env)
    stdout, stderr = first.communicate(timeout=600)
    assert first.returncode == 0, stderr
    s1 = json.loads(stdout)
    assert (s1["points"], s1["completed"], s1["remaining"]) == (4, 1, 3)
    rest = _run_cli(["sweep", str(sweep), "--workers", "2", "--out", str(out), "--resume", "--json",
                     "--plot", str(tmp_path / "plots")], env)
    stdout, stderr = rest.communicate(timeout=600)
    assert rest.returncode == 0, stderr
    s2 = json.loads(stdout)
    assert (s2["completed"], s2["computed_now"], s2["skipped"]) == (4, 3, 1)
    rows = pq.read_table(s2["results_path"]).to_pylist()
    computed = [r["aic_computed"] for r in rows]
    # the first point computed every AIC; the others found them (all k of their lists are on the lattice)
    assert computed[0] == rows[0]["n_k"] and all(c == 0 for c in computed[1:]), computed
    assert all(r["aic_from_cache"] == r["n_k"] for r in rows[1:])
    aic_dirs = list((tmp_path / "cache" / "aic").iterdir())
    assert len([d for d in aic_dirs if d.is_dir()]) == 1
    for name in ("map_flutter_speed_m_s.png", "pareto.png", "sensitivity.md"):
        assert (tmp_path / "plots" / name).stat().st_size > 0
    # the results without the cache: the same numbers (the cache holds exactly what would be computed)
    from vscl_rig.model.aeroelastic.flutter import flutter_analysis
    from vscl_rig.model.config import load_plate_config

    cfg = load_plate_config(out / rows[2]["config_path"])
    fresh = flutter_analysis(cfg, np.arange(100.0, 300.0 + 5, 10.0), use_cache=False)
    crossing = fresh.result.first("flutter")
    assert crossing is not None, "no flutter crossing without the cache"
    assert crossing.speed_m_s == rows[2]["flutter_speed_m_s"]
