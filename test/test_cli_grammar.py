"""One command-line grammar: the plate given the same way everywhere, the same flags on every subcommand,
and `vscl-rig up` checking every input before the first process starts (no ROS process is started here)."""

from __future__ import annotations

import dataclasses
import subprocess
import sys

import numpy as np
import pytest
import yaml
from conftest import PLATES, REPO

from vscl_rig.errors import ConfigError, InputError
from vscl_rig.model.config import config_sha256, load_plate, resolve_plate

SUBCOMMANDS = ["modes", "flutter", "transient", "control", "build", "up", "analyze"]
FIGURES = ["modes", "flutter", "transient", "control", "analyze"]


def _cli(*args, timeout=300):
    return subprocess.run([sys.executable, "-m", "vscl_rig.cli", *map(str, args)], capture_output=True, text=True,
                          cwd=REPO, timeout=timeout)


def _one_line_exit_2(proc, *needles):
    assert proc.returncode == 2, (proc.returncode, proc.stderr)
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    for needle in needles:
        assert needle in lines[0], lines[0]
    return lines[0]


# ------------------------------------------------------------------------------------------ plates
def test_plate_by_name_or_path(tmp_path):
    assert resolve_plate("bkwd1") == PLATES / "bkwd1.yaml"
    assert resolve_plate(str(PLATES / "frwd2.yaml")) == PLATES / "frwd2.yaml"
    copy = tmp_path / "my plate.yaml"
    copy.write_text((PLATES / "bkwd1.yaml").read_text())
    assert load_plate(str(copy)).name == "bkwd1"
    with pytest.raises(ConfigError, match=r"did you mean 'swept30_bkwd'"):
        resolve_plate("swept30_bkw")
    with pytest.raises(ConfigError, match="no such file"):
        resolve_plate(str(tmp_path / "some" / "path.yaml"))  # never 'path.yaml.yaml'


def test_shipped_configs_found_in_an_installed_share_dir(tmp_path, monkeypatch):
    """A non-editable install has no config/ beside the package: the configs come from
    <prefix>/share/vscl_rig/config (setup.py's data_files), wherever the working directory is."""
    import shutil

    import vscl_rig.model.config as cfg

    share = tmp_path / "prefix" / "share" / "vscl_rig" / "config"
    for sub in ("plates", "nodes", "profiles"):
        shutil.copytree(REPO / "config" / sub, share / sub)
    monkeypatch.setattr(cfg, "SOURCE_CONFIG_DIR", tmp_path / "no-source-tree")
    monkeypatch.setattr(sys, "prefix", str(tmp_path / "prefix"))
    monkeypatch.chdir(tmp_path)
    assert cfg.shipped_config_dir() == share
    assert cfg.resolve_plate("bkwd2") == share / "plates" / "bkwd2.yaml"
    from vscl_rig.rig.launcher import config_dir

    assert config_dir() == share  # the launcher asks the same owner


@pytest.mark.parametrize("command", SUBCOMMANDS)
def test_every_subcommand_has_json_quiet_and_plate_grammar(command):
    proc = _cli(command, "--help", timeout=120)
    assert proc.returncode == 0, proc.stderr
    text = " ".join(proc.stdout.split())
    for flag in ("--json", "--quiet"):
        assert flag in text
    assert "print" in text.rsplit("--json", 1)[1][:80]  # with a help text
    if command in FIGURES:
        assert "--plot DIR" in text
    if command not in ("analyze",):
        assert "a shipped name (" in text and "bkwd1" in text and "path of a plate config YAML" in text


def test_help_states_each_default_once():
    """No option's help repeats its default (argparse's ArgumentDefaultsHelpFormatter beside our own text)."""
    import argparse

    from vscl_rig.cli import build_parser

    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    for name, parser in sub.choices.items():
        assert parser.formatter_class is not argparse.ArgumentDefaultsHelpFormatter, name
        for action in parser._actions:
            assert (action.help or "").count("default") <= 1, (name, action.dest, action.help)


