"""Packaging: the declared dependencies are the real ones (a clean ``pip install .`` works without the
requirements file), the version has one owner, and requirements.txt repeats setup.py's runtime bounds."""

from __future__ import annotations

import ast
import json
import os
import re
import shutil
import subprocess
import sys
import venv
from pathlib import Path

import pytest

from vscl_rig import __version__

REPO = Path(__file__).resolve().parents[1]


def _setup_literal(name: str):
    """A module-level constant of setup.py, read without running it."""
    tree = ast.parse((REPO / "setup.py").read_text())
    for node in tree.body:
        if isinstance(node, ast.Assign) and any(getattr(t, "id", None) == name for t in node.targets):
            return node.value
    raise AssertionError(f"setup.py defines no {name}")


def _requirement_names(lines: list[str]) -> dict[str, str]:
    out = {}
    for line in lines:
        line = line.split("#", 1)[0].split(";", 1)[0].strip()
        if line:
            match = re.match(r"[A-Za-z0-9_.\-]+", line)
            assert match is not None, f"no requirement name at the start of {line!r}"
            name = match.group(0).lower()
            out[name] = line
    return out


def test_requirements_file_repeats_every_runtime_requirement_with_its_bounds():
    node = _setup_literal("INSTALL_REQUIRES")
    runtime = []
    for elt in node.elts:  # plain strings or f-strings with the ROS-wheel marker
        requirement = elt.value if isinstance(elt, ast.Constant) else elt.values[0].value
        assert isinstance(requirement, str), f"setup.py INSTALL_REQUIRES holds {requirement!r}, not a string"
        runtime.append(requirement)
    declared = _requirement_names(runtime)
    listed = _requirement_names((REPO / "requirements.txt").read_text().splitlines())
    missing = sorted(set(declared) - set(listed))
    assert not missing, f"requirements.txt lacks runtime requirements of setup.py: {missing}"
    differing = {n: (declared[n], listed[n]) for n in declared
                 if declared[n].replace(" ", "") != listed[n].replace(" ", "")}
    assert not differing, f"bounds differ between setup.py and requirements.txt: {differing}"


def test_version_flag_prints_the_package_version():
    out = subprocess.run([sys.executable, "-m", "vscl_rig.cli", "--version"], capture_output=True, text=True)
    assert out.returncode == 0
    assert out.stdout.strip() == f"vscl-rig {__version__}"


@pytest.mark.slow
def test_clean_venv_pip_install_of_a_fresh_clone_runs_modes(tmp_path):
    """``pip install .`` of a fresh clone (no requirements file) in a venv without our packages, then
    ``vscl-rig modes`` on a shipped plate: every import the command needs is a declared dependency.
    ``vscl_rig[ros]`` adds the ROS 2 wheels (the rig); the README's set-up installs everything."""
    if shutil.which("git") is None:
        pytest.skip("git is not installed")
    # the files a fresh clone of this work tree would have (tracked and new, not ignored), no requirements file
    clone = tmp_path / "clone"
    files = subprocess.run(["git", "ls-files", "-co", "--exclude-standard", "-z"], cwd=REPO, check=True,
                           capture_output=True).stdout.decode().split("\0")
    for rel in filter(None, files):
        if rel != "requirements.txt" and (REPO / rel).is_file():
            (clone / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(REPO / rel, clone / rel)
    env_dir = tmp_path / "venv"
    venv.EnvBuilder(with_pip=True, clear=True).create(env_dir)
    py = env_dir / "bin" / "python"
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    env["VSCL_RIG_CACHE"] = str(tmp_path / "cache")
    install = subprocess.run([str(py), "-m", "pip", "install", "-q", str(clone)], capture_output=True, text=True,
                             env=env, timeout=900)
    assert install.returncode == 0, install.stderr[-3000:]
    plate = clone / "config" / "plates" / "bkwd1.yaml"
    run = subprocess.run([str(env_dir / "bin" / "vscl-rig"), "modes", str(plate), "--json"], capture_output=True,
                         text=True, env=env, cwd=tmp_path, timeout=300)
    assert run.returncode == 0, run.stderr[-3000:]
    freqs = json.loads(run.stdout)["frequencies_hz"]
    assert freqs[0] == pytest.approx(20.97, rel=0.01)  # the README's bkwd1 first mode (paper: 20.99 Hz)
    # without the "ros" extra the physics works and the rig says what it needs, in one line
    up = subprocess.run([str(env_dir / "bin" / "vscl-rig"), "up", "--plate", str(plate)], capture_output=True,
                        text=True, env=env, cwd=tmp_path, timeout=120)
    assert up.returncode == 2 and "vscl_rig[ros]" in up.stderr and "Traceback" not in up.stderr, up.stderr
    version = subprocess.run([str(env_dir / "bin" / "vscl-rig"), "--version"], capture_output=True, text=True, env=env)
    assert version.stdout.strip() == f"vscl-rig {__version__}"
