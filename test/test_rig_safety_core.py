"""ROS-free logic behind lossless recording, host pauses, fault injection and the safe defaults
(vscl_rig/rig/core/{recording,time_policy,faults,safety,engagement}.py)."""

from __future__ import annotations

import json
import math
import threading
import time

import numpy as np
import pytest

from vscl_rig.errors import ConfigError
from vscl_rig.rig.core.engagement import Engagement
from vscl_rig.rig.core.faults import (
    ActuatorFaults,
    FaultJudge,
    SensorFaults,
    TunnelFaults,
    fault_outcomes,
    load_scenario,
    parse_fault,
    parse_fault_message,
)
from vscl_rig.rig.core.recording import (
    DuplicateFilter,
    PublishCounter,
    RecordQueue,
    WriterThread,
    decode_published,
    merge_published,
    message_accounting,
)
from vscl_rig.rig.core.safety import (
    AirspeedEnvelope,
    RefusalLog,
    check_actuator_command,
    check_setpoint,
    check_tip_force,
    check_tip_impulse,
    discovery_name,
    restrict_discovery,
)
from vscl_rig.rig.core.time_policy import PauseAccount
from vscl_rig.rig.core.timing import DeadlineClock
from vscl_rig.rig.core.tunnel_logic import AirspeedProfile, TunnelLogic


# ---------------------------------------------------------------------------------------- recording
def test_record_queue_is_bounded_and_counts_every_overflow():
    q = RecordQueue(capacity=5)
    accepted = [q.put("/a" if i % 2 else "/b", bytes([i]), i) for i in range(12)]
    assert accepted == [True] * 5 + [False] * 7
    assert q.dropped == 7 and q.overflow == {"/a": 4, "/b": 3} and q.high_water == 5
    assert [item[2] for item in q.take_batch(3, 0.0)] == [0, 1, 2]  # oldest first
    assert len(q) == 2 and q.put("/a", b"x", 99)


def test_writer_thread_writes_everything_in_order_across_batches_and_flushes():
    q = RecordQueue(capacity=100_000)
    written, flushes = [], []
    writer = WriterThread(q, lambda t, d, s: written.append(s), lambda: flushes.append(time.monotonic()),
                          flush_period_s=0.05, batch=100)
    writer.start()
    n = 20_000

    def produce():
        for i in range(n):
            q.put("/t", b"", i)

    producer = threading.Thread(target=produce)
    producer.start()
    producer.join()
    time.sleep(0.12)
    writer.stop()
    assert written == list(range(n)) and q.dropped == 0
    assert writer.batches >= n // 100 and writer.max_batch <= 100
    assert len(flushes) >= 2 and writer.error is None and not writer.alive


def test_writer_error_is_kept_not_raised_on_the_take_thread():
    q = RecordQueue(10)

    def broken(*_):
        raise OSError("disk full")

    w = WriterThread(q, broken, lambda: None, 0.05)
    w.start()
    q.put("/t", b"", 0)
    w.stop()
    assert isinstance(w.error, OSError)
    # what was taken but never written is a loss, also on a topic nobody reports published counts for
    assert q.put_count - w.written == 1
    _, lost = message_accounting({"/t": None}, {"/t": 0}, received=q.received)
    assert lost == 1


@pytest.mark.parametrize("storage", ["sqlite3", "mcap"])
def test_bag_created_on_one_thread_is_written_by_the_writer_thread(storage, tmp_path):
    """The recorder creates its bag on the take thread and writes it from the writer thread (sqlite3
    connections refuse that by default); every message reaches the bag."""
    from vscl_rig.analysis.bagio import IncrementalBagWriter, read_bag, typestore

    bag = IncrementalBagWriter(tmp_path / "bag", storage)
    bag.add_topic("/s", "std_msgs/msg/String")
    q = RecordQueue(1000)
    lock = threading.Lock()

    def write(topic, data, stamp_ns):
        with lock:
            bag.write(topic, data, stamp_ns)

    w = WriterThread(q, write, lambda: None, 0.01)
    w.start()
    store = typestore()
    cls = store.types["std_msgs/msg/String"]
    n = 300
    for i in range(n):
        q.put("/s", store.serialize_cdr(cls(data=str(i)), "std_msgs/msg/String"), i)
    w.stop()
    assert w.error is None and w.written == n
    bag.close()
    contents = read_bag(tmp_path / "bag")
    assert [m.data for _, m in contents.messages("/s")] == [str(i) for i in range(n)]