def test_sigma_defaults_defined_once():
    from vscl_rig.model.build import BuildOptions
    from vscl_rig.model.defaults import RIG_SIGMA_1_S, TRANSIENT_SIGMA_1_S

    assert BuildOptions().sigma == RIG_SIGMA_1_S
    for command, value in (("build", RIG_SIGMA_1_S), ("control", RIG_SIGMA_1_S), ("transient", TRANSIENT_SIGMA_1_S)):
        text = " ".join(_cli(command, "--help", timeout=120).stdout.split())
        assert f"(default {value:g}" in text.split("--sigma", 1)[1], command


def test_control_voltage_on_a_plate_without_patches_is_one_line():
    _one_line_exit_2(_cli("control", PLATES / "swept30_bkwd.yaml", "--speed", "200", "--input", "voltage"),
                     "no actuator patch", "--input modal")


# ------------------------------------------------------------------------------------------ up: before start
def _fake_model(path, plate="bkwd1", lowest_m_s=30.0, config=None):
    """A tiny but valid model file carrying a plate's name and config hash (no FE/DLM run)."""
    from vscl_rig.model.aeroelastic.modal import ModalModel
    from vscl_rig.model.aeroelastic.plant import PlantModel
    from vscl_rig.model.config import config_yaml
    from vscl_rig.model.modelfile import save_plant_model

    config = config or load_plate(plate)
    modal = ModalModel(modal_stiffness=np.array([[(20 * np.pi) ** 2]]), actuator_input=np.array([[1.0]]),
                       sensor_output=np.array([[1.0]]), tip_force_input=np.array([1.0]),
                       tip_displacement_row=np.array([1.0]), name=config.name)
    model = PlantModel(
        modal=modal, frequencies_hz=np.array([10.0]), tip_position_m=np.array([0.3, 0.6]), air_density_kg_m3=1.225,
        reference_chord_m=0.3, mach=0.5, k_table=np.array([0.0, 1.0]), qhh_table=np.zeros((2, 1, 1), complex),
        lag_roots=np.array([0.2]), rfa_coeffs=np.zeros((4, 1, 1)), airspeed_range_m_s=(lowest_m_s, 320.0),
        config_yaml=config_yaml(config), config_sha256=config_sha256(config))
    save_plant_model(model, path)
    return model


def _profile(tmp_path, rate):
    path = tmp_path / "profile.yaml"
    path.write_text(yaml.safe_dump({"initial_airspeed_m_s": 150.0,
                                    "segments": [{"ramp": {"to_m_s": 200.0, "rate_m_s2": rate}}]}))
    return path


UP_CASES = {
    "misspelt parameter": (["--param", "plant.rate_hzz=500"], ["plant.rate_hzz", "did you mean 'rate_hz'"]),
    "unknown node": (["--param", "plnt.rate_hz=500"], ["unknown node 'plnt'", "did you mean 'plant'"]),
    "bad value": (["--param", "tunnel.trip_amplitude_m=-1"], ["tunnel.trip_amplitude_m=-1", "must be > 0"]),
    "wrong type": (["--param", "sensor.noise_rms_v=loud"], ["sensor.noise_rms_v", "expected a float"]),
    "negative ramp rate": (["--profile", "{profile}"], ["profile.yaml", "segments.0.ramp.rate_m_s2", "-2.0"]),
    "existing record folder": (["--record", "{tmp}"], ["--record", "already exists"]),
    "missing model file": (["--model", "{tmp}/nope.npz"], ["nope.npz", "does not exist"]),
    "plate and model disagree": (["--plate", "frwd1", "--model", "{model}"],
                                 ["built from plate 'bkwd1'", "not from --plate 'frwd1'"]),
    "profile and no-profile": (["--profile", "ramp_150_220", "--no-profile"], ["give one of them"]),
    "pulses closer than 4 widths": (["--excitation-pulses", "500",
                                     "--param", "controller.excitation_pulse_period_s=0.01"],
                                    ["excitation_pulse_period_s=0.01", "at least 4 pulse widths"]),
    "tip pulses narrower than a step": (["--tip-excitation-pulses", "10",
                                         "--param", "plant.tip_excitation_pulse_width_s=0.0001"],
                                        ["plant parameter tip_excitation_pulse_width_s=0.0001",
                                         "at least one sample"]),
}


