"""ROS-free pieces of the rig nodes: start-up gate, lockstep wait, latency tracker, controller backlog,
the /diagnostics schema and the /rig/config keys."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from vscl_rig.rig.core import diagnostics as D
from vscl_rig.rig.core.controller_law import SampleBacklog
from vscl_rig.rig.core.lockstep import LockstepWait
from vscl_rig.rig.core.rig_config import model_file_of, rig_config_json
from vscl_rig.rig.core.startup import AnswerGate, FirstStepResender
from vscl_rig.rig.core.timing import LatencyTracker, TimingStats


# ---------------------------------------------------------------------------------------- start-up
def test_answer_gate_waits_for_subscribers_then_stays_open():
    gate: AnswerGate[bytes] = AnswerGate()
    assert not gate.admit(False) and not gate.admit(False)
    assert gate.admit(True)
    assert gate.admit(False)  # once open, a subscriber leaving does not close it


def test_answer_gate_resends_the_same_answer_for_the_same_stamp_only():
    gate: AnswerGate[bytes] = AnswerGate()
    assert gate.resend(0) is None  # nothing answered yet
    gate.answered(0, b"first")
    assert gate.resend(0) == b"first"
    assert gate.resend(1_000_000) is None
    gate.answered(1_000_000, b"second")
    assert gate.resend(0) is None and gate.resend(1_000_000) == b"second"


def test_first_step_resender_period_and_the_moment_of_matching():
    r = FirstStepResender(start_s=10.0, period_s=0.1)
    assert not r.due(10.05, False, False)
    assert r.due(10.11, False, False)  # every period while not answered
    assert not r.due(10.15, False, False)
    assert r.due(10.16, True, False)  # once more when the subscribers have matched
    assert not r.due(10.17, True, False)
    assert r.due(10.30, True, False)
    assert not r.due(10.50, True, True)  # answers in: no more periodic re-sends


# ---------------------------------------------------------------------------------------- lockstep
def test_lockstep_wait_needs_both_inputs_and_the_subscribers():
    w = LockstepWait()
    s = w.check(0, None, None, subscribers_ok=False, waited_s=0.0, timeout_s=1.0)
    assert not s.ready and s.waiting_for == "command,airspeed,subscribers"
    s = w.check(0, 0, None, subscribers_ok=True, waited_s=0.5, timeout_s=1.0)
    assert not s.ready and s.waiting_for == "airspeed"
    s = w.check(0, 0, 0, subscribers_ok=True, waited_s=0.5, timeout_s=1.0)
    assert s.ready and s.waiting_for == "" and not (s.command_timed_out or s.airspeed_timed_out)
    s = w.check(2_000_000, 1_000_000, 2_000_000, subscribers_ok=True, waited_s=0.1, timeout_s=1.0)
    assert not s.ready and s.waiting_for == "command"  # a command stamped too early does not count


def test_lockstep_wait_declares_a_missing_input_absent_until_it_is_back():
    w = LockstepWait()
    # no timeout while the subscribers have not matched
    s = w.check(0, None, 0, subscribers_ok=False, waited_s=5.0, timeout_s=1.0)
    assert not s.ready and not s.command_timed_out
    s = w.check(0, None, 0, subscribers_ok=True, waited_s=1.5, timeout_s=1.0)
    assert s.ready and s.command_timed_out and not s.airspeed_timed_out and w.command_absent
    # while absent the plant does not wait for it, and the timeout is reported once
    s = w.check(1_000_000, None, 1_000_000, subscribers_ok=True, waited_s=0.0, timeout_s=1.0)
    assert s.ready and not s.command_timed_out
    # a command stamped late enough ends the absence
    s = w.check(2_000_000, 2_000_000, 2_000_000, subscribers_ok=True, waited_s=0.0, timeout_s=1.0)
    assert s.ready and not w.command_absent
    s = w.check(3_000_000, 2_000_000, 3_000_000, subscribers_ok=True, waited_s=0.0, timeout_s=1.0)
    assert not s.ready and s.waiting_for == "command"


# ---------------------------------------------------------------------------------------- latency
def test_latency_tracker_counts_each_step_once_and_skipped_ones_until_answered():
    stats = TimingStats()
    lat = LatencyTracker(stats, size=8)
    for k in range(4):
        lat.published(k, 1000 * k)
    lat.answered(0, 500)  # step 0 answered after 500 ns
    lat.answered(0, 900)  # a duplicate answer: not counted again
    assert stats.latency.total == 1 and stats.max_latency_ns == 500
    lat.answered(3, 5000)  # steps 1, 2 skipped by the controller: they count until this answer
    assert stats.latency.total == 4
    assert stats.max_latency_ns == 5000 - 1000  # step 1
    lat.answered(2, 9000)  # an older answer after a newer one records nothing
    assert stats.latency.total == 4


def test_latency_tracker_ring_drops_states_older_than_its_size():
    stats = TimingStats()
    lat = LatencyTracker(stats, size=4)
    for k in range(10):
        lat.published(k, k)
    lat.answered(9, 100)
    assert stats.latency.total == 4  # steps 6..9; older slots were overwritten


# ---------------------------------------------------------------------------------------- backlog
def test_backlog_real_time_publishes_only_the_newest_of_a_backlog():
    b = SampleBacklog(lockstep=False)
    for t in (1, 2, 3):
        assert b.is_new(t)
        b.push(t, np.array([float(t)]))
    assert not b.is_new(2)  # pending already
    out = []
    while (item := b.pop_ready(None)) is not None:
        out.append((item[0], item[2]))
    assert out == [(1, False), (2, False), (3, True)]
    assert b.skipped_commands == 2 and b.samples == 3 and b.last_stamp_ns == 3
    assert not b.is_new(3) and not b.is_new(2) and b.is_new(4)


def test_backlog_lockstep_waits_for_the_airspeed_and_answers_every_sample():
    b = SampleBacklog(lockstep=True)
    b.push(1, np.zeros(1))
    b.push(2, np.zeros(1))
    assert b.pop_ready(None) is None and b.pop_ready(0) is None  # no airspeed stamped >= 1 yet
    ready = b.pop_ready(1)
    assert ready is not None, "the sample stamped 1 is not ready at airspeed stamp 1"
    t, _, publish = ready
    assert t == 1 and publish
    assert b.pop_ready(1) is None
    ready = b.pop_ready(5)
    assert ready is not None, "the sample stamped 2 is not ready at airspeed stamp 5"
    t, _, publish = ready
    assert t == 2 and publish and b.skipped_commands == 0


# ---------------------------------------------------------------------------------------- schemas
def test_diagnostics_round_trip_by_schema():
    values = {"mode": "lockstep", "steps": 12, "sim_time_s": 0.012, "diverged": False,
              "actuator_voltage_v": [1.5, -2.0], "jitter_p50_us": float("nan"), "waiting_for": ""}
    pairs = D.encode_values(values)
    assert dict(pairs)["diverged"] == "false" and dict(pairs)["actuator_voltage_v"] == "[1.5, -2.0]"
    back = D.decode_values("plant", pairs)
    assert back["steps"] == 12 and isinstance(back["steps"], int)
    assert back["sim_time_s"] == 0.012 and back["diverged"] is False
    assert back["actuator_voltage_v"] == [1.5, -2.0] and math.isnan(back["jitter_p50_us"])
    assert back["mode"] == "lockstep" and back["waiting_for"] == ""
    assert D.finite_or_none(back["jitter_p50_us"]) is None


def test_diagnostics_none_unknown_and_damaged_values():
    pairs = D.encode_values({"trip_time_s": None, "tripped": True, "flux_capacitor": "yes please"})
    back = D.decode_values("tunnel", pairs)
    assert back["trip_time_s"] is None and back["tripped"] is True
    assert back["flux_capacitor"] == "yes please"  # outside the schema: a string
    assert "samples" not in D.decode_values("tunnel", [("samples", "many")])  # damaged: left out
    assert D.decode_values("tunnel", [("trip_airspeed_m_s", "None")])["trip_airspeed_m_s"] is None


def test_diagnostics_status_names():
    assert D.status_name("plant") == "vscl_rig/plant"
    assert D.node_of("vscl_rig/tunnel") == "tunnel" and D.node_of("other/tunnel") is None
    assert set(D.SCHEMAS) == {"plant", "sensor", "controller", "tunnel", "monitor"}


def test_rig_config_model_file_by_key():
    text = rig_config_json("/m/bkwd1.npz", "ab" * 32, plate="bkwd1", other_file="/x/y.npz")
    config = json.loads(text)
    assert model_file_of(config) == ("/m/bkwd1.npz", "ab" * 32)
    assert model_file_of({"plant_parameters": {"model_file": "/a.npz"}}) == (None, None)
    assert model_file_of(None) == (None, None)


@pytest.mark.parametrize("text,kind,value", [("3", int, 3), ("3.0", float, 3.0), ("true", bool, True),
                                             ("", float, None), ("[]", list, [])])
def test_decode_value_types(text, kind, value):
    assert D.decode_value(text, kind) == value