def test_duplicate_filter_drops_byte_identical_repeats_on_data_topics_only():
    f = DuplicateFilter(["/plant/state"])
    seq = [("/plant/state", b"s0"), ("/plant/state", b"s0"), ("/plant/state", b"s0"), ("/plant/state", b"s1"),
           ("/diagnostics", b"d"), ("/diagnostics", b"d")]
    kept = [t for t, d in seq if not f.is_duplicate(t, d)]
    assert kept == ["/plant/state", "/plant/state", "/diagnostics", "/diagnostics"]
    assert f.dropped == {"/plant/state": 2}


def test_publish_counts_round_trip_and_accounting():
    c = PublishCounter()
    for _ in range(3):
        c.count("/plant/state")
    c.count("/diagnostics")
    assert decode_published(c.encoded()) == {"/plant/state": 3, "/diagnostics": 1}
    assert decode_published("not json") == {} and decode_published(None) == {}
    merged = merge_published([{"/diagnostics": 2, "/a": 5}, {"/diagnostics": 3}])
    assert merged == {"/diagnostics": 5, "/a": 5}
    table, lost = message_accounting({"/a": 5, "/diagnostics": 5, "/user": None},
                                     {"/a": 3, "/diagnostics": 6, "/user": 2})
    assert lost == 2  # /a lost 2; /diagnostics recorded more (counts as 0); /user has no count
    assert table["/user"] == {"published": None, "recorded": 2}
    # a topic without published counts: what the recorder took and did not write is lost
    _, lost = message_accounting({"/user": None}, {"/user": 2}, received={"/user": 5})
    assert lost == 3


# ---------------------------------------------------------------------------------------- host pauses
def _simulate(policy: str, pause_at: int, pause_steps: int, wall_steps: int = 300) -> tuple[PauseAccount, int]:
    """A plant loop on a fake clock for ``wall_steps`` periods of wall time, with a host pause of
    ``pause_steps`` periods at step ``pause_at``; returns the account and the steps integrated."""
    period = 1_000_000
    clock = DeadlineClock(period, 0)
    account = PauseAccount(policy, period)
    now = 0
    paused = False
    while True:
        deadline = clock.next_deadline_ns()
        now = max(now, deadline)
        if clock.steps_done >= pause_at and not paused:
            paused = True
            now += pause_steps * period  # the host stops this process
        if now > wall_steps * period:
            return account, clock.steps_done
        due = clock.due_steps(now)
        n, shift = account.steps_after_wake(due, now - deadline)
        clock.shift(shift)
        clock.advance(n)


def test_catch_up_integrates_the_missed_steps_and_stays_on_wall_time():
    account, integrated = _simulate("catch_up", 50, 200)
    assert integrated == 300 and account.slipped_ns == 0  # simulation time is wall time
    assert account.longest_pause_ns == 200 * 1_000_000


def test_slip_pauses_simulation_time_with_the_host():
    account, integrated = _simulate("slip", 50, 200)
    assert integrated == 100  # 300 periods of wall time, 200 of them paused
    assert account.slipped_ns == 200 * 1_000_000 and account.slips == 1
    s = account.summary(integrated * 1_000_000, 300 * 1_000_000)
    assert s["time_policy"] == "slip" and s["real_time_factor"] == pytest.approx(1 / 3)
    assert s["longest_pause_s"] == pytest.approx(0.2) and s["slipped_s"] == pytest.approx(0.2)