@pytest.mark.parametrize("case", list(UP_CASES))
def test_up_refuses_bad_input_before_anything_starts(tmp_path, case):
    """One line naming the parameter/file and the value, exit 2, on stderr also with --quiet; nothing
    starts (the run would print progress and node logs; a node would need seconds to come up)."""
    pytest.importorskip("rclpy")
    args, needles = UP_CASES[case]
    model = tmp_path / "bkwd1.npz"
    _fake_model(model)
    fill = {"profile": _profile(tmp_path, -2.0), "tmp": tmp_path, "model": model}
    args = [a.format(**{k: str(v) for k, v in fill.items()}) for a in args]
    if "--model" not in args:
        args += ["--model", str(model)]
    proc = _cli("up", "--quiet", "--log-dir", tmp_path / "logs", *args, timeout=120)
    _one_line_exit_2(proc, *needles)
    assert not (tmp_path / "logs").exists()  # the launcher never got as far as the nodes' logs


def test_up_rebuilds_its_model_when_the_plate_config_changes(tmp_path, monkeypatch):
    """MODEL_DIR/<plate>.npz is reused while its embedded config hash matches the plate, rebuilt when not."""
    import argparse

    import vscl_rig.model.build as build
    from vscl_rig.cli import up

    built = []

    def fake_build(config, options=None, progress=None):
        built.append(config.name)
        _fake_model(tmp_path / "scratch.npz", config=config)
        from vscl_rig.model.modelfile import load_plant_model

        return load_plant_model(tmp_path / "scratch.npz")

    monkeypatch.setattr(build, "build_plant_model", fake_build)
    args = argparse.Namespace(plate="bkwd1", model=None, model_dir=str(tmp_path))
    assert up._model_file(args, quiet=True) == str(tmp_path / "bkwd1.npz") and built == ["bkwd1"]
    up._model_file(args, quiet=True)
    assert built == ["bkwd1"]  # same hash: not rebuilt (whatever the file times)
    stale = yaml.safe_load((PLATES / "bkwd1.yaml").read_text())
    stale["aero"]["mach"] = 0.4
    plate = tmp_path / "bkwd1_edited.yaml"
    plate.write_text(yaml.safe_dump(stale))
    args.plate = str(plate)
    up._model_file(args, quiet=True)
    assert built == ["bkwd1", "bkwd1"]  # the config changed: rebuilt
    args.plate, args.model = "bkwd1", str(tmp_path / "bkwd1.npz")  # built from the edited config
    with pytest.raises(InputError, match="another version of its config"):
        up._model_file(args, quiet=True)


