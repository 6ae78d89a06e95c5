"""``colcon build`` of the package installs the node executables ``ros2 run vscl_rig <exe>`` runs."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
EXECUTABLES = ("plant", "sensor", "controller", "tunnel", "recorder")


@pytest.mark.slow
def test_colcon_build_installs_node_executables(tmp_path):
    colcon = Path(sys.executable).parent / "colcon"
    if not colcon.is_file():
        pytest.skip("colcon is not installed in this environment")
    src = tmp_path / "ws" / "src" / "vscl_rig"
    src.mkdir(parents=True)
    for name in ("setup.py", "setup.cfg", "package.xml"):
        shutil.copy2(REPO / name, src / name)
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", "*.egg-info")
    for name in ("resource", "vscl_rig", "config"):
        shutil.copytree(REPO / name, src / name, ignore=ignore)
    env = dict(os.environ, PATH=f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}")
    proc = subprocess.run([str(colcon), "build", "--base-paths", "src"], cwd=tmp_path / "ws", env=env,
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    lib = tmp_path / "ws" / "install" / "vscl_rig" / "lib" / "vscl_rig"
    print(sorted(p.name for p in lib.iterdir()))
    for exe in EXECUTABLES:
        path = lib / exe
        assert path.is_file() and os.access(path, os.X_OK), f"missing {path}"
        assert f"'console_scripts', '{exe}'" in path.read_text() or f"vscl_rig.rig.{exe}_node" in path.read_text()
    # the installed executable runs (here: rejects an invalid parameter with its clear message)
    site = next((tmp_path / "ws" / "install" / "vscl_rig" / "lib").glob("python*/site-packages"))
    run_env = dict(env, PYTHONPATH=str(site))
    proc = subprocess.run([str(lib / "tunnel"), "--ros-args", "-p", "trip_amplitude_m:=0.0"], env=run_env,
                          capture_output=True, text=True, timeout=60, cwd=tmp_path)
    assert proc.returncode == 2 and "tunnel.trip_amplitude_m=0.0: must be > 0" in proc.stderr, proc.stderr
    share = tmp_path / "ws" / "install" / "vscl_rig" / "share" / "vscl_rig"
    assert (share / "package.xml").is_file()
    assert (share / "config" / "nodes" / "plant.yaml").is_file()