def test_slip_wait_for_a_late_command_is_counted():
    a = PauseAccount("slip", 1_000_000)
    assert a.waited(3_000_000, timed_out=False) == 3_000_000
    a.waited(500_000_000, timed_out=True)
    assert a.slipped_ns == 503_000_000 and a.wait_timeouts == 1 and a.longest_pause_ns == 500_000_000
    with pytest.raises(ValueError, match="time_policy"):
        PauseAccount("pause", 1)


# ---------------------------------------------------------------------------------------- faults
def test_fault_validation_names_the_field_and_value(tmp_path):
    with pytest.raises(ConfigError, match=r"kind='sensor_bogus'"):
        parse_fault({"kind": "sensor_bogus", "at_s": 1.0})
    with pytest.raises(ConfigError, match=r"needs \['bias_v'\]"):
        parse_fault({"kind": "sensor_bias", "at_s": 1.0})
    with pytest.raises(ConfigError, match=r"bias_v=nan"):
        parse_fault({"kind": "sensor_bias", "at_s": 1.0, "bias_v": math.nan})
    with pytest.raises(ConfigError, match=r"duration_s=-1"):
        parse_fault({"kind": "actuator_lost", "at_s": 1.0, "duration_s": -1})
    with pytest.raises(ConfigError, match=r"unknown field"):
        parse_fault({"kind": "actuator_lost", "at_s": 1.0, "volts": 3})
    with pytest.raises(ConfigError, match=r"not in lockstep"):
        parse_fault({"kind": "sensor_dropout", "at_s": 1.0, "mode": "silent"}, lockstep=True)
    with pytest.raises(ConfigError, match=r"not JSON"):
        parse_fault_message("{kind: x", 1)
    path = tmp_path / "f.yaml"
    path.write_text("faults:\n  - {kind: tunnel_gust, delta_m_s: 5.0}\n")
    with pytest.raises(ConfigError, match=r"faults\[0\]\.at_s: required"):
        load_scenario(path)
    path.write_text("faults: [\n")
    with pytest.raises(ConfigError, match="not valid YAML") as info:
        load_scenario(path)
    assert "\n" not in str(info.value)
    path.write_text("faults:\n  - {kind: tunnel_gust, at_s: 1, delta_m_s: 5.0, id: g}\n"
                    "  - {kind: setpoint, at_s: 2, value_m_s: 100, id: g}\n")
    with pytest.raises(ConfigError, match="unique"):
        load_scenario(path)


def test_sensor_faults_on_simulation_time():
    faults = [parse_fault({"kind": "sensor_bias", "at_s": 0.010, "duration_s": 0.005, "bias_v": 2.0, "id": "b"}),
              parse_fault({"kind": "sensor_stuck", "at_s": 0.020, "duration_s": 0.005, "sensor": 1, "id": "s"}),
              parse_fault({"kind": "sensor_dropout", "at_s": 0.030, "duration_s": 0.002, "id": "d"})]
    sf = SensorFaults(faults, n_sensors=2)
    rows, events = [], []
    for k in range(40):
        t = k * 1e-3
        events += sf.advance(t)
        y = np.array([float(k), -float(k)])
        rows.append(sf.apply(y, noise_v=np.array([0.01, 0.02])))
    out = np.array(rows)
    np.testing.assert_allclose(out[10:15], np.array([[k + 2.0, -k + 2.0] for k in range(10, 15)]))
    np.testing.assert_allclose(out[15], [15.0, -15.0])  # the bias has ended
    np.testing.assert_allclose(out[20:25, 0], 19.0)  # stuck at the value when it started (sensor 1 only)
    np.testing.assert_allclose(out[20:25, 1], -np.arange(20, 25))
    np.testing.assert_allclose(out[30:32], [[0.01, 0.02]] * 2)  # signal lost: noise only
    assert [(e["id"], e["event"]) for e in events] == [("b", "fault_start"), ("b", "fault_end"),
                                                        ("s", "fault_start"), ("s", "fault_end"),
                                                        ("d", "fault_start"), ("d", "fault_end")]


