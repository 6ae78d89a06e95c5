"""Controller node (``vscl-rig-controller``): observer + gain-scheduled pole placement.

Thin shell over :class:`vscl_rig.model.control.observer.ObserverController`. For each /sensor/voltage sample
it publishes at once /controller/actuator_voltage with the sample's stamp: the command for the next
sample interval (the plant applies a command stamped t from its first step after t), saturated at
``voltage_limit_v`` (0 V when ``enabled`` is false; switchable at run time, as a parameter or by
``/controller/enable``). The observer predicts
one interval of ``1 / sample_rate_hz`` ahead. In lockstep the sample at t is processed once the
airspeed stamped t is known, so the schedule is evaluated deterministically. Watchdog: no sensor
data for ``watchdog_timeout_s`` (wall) -> 0 V is commanded (real time; in lockstep the plant's own
timeout acts) and reported on /diagnostics. Open loop with ``excitation_rms_v`` or ``excitation_pulse_v``
> 0 the command is an identification excitation for the monitor instead of 0 V
(:class:`vscl_rig.rig.core.excitation.Excitation`: white random voltage, and/or rectangular pulses of
random sign at jittered intervals; seeded; the observer is not told of it).
"""

from __future__ import annotations

import os
import time

import numpy as np

from vscl_rig.errors import ConfigError
from vscl_rig.model.control.observer import ObserverController, ZeroCommandLaw
from vscl_rig.model.modelfile import load_plant_model
from vscl_rig.rig import topics
from vscl_rig.rig.core import scheduling
from vscl_rig.rig.core.controller_law import SampleBacklog, Watchdog
from vscl_rig.rig.core.engagement import Engagement
from vscl_rig.rig.core.excitation import Excitation
from vscl_rig.rig.core.params import CONTROLLER_PARAMS
from vscl_rig.rig.core.plant_sim import StampedInputs
from vscl_rig.rig.core.startup import AnswerGate
from vscl_rig.rig.node_common import OK, WARN, RigNode, run_node
from vscl_rig.rig.wire import JointStateEncoder, decode_joint_state, decode_stamped_xyz

_STALL_S = 0.03  # a loop iteration this long (the poll waits 10 ms at most) means the process stalled


def _process_age_s() -> float:
    """Seconds since this process started (its :func:`scheduling.start_ticks`; NaN where unknown)."""
    ticks = scheduling.start_ticks(os.getpid())
    if ticks is None:
        return float("nan")
    return time.clock_gettime(time.CLOCK_BOOTTIME) - ticks / os.sysconf("SC_CLK_TCK")


