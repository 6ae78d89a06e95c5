"""Tunnel node (``vscl-rig-tunnel``): airspeed from a ramp profile or set-points, and the safety trip.

Thin shell over :class:`vscl_rig.rig.core.tunnel_logic.TunnelLogic`. Driven by the plant's
/plant/tip_displacement stream (simulation time): each sample updates the tip amplitude and the
trip latch, advances the profile, and (every sample in lockstep, else at ``rate_hz``) publishes
/tunnel/airspeed with the sample's stamp. Before the plant runs, the initial airspeed is published
every 0.1 s (stamp 0) so that the plant can start. Set-points on /tunnel/airspeed_setpoint;
a latched trip is cleared by /tunnel/reset_trip (topic, std_msgs/Empty, or service, std_srvs/Trigger).
/diagnostics reports ``state`` and ``profile_complete`` (the profile ended, the tunnel tripped and
reached the safe airspeed, or a hold was not lifted for ``hold_timeout_s``): the launcher ends the run
on it. With ``envelope_protection`` the tunnel reads /monitor/predictions and /monitor/estimates and
holds the airspeed by the rules of :class:`vscl_rig.rig.core.envelope.EnvelopeProtection`; /tunnel/hold
(std_msgs/Bool) holds (true) or resumes (false); a set-point or a reset also resumes. ``held``,
``hold_reason``, ``hold_airspeed_m_s`` are in the /diagnostics status. In lockstep with the monitor
(``monitor_sync_step_s`` > 0) a tip sample is processed only once the monitor's update for the window
that ended ``monitor_sync_lag_s`` before it is in (:class:`vscl_rig.rig.core.monitor_sync.MonitorBarrier`):
the plant waits for the airspeed, so the graph does not run ahead of the monitor.
"""

from __future__ import annotations

import json
import time
from collections import deque

from std_srvs.srv import Trigger

from vscl_rig.errors import ConfigError
from vscl_rig.model.modelfile import load_plant_model
from vscl_rig.rig import topics
from vscl_rig.rig.core.diagnostics import decode_values, node_of
from vscl_rig.rig.core.envelope import EnvelopeProtection, PredictionInput
from vscl_rig.rig.core.faults import FaultJudge, TunnelFaults, load_scenario, parse_fault_message
from vscl_rig.rig.core.monitor_sync import MonitorBarrier
from vscl_rig.rig.core.params import TUNNEL_PARAMS
from vscl_rig.rig.core.safety import AirspeedEnvelope
from vscl_rig.rig.core.startup import AnswerGate
from vscl_rig.rig.core.tunnel_logic import TunnelLogic, load_profile
from vscl_rig.rig.node_common import ERROR, OK, WARN, RigNode, run_node
from vscl_rig.rig.wire import StampedXyzEncoder, decode_stamped_xyz