def test_actuator_faults():
    af = ActuatorFaults([parse_fault({"kind": "actuator_saturation", "at_s": 0.0, "limit_v": 50.0, "id": "sat"}),
                         parse_fault({"kind": "actuator_lost", "at_s": 0.002, "duration_s": 0.001, "actuator": 2,
                                      "id": "lost"}),
                         parse_fault({"kind": "actuator_stuck", "at_s": 0.004, "id": "stuck"})], n_actuators=2)
    seq = []
    for k, v in enumerate([[10, 20], [100, -200], [30, 40], [1, 2], [7, 8], [9, 9]]):
        af.advance(k * 1e-3)
        seq.append(af.apply(np.array(v, float)).tolist())
    assert seq[0] == [10, 20] and seq[1] == [50, -50]  # saturated at the lower limit
    assert seq[2] == [30, 0]  # patch 2 lost: zero authority
    assert seq[3] == [1, 2]
    assert seq[4] == [1, 2] and seq[5] == [1, 2]  # stuck at the voltage applied when it started


def test_tunnel_faults_and_judge_outcomes():
    tf = TunnelFaults([parse_fault({"kind": "tunnel_gust", "at_s": 1.0, "duration_s": 0.5, "delta_m_s": 8.0}),
                       parse_fault({"kind": "setpoint", "at_s": 2.0, "value_m_s": 999.0})])
    tf.advance(0.5)
    assert tf.gust_m_s() == 0.0
    tf.advance(1.2)
    assert tf.gust_m_s() == 8.0
    tf.advance(2.0)
    assert tf.gust_m_s() == 0.0 and [v for _, v in tf.setpoints] == [999.0]

    judge = FaultJudge(settle_s=1.0, recovered_floor_m=0.5e-3)
    start = {"event": "fault_start", "id": "a", "kind": "actuator_lost", "t_s": 1.0}
    assert judge.on_event(start, amplitude_m=0.2e-3) == []
    judge.on_event({"event": "fault_end", "id": "a", "t_s": 1.5}, 3e-3)
    assert judge.update(1.6, 3e-3, tripped=False) == []  # within its transient
    out = judge.update(1.8, 0.3e-3, tripped=False)
    assert out[0]["outcome"] == "recovered"
    assert (out[0]["start_s"], out[0]["end_s"]) == (1.0, 1.5)  # the judge's view, for a reader that missed them
    judge.on_event({"event": "fault_start", "id": "b", "kind": "actuator_lost", "t_s": 2.0}, 0.2e-3)
    assert judge.update(3.0, 5e-3, tripped=True)[0]["outcome"] == "tripped"
    judge.on_event({"event": "fault_start", "id": "c", "kind": "setpoint", "t_s": 4.0}, 0.2e-3)
    assert judge.on_event({"event": "refused", "id": "c", "t_s": 4.0, "reason": "x"}, 0.2e-3)[0]["outcome"] == "held"
    judge.on_event({"event": "fault_start", "id": "d", "kind": "sensor_bias", "t_s": 5.0}, 0.2e-3)
    judge.on_event({"event": "fault_end", "id": "d", "t_s": 5.1}, 0.2e-3)
    assert judge.update(6.2, 4e-3, tripped=False)[0]["outcome"] == "not_recovered"
    judge.on_event({"event": "fault_start", "id": "e", "kind": "sensor_bias", "t_s": 7.0}, 0.2e-3)
    assert judge.finish(7.5, tripped=False)[0]["outcome"] == "unresolved"
    assert judge.outcomes == {"a": "recovered", "b": "tripped", "c": "held", "d": "not_recovered",
                              "e": "unresolved"}


def test_engagement_ramps_the_authority_in():
    e = Engagement(warmup_s=0.05, ramp_s=0.1)
    assert e.authority(3.0) == 1.0 and not e.engaging
    e.restart(3.0)
    a = [e.authority(3.0 + k * 0.01) for k in range(18)]
    assert a[:5] == [0.0] * 5 and a[-1] == 1.0 and not e.engaging
    assert np.all(np.diff(a) >= -1e-12) and max(np.diff(a)) <= 0.1 + 1e-9  # no jump