class ControllerNode(RigNode):
    def __init__(self):
        super().__init__("controller", CONTROLLER_PARAMS)
        p = self.params
        if not p["model_file"]:
            raise ConfigError("parameter controller.model_file='': set it to a model file from "
                              "`vscl-rig build`")
        self.model = load_plant_model(p["model_file"])
        self.law: ObserverController | ZeroCommandLaw
        schedule = self.model.schedule
        if schedule is None:  # open loop only: 0 V throughout, the graph and its lockstep unchanged
            self.law = ZeroCommandLaw(self.model.n_actuators, self.model.n_sensors, p["voltage_limit_v"])
            if p["enabled"]:
                self.get_logger().warning(f"open loop only: {self.model.open_loop_only}; enabled ignored")
        else:
            self.law = ObserverController(schedule, p["voltage_limit_v"], p["airspeed_quantum_m_s"],
                                          reset_gap_s=max(p["watchdog_timeout_s"], 0.01))
        self.watchdog = Watchdog(p["watchdog_timeout_s"])
        self.period_ns = int(round(1e9 / p["sample_rate_hz"]))
        self.pub = topics.create_publisher(self, topics.ACTUATOR_VOLTAGE)
        self.diagnostics_pub = topics.create_publisher(self, topics.DIAGNOSTICS)
        hot = [topics.create_subscription(self, topics.SENSOR_VOLTAGE, self._on_sensor, raw=True),
               topics.create_subscription(self, topics.AIRSPEED, self._on_airspeed, raw=True)]
        # every sample in order, also in real time: after a stall the observer runs through the
        # backlog exactly (a few ms) instead of jumping over a gap with a held measurement
        self.use_fast_subscriptions(hot)
        topics.create_subscription(self, topics.CONTROLLER_ENABLE, self._on_enable)
        self._encoder = JointStateEncoder([f"afc_actuator{j + 1}" for j in range(self.model.n_actuators)])
        self.gate: AnswerGate[bytes] = AnswerGate()
        self._last_bytes = b""  # nothing published yet
        self.airspeeds: StampedInputs[float] = StampedInputs()
        self.backlog = SampleBacklog(p["lockstep"])
        self.last_command = np.zeros(self.model.n_actuators)
        self.watchdog_active = False
        self.max_abs_command_v = 0.0
        self.engagement = Engagement(p["engage_warmup_s"], p["engage_ramp_s"])
        self._resets_seen = 0
        self._law_runs = 0  # samples the law has run on (not those before the first airspeed)
        self.excitation = Excitation(self.model.n_actuators, self.period_ns, p["excitation_rms_v"],
                                     p["excitation_pulse_v"], p["excitation_pulse_width_s"],
                                     p["excitation_pulse_period_s"], p["excitation_seed"])
        # a restart into a running rig says how far it got until it engages (one line every 2 s): a
        # restart that never engages shows whether it was slow to start, had no sensor samples, no
        # airspeed or no subscriber of its command
        self._restart_waiting = bool(p["restart_fault_id"])
        self._restart_samples = self._restart_airspeeds = 0  # received while waiting
        self._restart_logged = time.monotonic()
        if self._restart_waiting:
            self.get_logger().info(f"restart {p['restart_fault_id']}: node up {_process_age_s():.1f} s after its "
                                   "start; waiting for the rig")

    def check_parameter_change(self, typed) -> None:
        if "excitation_pulse_v" in typed:
            self.excitation.check_pulses_on(typed["excitation_pulse_v"])

    def on_parameter_change(self, name, value) -> None:
        if name == "voltage_limit_v":
            self.law.voltage_limit_v = value
        elif name == "watchdog_timeout_s":
            self.watchdog.timeout_s = value
        elif name == "excitation_rms_v":
            self.excitation.white_rms_v = value
        elif name == "excitation_pulse_v":
            self.excitation.pulse_v = value
        elif name == "enabled":
            self.get_logger().info(f"controller {'enabled' if value else 'disabled (open loop)'}")

    def _on_enable(self, msg) -> None:
        """/controller/enable: the same as setting the ``enabled`` parameter (and reported alike)."""
        from rclpy.parameter import Parameter

        self.set_parameters([Parameter("enabled", value=bool(msg.data))])

    def _on_airspeed(self, data: bytes) -> None:
        decoded = self.decoded(decode_stamped_xyz, data, "airspeed")
        if decoded is None:
            return
        self.airspeeds.add(decoded[0], decoded[1])
        if self._restart_waiting:
            self._restart_airspeeds += 1
        if self.params["lockstep"]:
            self._process_pending()

    def _on_sensor(self, data: bytes) -> None:
        decoded = self.decoded(decode_joint_state, data, "sensor sample")
        if decoded is None:
            return
        t_ns, y, _ = decoded
        if self._restart_waiting:
            self._report_restart_progress()
        again = self.gate.resend(t_ns)
        if again is not None:
            self.pub.publish(again)  # a re-sent sample (start-up): re-send the same command
            return
        if not self.backlog.is_new(t_ns):
            return
        if not self.gate.admit(self.subscribers_matched(self.pub)):
            return  # not every subscriber matched yet: the plant re-sends its first state (lockstep)
        if y.size != self.law.n_sensors or not np.isfinite(y).all():
            self.get_logger().warning(f"sensor sample {y.tolist()!r} ignored", throttle_duration_sec=1.0)
            return
        self.watchdog.feed(time.perf_counter())
        self.backlog.push(t_ns, y)
        if self.params["lockstep"]:
            self._process_pending()  # (real time: after the poll, the whole backlog at once)

    def _report_restart_progress(self) -> None:
        self._restart_samples += 1
        now = time.monotonic()
        if now - self._restart_logged >= 2.0:
            self._restart_logged = now
            self.get_logger().warning(
                f"restart {self.params['restart_fault_id']}: not engaged {_process_age_s():.1f} s after the start: "
                f"{self._restart_samples} sensor samples and {self._restart_airspeeds} airspeed messages received, "
                f"{self.pub.get_subscription_count()} subscriber(s) of the command")

    def _airspeed_at(self, t_ns: int) -> float | None:
        """Airspeed of the latest message stamped <= t (lockstep) or the latest one (real time)."""
        hit = self.airspeeds.at(t_ns) if self.params["lockstep"] else self.airspeeds.newest_item
        return None if hit is None else hit[1]

    def _process_pending(self) -> None:
        """Run the law on the pending samples as :class:`SampleBacklog` releases them."""
        while (item := self.backlog.pop_ready(self.airspeeds.newest_stamp_ns)) is not None:
            t_ns, y, publish = item
            airspeed = self._airspeed_at(t_ns)
            if airspeed is None:  # no airspeed yet (a restart: the tunnel not matched): no schedule, 0 V
                u = np.zeros(self.law.n_actuators)
            else:
                # the engagement starts with the observer: at the first sample the law runs on
                if not self._law_runs and self.params["bumpless_start"]:  # a restart: engage bumplessly
                    self._engage(t_ns, "restart")
                    self.get_logger().info(f"started at t={t_ns * 1e-9:.3f} s: observer on live data, "
                                           "command ramped in")
                elif self.law.resets != self._resets_seen or self.law.resets_at(t_ns):
                    # an observer reset (a non-finite estimate at the last sample, or a sensor gap that
                    # resets it at this one): re-engage the same way, from this sample
                    self._engage(t_ns, "observer_reset")
                    self._resets_seen = self.law.resets + int(self.law.resets_at(t_ns))
                self._law_runs += 1
                u = self.law.command_after(t_ns, y, airspeed, self.period_ns, self.params["enabled"],
                                           self.engagement.authority(t_ns * 1e-9))
            if not self.params["enabled"] and self.excitation.active:
                u = self.excitation.command(t_ns, self.law.voltage_limit_v)
            if publish:
                self._publish(t_ns, u)

    def _engage(self, t_ns: int, reason: str) -> None:
        """Begin a bumpless engagement at the sample ``t_ns`` (an event: the bag shows when the
        command was 0 V and when it was ramped in)."""
        self.engagement.restart(t_ns * 1e-9)
        self.emit_event({"t_s": t_ns * 1e-9, "node": "controller", "event": "engage", "reason": reason,
                         "warmup_s": self.engagement.warmup_s, "ramp_s": self.engagement.ramp_s})
        if reason == "restart" and self.params["restart_fault_id"]:  # back on the live rig: the fault ends
            self._restart_waiting = False
            self.emit_event({"t_s": t_ns * 1e-9, "node": "controller", "event": "fault_end",
                             "id": self.params["restart_fault_id"], "kind": "controller_restart"})

    def sim_time_s(self) -> float:
        return max(self.backlog.last_stamp_ns, 0) * 1e-9

    def _publish(self, t_ns: int, u: np.ndarray, answers: bool = True) -> None:
        """Publish the command ``u`` stamped ``t_ns`` (``answers``: it answers the sample at t_ns,
        and a re-sent sample gets it again). A message equal to the previous one (the watchdog's
        repeated 0 V) is not a new message: not counted (and not recorded)."""
        reply = self._encoder.encode(t_ns, u)
        if answers:
            self.gate.answered(t_ns, reply)
        if reply == self._last_bytes:
            self.pub.publish(reply)
        else:
            self._last_bytes = reply
            self.publish_counted(self.pub, topics.ACTUATOR_VOLTAGE, reply)
        self.last_command = u
        self.max_abs_command_v = max(self.max_abs_command_v, float(np.abs(u).max(initial=0.0)))

    def run(self) -> None:
        next_diag = last = time.perf_counter()
        while self.ok():
            self.poll_hot(0.01)
            if self.backlog.pending and not self.params["lockstep"]:
                self._process_pending()
            self.spin_slow()  # parameters: after the command is out
            now = time.perf_counter()
            if now - last > _STALL_S:  # this process was stalled: not the sensor's silence
                self.watchdog.excuse(now - last)
            last = now
            expired = self.watchdog.check(now)
            if expired and not self.watchdog_active:
                self.get_logger().warning(f"watchdog: no sensor data for {self.watchdog.timeout_s:g} s: "
                                          + ("reported only (lockstep: the plant waits or times out)"
                                             if self.params["lockstep"] else "commanding 0 V"))
            if expired and not self.params["lockstep"]:
                # in lockstep a command must answer one sample: a zero stamped with an old sample
                # would race the real answer; the plant's lockstep timeout handles the absence
                self._publish(max(self.backlog.last_stamp_ns, 0), np.zeros(self.law.n_actuators),
                              answers=self.backlog.last_stamp_ns >= 0)
            self.watchdog_active = expired
            if now >= next_diag:
                next_diag = now + self.params["diagnostics_period_s"]
                enabled = self.params["enabled"]
                message = ("watchdog: no sensor data, 0 V" if expired else
                           f"open loop only ({self.model.open_loop_only})" if self.model.open_loop_only else
                           "closed loop" if enabled else "open loop (disabled)"
                           + (f", excitation {self.params['excitation_rms_v']:g} V rms"
                              if self.params["excitation_rms_v"] > 0 and not enabled else "")
                           + (f", excitation pulses {self.params['excitation_pulse_v']:g} V"
                              if self.params["excitation_pulse_v"] > 0 and not enabled else ""))
                self.publish_status(WARN if expired else OK, message, {
                    "enabled": enabled and not self.model.open_loop_only, "watchdog": expired,
                    "watchdog_expirations": self.watchdog.expirations,
                    "samples": self.backlog.samples, "saturated_samples": self.law.saturated_samples,
                    "max_abs_unsaturated_v": self.law.max_abs_unsaturated_v,
                    "voltage_limit_v": self.law.voltage_limit_v, "command_v": self.last_command.tolist(),
                    "max_abs_command_v": self.max_abs_command_v,
                    "observer_resets": self.law.resets, "pending": len(self.backlog.pending),
                    "engagements": self.engagement.engagements, "engaging": self.engagement.engaging,
                    "backlog_commands_skipped": self.backlog.skipped_commands,
                    "excitation_rms_v": 0.0 if enabled else self.params["excitation_rms_v"],
                    "excitation_pulse_v": 0.0 if enabled else self.params["excitation_pulse_v"],
                    "restart_fault_id": self.params["restart_fault_id"],
                    "restart_airspeeds": self._restart_airspeeds},
                    max(self.backlog.last_stamp_ns, 0))


def main(args: list[str] | None = None) -> int:
    return run_node(ControllerNode, "vscl-rig-controller", args)


if __name__ == "__main__":
    raise SystemExit(main())