class TunnelNode(RigNode):
    def __init__(self):
        super().__init__("tunnel", TUNNEL_PARAMS)
        p = self.params
        profile = load_profile(p["profile_file"]) if p["profile_file"] else None
        self.logic = TunnelLogic(profile, p["initial_airspeed_m_s"], p["setpoint_rate_m_s2"],
                                 p["max_airspeed_m_s"], p["trip_amplitude_m"], p["trip_ramp_rate_m_s2"],
                                 p["safe_airspeed_m_s"], p["amplitude_window_s"], p["hold_timeout_s"])
        if p["lockstep"]:
            self.logic.start_profile_at(0.0)  # the same profile time at every sample in every run
        self.protection = EnvelopeProtection(p["protection_margin"], p["protection_damping_threshold"],
                                             p["protection_max_interval_fraction"], p["prediction_timeout_s"],
                                             p["protection_rearm_m_s"])
        verified = flutter = None
        if p["model_file"]:
            model = load_plant_model(p["model_file"])
            verified = model.closed_loop_verified_max_m_s
            flutter = model.flutter_speed_m_s or model.divergence_speed_m_s  # open-loop critical speed
        self.envelope = AirspeedEnvelope(p["max_airspeed_m_s"], verified, flutter, p["allow_beyond_verified"],
                                         p["allow_open_loop_above_flutter"])
        self.controller_enabled = p["controller_enabled"]
        self.logic.envelope_limit_m_s = self.envelope.limit_m_s(self.controller_enabled)
        scenario = load_scenario(p["faults_file"], p["lockstep"]) if p["faults_file"] else []
        self.faults = TunnelFaults(scenario)
        self.judge = FaultJudge(p["fault_settle_s"])
        self._fault_messages = 0
        self._was_tripped = False
        self._was_held = False
        self.pub = topics.create_publisher(self, topics.AIRSPEED)
        self.diagnostics_pub = topics.create_publisher(self, topics.DIAGNOSTICS)
        hot = [topics.create_subscription(self, topics.TIP_DISPLACEMENT, self._on_tip, raw=True),
               # ~20/s: the plant's divergence, the controller's enabled state
               topics.create_subscription(self, topics.DIAGNOSTICS, self._on_diagnostics)]
        topics.create_subscription(self, topics.AIRSPEED_SETPOINT, self._on_setpoint)
        topics.create_subscription(self, topics.RESET_TRIP, lambda _msg: self._reset("topic"))
        topics.create_subscription(self, topics.RIG_FAULT, self._on_fault)
        topics.create_subscription(self, topics.RIG_EVENTS, self._on_event)
        topics.create_subscription(self, topics.TUNNEL_HOLD, self._on_hold)
        monitor = [topics.create_subscription(self, topics.MONITOR_PREDICTIONS, self._on_predictions),
                   topics.create_subscription(self, topics.MONITOR_ESTIMATES, self._on_estimates)]
        self.barrier = None
        if p["monitor_sync_step_s"] > 0:
            self.barrier = MonitorBarrier(p["monitor_sync_step_s"], p["monitor_sync_rate_hz"],
                                          p["monitor_sync_lag_s"], p["monitor_sync_timeout_s"])
            monitor.append(topics.create_subscription(self, topics.MONITOR_PROGRESS, self._on_progress))
            hot += monitor  # the graph waits for them: taken as they come, not with the slow callbacks
        self.pending: deque[tuple[int, float]] = deque()  # tip samples waiting for the monitor
        self.last_queued_ns: int | None = None
        self._wait_start: float | None = None
        self.monitor_wait_s = 0.0
        self.use_fast_subscriptions(hot)
        self.create_service(Trigger, topics.RESET_TRIP_SERVICE, self._on_reset_service)
        self._encoder = StampedXyzEncoder(topics.message_class(topics.AIRSPEED))
        self.gate: AnswerGate[bytes] = AnswerGate()
        self._last_bytes = b""
        self.period_ns = int(round(1e9 / p["rate_hz"]))
        self.last_tip_ns: int | None = None
        self.next_pub_ns = 0
        self.samples = 0
        self._last_logged = ""

    # ------------------------------------------------------------------ inputs
    def _on_tip(self, data: bytes) -> None:
        decoded = self.decoded(decode_stamped_xyz, data, "tip displacement")
        if decoded is None:
            return
        t_ns, _, _, tip_m = decoded
        if not self.gate.admit(self.subscribers_matched(self.pub)):
            return  # not every subscriber matched yet: the plant re-sends its first step (lockstep)
        if self.last_queued_ns is not None and t_ns <= self.last_queued_ns:
            again = self.gate.resend(t_ns) if self.params["lockstep"] else None
            if again is not None:
                self.pub.publish(again)  # a re-sent step (start-up): re-send the same airspeed
            return
        self.last_queued_ns = t_ns
        self.pending.append((t_ns, tip_m))
        self._drain()

    def _drain(self) -> None:
        """Process the queued tip samples the monitor lockstep lets through (all of them without it)."""
        while self.pending:
            if self.barrier is not None:
                k = int(round(self.pending[0][0] * 1e-9 * self.params["monitor_sync_rate_hz"]))
                now = time.perf_counter()
                status = self.barrier.check(k, 0.0 if self._wait_start is None else now - self._wait_start)
                if not status.ready:
                    if self._wait_start is None:
                        self._wait_start = now
                        self.barrier.waits += 1
                    return
                if self._wait_start is not None:
                    self.monitor_wait_s += now - self._wait_start
                    self._wait_start = None
                if status.timed_out:
                    self.get_logger().warning(
                        f"monitor lockstep: no update of the window ending at step {status.boundary} within "
                        f"{self.barrier.timeout_s:g} s (waiting for {status.waiting_for}): going on without it "
                        "until the monitor reports again")
            self._process_tip(*self.pending.popleft())

    def _process_tip(self, t_ns: int, tip_m: float) -> None:
        self.last_tip_ns = t_ns
        if self.barrier is not None:  # the monitor's updates due at this sample
            k = int(round(t_ns * 1e-9 * self.params["monitor_sync_rate_hz"]))
            for rows, (t_window_s, preds) in self.barrier.due(k):
                self.protection.on_estimates(rows)
                self.protection.on_predictions(t_window_s, preds)
        self.samples += 1
        t_s = t_ns * 1e-9
        if not self.faults.idle:
            for ev in self.faults.advance(t_s):
                self._event(ev)
            for fault, value in self.faults.setpoints:
                self._setpoint(value, fault)
            self.faults.setpoints.clear()
        self.logic.observe_tip(t_s, tip_m)
        airspeed = self.logic.update(t_s)
        if self.params["envelope_protection"] and self.logic.mode in ("profile", "setpoint") \
                and not self.logic.complete:
            reason = self.protection.hold_reason(t_s, airspeed)
            if reason:
                self.logic.hold(t_s, "envelope protection: " + reason)
        airspeed += self.faults.gust_m_s()
        if self.logic.tripped and not self._was_tripped:
            self._was_tripped = True
            self._event({"t_s": t_s, "node": "tunnel", "event": "trip", "reason": self.logic.trip_reason,
                         "airspeed_m_s": self.logic.airspeed_m_s})
        if self.logic.envelope_held and not self._was_held:
            self._was_held = True
            self._event({"t_s": t_s, "node": "tunnel", "event": "envelope_hold",
                         "airspeed_m_s": self.logic.envelope_limit_m_s, "reason": self.logic.last_message})
        for ev in self.judge.update(t_s, self.logic.amplitude_m, self.logic.tripped):
            self.emit_event(ev)
        if self.params["lockstep"] or t_ns >= self.next_pub_ns:
            self.next_pub_ns = t_ns + self.period_ns
            self._publish(t_ns, airspeed)
        self._log_message()

    def _event(self, ev: dict) -> None:
        """An event of this node: published, and judged (a fault start is watched for its outcome)."""
        self.emit_event(ev)
        for outcome in self.judge.on_event(ev, self.logic.amplitude_m):
            self.emit_event(outcome)

    def _on_event(self, msg) -> None:
        """/rig/events of the other nodes and the launcher: the faults they applied are judged here."""
        try:
            ev = json.loads(msg.data)
        except ValueError:
            return
        if not isinstance(ev, dict) or ev.get("node") == "tunnel":
            return
        for outcome in self.judge.on_event(ev, self.logic.amplitude_m):
            self.emit_event(outcome)

    def _on_fault(self, msg) -> None:
        """/rig/fault: a tunnel fault (gust, set-point) applies from the next sample."""
        self._fault_messages += 1
        try:
            fault = parse_fault_message(msg.data, self._fault_messages)
        except ConfigError:
            return  # reported by the plant
        if fault.node == "tunnel":
            self.faults.add(fault)

    def _setpoint(self, value: float, fault=None) -> None:
        """A set-point from the topic or a fault: through the envelope; a refusal is reported."""
        problem = self.envelope.check(value, self.controller_enabled)
        if problem is None and self.logic.tripped:
            problem = "tripped (reset the trip first)"
        if problem is not None:
            extra = {"id": fault.id, "kind": fault.kind} if fault is not None else {}
            self.refuse(topics.AIRSPEED_SETPOINT, f"set-point {value!r} m/s: {problem}", **extra)
            self.logic.last_message = f"set-point {value!r} m/s refused: {problem}"  # the status says why
            self._log_message()
            if fault is not None:
                for outcome in self.judge.on_event({"event": "refused", "id": fault.id, "t_s": self.sim_time_s(),
                                                    "reason": problem}, self.logic.amplitude_m):
                    self.emit_event(outcome)
            return
        was_held = self.logic.mode == "held"
        self.logic.command_setpoint(value)
        if was_held and self.logic.mode != "held":
            self.protection.resumed(self.logic.airspeed_m_s)
        self._log_message()

    def sim_time_s(self) -> float:
        return (self.last_tip_ns or 0) * 1e-9

    def _on_setpoint(self, msg) -> None:
        self._setpoint(float(msg.data))

    def _sim_time_s(self) -> float:
        return (self.last_tip_ns or 0) * 1e-9

    def _on_hold(self, msg) -> None:
        if msg.data:
            if not self.logic.hold(self._sim_time_s(), "operator (/tunnel/hold)"):
                self.get_logger().info(f"/tunnel/hold true ignored (mode {self.logic.mode})")
        elif self.logic.release_hold("/tunnel/hold false"):
            self.protection.resumed(self.logic.airspeed_m_s)
        self._log_message()

    def _on_predictions(self, msg) -> None:
        preds = []
        for status in msg.status:
            if not status.name.startswith("monitor/prediction/"):
                continue
            v = {kv.key: kv.value for kv in status.values}
            try:
                preds.append(PredictionInput(status.name.rsplit("/", 1)[1], float(v["airspeed_m_s"]),
                                             float(v["predicted_flutter_m_s"]), float(v["low_m_s"]),
                                             float(v["high_m_s"]), v.get("kind", "none")))
            except (KeyError, ValueError):
                self.get_logger().warning(f"/monitor/predictions status {status.name!r} ignored (values {v})",
                                          throttle_duration_sec=5.0)
        if self.barrier is None:
            self.protection.on_predictions(self._sim_time_s(), preds)
            return
        stamp_ns = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        window_end = int(round(stamp_ns * 1e-9 * self.params["monitor_sync_rate_hz"]))
        self.barrier.on_predictions(window_end, (stamp_ns * 1e-9, preds))  # applied at its sample
        self._drain()

    def _on_progress(self, msg) -> None:
        if self.barrier is None:  # subscribed only with a barrier
            return
        for status in msg.status:
            if status.name != "monitor/progress":
                continue
            v = {kv.key: kv.value for kv in status.values}
            try:
                done = int(round(float(v["done_through_s"]) * self.params["monitor_sync_rate_hz"]))
                updates = int(v["updates"])
            except (KeyError, ValueError):
                self.get_logger().warning(f"/monitor/progress values {v} ignored", throttle_duration_sec=5.0)
                continue
            self.barrier.on_progress(done, updates)
        self._drain()

    def _on_estimates(self, msg) -> None:
        dims = msg.layout.dim
        cols = int(dims[1].size) if len(dims) == 2 else 7  # 8 with track; the first 7 of an older publisher
        data = list(msg.data)
        rows = []
        if cols < 7 or len(data) % cols:
            self.get_logger().warning(f"/monitor/estimates of {len(data)} numbers ignored (rows of {cols})",
                                      throttle_duration_sec=5.0)
        else:
            rows = [tuple(data[i : i + min(cols, 8)]) for i in range(0, len(data), cols)]
        if self.barrier is None:
            self.protection.on_estimates(rows)
            return
        self.barrier.on_estimates(rows)  # applied with its predictions, at their sample
        self._drain()

    def _on_diagnostics(self, msg) -> None:
        for status in msg.status:
            if node_of(status.name) == "controller":
                enabled = bool(decode_values("controller", ((kv.key, kv.value) for kv in status.values))
                               .get("enabled", self.controller_enabled))
                if enabled != self.controller_enabled:
                    self.controller_enabled = enabled
                    self.logic.envelope_limit_m_s = self.envelope.limit_m_s(enabled)
            if node_of(status.name) == "plant":
                values = decode_values("plant", ((kv.key, kv.value) for kv in status.values))
                if values.get("diverged") and not self.logic.tripped:
                    t_s = (self.last_tip_ns or 0) * 1e-9
                    self.logic.trip(t_s, f"plant diverged ({values.get('divergence_reason', '')})")
                    self._log_message()

    def _reset(self, via: str) -> bool:
        was_held = self.logic.mode == "held"
        done = self.logic.reset_trip()
        if was_held and done:
            self.protection.resumed(self.logic.airspeed_m_s)
        self.get_logger().info(f"trip reset via {via}" if done else f"reset via {via}: not tripped")
        return done

    def _on_reset_service(self, _request, response):
        response.success = self._reset("service")
        response.message = "trip reset" if response.success else "not tripped"
        return response

    def on_parameter_change(self, name, value) -> None:
        if hasattr(self.logic, name):
            setattr(self.logic, name, value)
        if name == "max_airspeed_m_s":
            self.envelope.max_airspeed_m_s = value
            self.logic.envelope_limit_m_s = self.envelope.limit_m_s(self.controller_enabled)
        attr = {"protection_margin": "margin", "protection_damping_threshold": "damping_threshold",
                "protection_max_interval_fraction": "max_interval_fraction",
                "prediction_timeout_s": "prediction_timeout_s", "protection_rearm_m_s": "rearm_m_s"}.get(name)
        if attr:
            setattr(self.protection, attr, value)

    def on_finish(self) -> None:
        for ev in self.judge.finish(self.sim_time_s(), self.logic.tripped):
            self.emit_event(ev)

    # ------------------------------------------------------------------ outputs
    def _publish(self, t_ns: int, airspeed_m_s: float) -> None:
        reply = self._encoder.encode(t_ns, float(airspeed_m_s))
        self.gate.answered(t_ns, reply)
        if reply == self._last_bytes:  # the initial airspeed repeated until the plant starts: not a new sample
            self.pub.publish(reply)
            return
        self._last_bytes = reply
        self.publish_counted(self.pub, topics.AIRSPEED, reply)

    def _log_message(self) -> None:
        if self.logic.last_message != self._last_logged:
            self._last_logged = self.logic.last_message
            self.get_logger().info(self._last_logged)

    def run(self) -> None:
        next_diag = next_initial = time.perf_counter()
        while self.ok():
            self.spin_some(0.02)
            if self.pending:
                self._drain()  # the monitor lockstep's timeout
            now = time.perf_counter()
            # until the first tip sample, the initial airspeed lets the plant start
            if self.last_tip_ns is None and now >= next_initial and self.subscribers_matched(self.pub):
                next_initial = now + 0.1
                self._publish(0, self.logic.airspeed_m_s)
            if now >= next_diag:
                next_diag = now + self.params["diagnostics_period_s"]
                self._publish_diagnostics()

    def _publish_diagnostics(self) -> None:
        lg = self.logic
        state = "complete" if lg.complete else lg.mode
        self.publish_status(ERROR if lg.tripped else WARN if lg.held else OK, lg.last_message or state, {
            "state": state, "mode": lg.mode, "profile_complete": lg.complete,
            "airspeed_m_s": lg.airspeed_m_s, "setpoint_m_s": lg.setpoint_m_s,
            "tripped": lg.tripped, "trip_time_s": lg.trip_time_s, "trip_airspeed_m_s": lg.trip_airspeed_m_s,
            "trip_reason": lg.trip_reason, "max_airspeed_m_s": lg.max_airspeed_seen_m_s,
            "tip_amplitude_m": lg.amplitude_m, "max_abs_tip_m": lg.max_abs_tip_m,
            "trip_amplitude_m": lg.trip_amplitude_m, "samples": self.samples,
            "envelope_limit_m_s": lg.envelope_limit_m_s, "envelope_held": lg.envelope_held,
            "controller_enabled": self.controller_enabled, "fault_outcomes": json.dumps(self.judge.outcomes),
            "held": lg.held, "hold_reason": lg.hold_reason, "hold_airspeed_m_s": lg.hold_airspeed_m_s,
            "hold_time_s": lg.hold_time_s, "holds": lg.holds,
            "envelope_protection": self.params["envelope_protection"],
            "sim_time_s": (self.last_tip_ns or 0) * 1e-9,
            **self._sync_values(),
        }, self.last_tip_ns or 0)

    def _sync_values(self) -> dict:
        b = self.barrier
        if b is None:
            return {"monitor_sync": False}
        return {"monitor_sync": True, "monitor_waits": b.waits, "monitor_wait_s": self.monitor_wait_s,
                "monitor_timeouts": b.timeouts, "monitor_absent": b.absent,
                "monitor_done_through_s": b.done_through / self.params["monitor_sync_rate_hz"],
                "waiting_for_monitor": len(self.pending)}


def main(args: list[str] | None = None) -> int:
    return run_node(TunnelNode, "vscl-rig-tunnel", args)


if __name__ == "__main__":
    raise SystemExit(main())