def test_launcher_defaults_from_the_plate_and_the_model(tmp_path):
    """The tunnel's trip comes from the plate's tip_amplitude_trip_m; set-point mode starts at the model's
    lowest airspeed unless the tunnel is given one; --param wins over both."""
    from vscl_rig.rig.launcher import LaunchOptions, RigLauncher

    model = tmp_path / "m.npz"
    _fake_model(model, lowest_m_s=40.0)
    plate_trip = load_plate("bkwd1").tip_amplitude_trip_m
    launcher = RigLauncher(LaunchOptions(model_file=str(model), log_dir=str(tmp_path / "logs")))
    tunnel = launcher.node_parameters("tunnel")
    assert tunnel["trip_amplitude_m"] == plate_trip
    assert tunnel["initial_airspeed_m_s"] == 40.0
    assert launcher.setpoint_start() == (40.0, "the model's lowest airspeed")
    over = RigLauncher(LaunchOptions(model_file=str(model), log_dir=str(tmp_path / "logs2"),
                                     overrides={"tunnel": {"trip_amplitude_m": 0.005, "initial_airspeed_m_s": 120.0}}))
    assert over.node_parameters("tunnel")["trip_amplitude_m"] == 0.005
    assert over.setpoint_start()[0] == 120.0
    with_profile = RigLauncher(LaunchOptions(model_file=str(model), log_dir=str(tmp_path / "logs3"),
                                             profile_file=str(REPO / "config/profiles/ramp_150_220.yaml")))
    assert "initial_airspeed_m_s" not in with_profile.node_parameters("tunnel")
    # lockstep with the monitor: the tunnel waits for the monitor's updates, the plant as long for the tunnel
    synced = RigLauncher(LaunchOptions(model_file=str(model), log_dir=str(tmp_path / "logs4"), lockstep=True,
                                       monitor=True))
    assert synced.node_parameters("tunnel")["monitor_sync_step_s"] == 0.5  # the monitor's step_s
    assert synced.node_parameters("plant")["lockstep_timeout_s"] == 30.0 + 5.0
    assert "monitor_sync_step_s" not in RigLauncher(LaunchOptions(
        model_file=str(model), log_dir=str(tmp_path / "logs5"), monitor=True)).node_parameters("tunnel")
    # recording: every start-gated node waits for the recorder by name (a bridge or the monitor, also
    # subscribers, must not open the gate before it); without a recorder there is nothing to wait for
    recording = RigLauncher(LaunchOptions(model_file=str(model), log_dir=str(tmp_path / "logs6"), lockstep=True,
                                          monitor=True, record_bag=str(tmp_path / "bag")))
    # in lockstep the monitor must also have subscribed where it listens before the first step (the
    # tunnel waits for its first window: a monitor that missed every sample stalled the run 30 s)
    in_lockstep = {"plant": "monitor@/plant/tip_displacement", "sensor": "monitor", "tunnel": "monitor"}
    for node in ("plant", "sensor", "controller", "tunnel"):
        both = ",".join(["recorder"] + ([in_lockstep[node]] if node in in_lockstep else []))
        assert recording.node_parameters(node)["start_required_subscribers"] == both, node
        assert synced.node_parameters(node).get("start_required_subscribers") == in_lockstep.get(node), node
    free_running = RigLauncher(LaunchOptions(model_file=str(model), log_dir=str(tmp_path / "logs7"), monitor=True))
    for node in ("plant", "sensor", "controller", "tunnel"):  # real time: a late monitor only misses samples
        assert "start_required_subscribers" not in free_running.node_parameters(node), node
    tip_only = RigLauncher(LaunchOptions(model_file=str(model), log_dir=str(tmp_path / "logs8"), lockstep=True,
                                         monitor=True, overrides={"monitor": {"use_sensor": False}}))
    assert "start_required_subscribers" not in tip_only.node_parameters("sensor")


def test_required_subscribers_by_topic():
    from vscl_rig.rig.core.params import START_REQUIRED_SUBSCRIBERS
    from vscl_rig.rig.core.startup import required_subscribers

    entries = ["recorder", "monitor@/plant/tip_displacement"]
    assert required_subscribers(entries, "/plant/tip_displacement") == {"recorder", "monitor"}
    assert required_subscribers(entries, "/plant/state") == {"recorder"}
    assert required_subscribers([], "/plant/state") == set()
    check = START_REQUIRED_SUBSCRIBERS.check
    assert check is not None, "start_required_subscribers has no check"
    assert check("recorder,monitor@/plant/tip_displacement") is None
    problem = check("monitor@plant")
    assert problem is not None and "name@/topic" in problem
    assert check("recorder,,monitor") is not None


def test_plant_model_structural_damping_enters_the_state_matrix(tmp_path):
    from vscl_rig.model.modelfile import load_plant_model, save_plant_model

    model = dataclasses.replace(_fake_model(tmp_path / "a.npz"), structural_damping=np.array([[0.02 * 20 * np.pi]]))
    save_plant_model(model, tmp_path / "b.npz")
    undamped, damped = load_plant_model(tmp_path / "a.npz"), load_plant_model(tmp_path / "b.npz")
    diff = damped.state_matrix(100.0) - undamped.state_matrix(100.0)
    assert diff[1, 1] == pytest.approx(-0.02 * 20 * np.pi) and np.count_nonzero(diff) == 1