def test_observer_authority_scales_the_command_and_the_observer_uses_it():
    from rig_fixtures import build_synthetic_model

    from vscl_rig.model.control.observer import ObserverController

    model = build_synthetic_model()
    assert model.schedule is not None, "the synthetic model has no controller schedule"
    full = ObserverController(model.schedule)
    half = ObserverController(model.schedule)
    y = np.full(model.n_sensors, 0.5)
    u_full = full.command_after(0, y, 220.0, 1_000_000)
    u_half = half.command_after(0, y, 220.0, 1_000_000, authority=0.5)
    np.testing.assert_allclose(u_half, 0.5 * u_full)
    # next sample: the observer propagated with what was actually commanded, so the estimates differ
    assert not np.allclose(full.command_after(1_000_000, y, 220.0, 1_000_000),
                           half.command_after(1_000_000, y, 220.0, 1_000_000))


# ---------------------------------------------------------------------------------------- safety
def _refusal(reason: str | None) -> str:
    """The reason a check gave for refusing (a check that accepted gives None: the test fails here)."""
    assert reason is not None, "accepted where a refusal was expected"
    return reason


def test_envelope_refuses_beyond_verified_and_open_loop_above_flutter():
    env = AirspeedEnvelope(400.0, verified_max_m_s=240.0, flutter_speed_m_s=198.5)
    assert env.check(230.0, controller_enabled=True) is None
    assert "verified closed-loop range" in _refusal(env.check(250.0, True))
    assert "open-loop flutter speed" in _refusal(env.check(210.0, False))
    assert env.check(190.0, False) is None
    assert "negative" in _refusal(env.check(-1.0, True)) and "finite" in _refusal(env.check(math.nan, True))
    assert "max_airspeed_m_s" in _refusal(env.check(500.0, True))
    assert env.limit_m_s(True) == 240.0 and env.limit_m_s(False) == 198.5
    beyond = AirspeedEnvelope(400.0, 240.0, 198.5, allow_beyond_verified=True)
    assert beyond.check(300.0, True) is None and beyond.check(300.0, False) is not None
    assert beyond.limit_m_s(True) == 400.0
    ol = AirspeedEnvelope(400.0, 240.0, 198.5, allow_open_loop_above_flutter=True)
    assert ol.check(220.0, False) is None and ol.check(250.0, False) is not None
    for v in np.linspace(0, 450, 91):  # limit_m_s is the edge of check
        for enabled in (True, False):
            for e in (env, beyond, ol):
                assert (e.check(v, enabled) is None) == (v <= e.limit_m_s(enabled)), (v, enabled)
    assert AirspeedEnvelope(400.0).check(399.0, False) is None  # no model: only the hard limit


def test_tunnel_holds_a_profile_at_the_envelope_limit():
    profile = AirspeedProfile(190.0, [{"ramp": {"to_m_s": 230.0, "rate_m_s2": 10.0}}])
    tl = TunnelLogic(profile)
    tl.envelope_limit_m_s = 198.5
    speeds = [tl.update(0.5 * k) for k in range(6)]
    assert max(speeds) == 198.5 and tl.envelope_held and "envelope" in tl.last_message


def test_command_checks():
    assert check_setpoint(math.inf) and check_setpoint(-3.0) and check_setpoint(100.0) is None
    assert check_tip_force((0, 0, 5.0), (0, 0, 0), "", 1000.0) is None
    assert "frame_id" in _refusal(check_tip_force((0, 0, 5.0), (0, 0, 0), "map", 1000.0))
    assert "max_tip_force_n" in _refusal(check_tip_force((0, 0, 1e6), (0, 0, 0), "tip", 1000.0))
    assert "not finite" in _refusal(check_tip_force((0, 0, math.nan), (0, 0, 0), "", 1000.0))
    assert "force.z" in _refusal(check_tip_force((3.0, 0, 0), (0, 0, 0), "", 1000.0))
    assert "not finite" in _refusal(check_tip_impulse((0, 0, math.inf), "", 10.0))
    assert check_tip_impulse((0, 0, 0.1), "", 10.0) is None and check_tip_impulse((0, 0, 11), "", 10.0)
    assert check_actuator_command(np.array([10.0, -20.0]), 2, 1000.0) is None
    assert "actuators" in _refusal(check_actuator_command(np.array([1.0]), 2, 1000.0))
    assert "amplifier limit" in _refusal(check_actuator_command(np.array([1e5, 0.0]), 2, 1000.0))
    assert "not finite" in _refusal(check_actuator_command(np.array([math.nan, 0.0]), 2, 1000.0))
    log = RefusalLog(events_per_s=2.0)
    reports = [log.refuse("/t", "bad", now_s=0.0) for _ in range(5)]
    assert reports == [True, True, False, False, False] and log.total == 5
    assert log.refuse("/t", "bad", now_s=1.0)  # the budget refills


def test_discovery_defaults_to_localhost():
    env: dict[str, str] = {}
    assert restrict_discovery(env) == "LOCALHOST" and env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    env = {"ROS_AUTOMATIC_DISCOVERY_RANGE": "subnet"}
    assert restrict_discovery(env) == "SUBNET"
    assert discovery_name("LOCALHOST") == "localhost" and discovery_name("SUBNET") == "network"


def test_fault_json_round_trip():
    f = parse_fault({"kind": "actuator_saturation", "at_s": 1.5, "duration_s": 0.5, "limit_v": 20, "id": "x"})
    assert parse_fault(json.loads(f.to_json())) == f


def test_launcher_children_discover_on_this_host_unless_network():
    from vscl_rig.rig.launcher import child_environment

    assert child_environment()["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert child_environment(network=True)["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SUBNET"


def test_restart_supervisor_starts_a_controller_again_that_never_engaged():
    from vscl_rig.rig.core.faults import RestartSupervisor

    sup = RestartSupervisor(engage_timeout_s=20.0, max_attempts=3)
    sup.started("r1", now=100.0)
    assert sup.overdue(119.9) == []  # not yet late
    assert sup.overdue(120.0) == [("r1", 1, True)]  # late: start it again
    assert sup.waiting == {} and sup.retries == 1
    sup.started("r1", now=120.5, attempt=2)
    sup.engaged("r1")  # the second start engaged: nothing more to do
    assert sup.overdue(500.0) == [] and sup.given_up == []
    # a third start that does not engage either is the last: given up, not started again
    sup.started("r2", now=0.0, attempt=3)
    assert sup.overdue(25.0) == [("r2", 3, False)] and sup.given_up == ["r2"] and sup.overdue(99.0) == []
    # killed by the next restart before it engaged: no longer watched
    sup.started("r3", now=0.0)
    sup.abandon("r3")
    assert sup.overdue(99.0) == []
    with pytest.raises(ValueError, match="engage_timeout_s"):
        RestartSupervisor(engage_timeout_s=0.0)
    with pytest.raises(ValueError, match="max_attempts"):
        RestartSupervisor(max_attempts=0)


def test_the_run_summary_takes_a_fault_end_it_missed_from_the_outcome_event():
    """A restarted controller killed again within a second: the launcher's monitor may never match it
    and miss its fault_end, while the tunnel (which judged the fault) had it."""
    events = [{"event": "fault_start", "id": "r1", "kind": "controller_restart", "t_s": 5.469},
              {"event": "outcome", "id": "r1", "kind": "controller_restart", "outcome": "recovered",
               "t_s": 13.687, "start_s": 5.469, "end_s": 12.579},
              {"event": "fault_start", "id": "r2", "kind": "controller_restart", "t_s": 13.662},
              {"event": "fault_end", "id": "r2", "kind": "controller_restart", "t_s": 20.1},
              {"event": "outcome", "id": "r2", "kind": "controller_restart", "outcome": "recovered",
               "t_s": 20.4, "start_s": 13.662, "end_s": 20.1}]
    faults = fault_outcomes(events)  # what RigLauncher's run summary reports as "faults"
    assert faults["r1"] == {"kind": "controller_restart", "outcome": "recovered", "start_s": 5.469, "end_s": 12.579}
    assert faults["r2"]["end_s"] == 20.1
