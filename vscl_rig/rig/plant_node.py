"""Plant node (``vscl-rig-plant``, ``ros2 run vscl_rig plant``): integrates the aeroelastic model.

Thin shell over :class:`vscl_rig.rig.core.plant_sim.PlantSimulator`. Input contract: a command or an
airspeed stamped t (the time of the sample it answers) is applied from the plant's first step after
t; over [t_k, t_k+1) the plant applies the newest command and airspeed stamped <= t_(k-1) (zero volts
before the first command, the initial airspeed before the first reply). This is a digital loop with
one sample of computational delay (a DAC written at the next tick); the model file's controller is
designed for it (predictor-form observer), and it gives every command a whole step of slack.

- **real time** (default): one thread sleeps to absolute ``perf_counter_ns`` deadlines (not an rclpy
  wall timer: those drift) and takes the incoming messages while it waits, so no other thread
  competes for the interpreter. At the deadline of step k+1 it integrates [t_k, t_k+1) and publishes
  the state at t_k+1: the command answering the sample at t_(k-1) must have arrived within two steps
  of that sample's publication, else the newest earlier one is applied and counted as late. After a
  stall the missed steps are counted as overruns and integrated exactly with the inputs in effect,
  so simulation time stays locked to wall time. A controller silent for ``command_timeout_s`` means
  zero volts.
- **lockstep** (``lockstep: true``): before integrating [t_k, t_k+1) the plant waits until it has a
  command and an airspeed stamped >= t_(k-1) (>= 0 for the first step). The result does not depend
  on scheduling, and the controller's answer to one sample travels while the plant publishes the
  next: two steps per loop round trip. If one does not come within ``lockstep_timeout_s`` the plant
  stops waiting for it (command zero) until it comes back.

Publishes /clock, /plant/state, /plant/tip_displacement every step, /diagnostics, and the latched
/rig/config (JSON with the model file path and sha256).
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

from vscl_rig.errors import ConfigError, StartError
from vscl_rig.model.aeroelastic.frozen_k import FrozenKPlant
from vscl_rig.model.aeroelastic.plant import initial_state
from vscl_rig.model.modelfile import file_sha256, load_plant_model
from vscl_rig.rig import topics
from vscl_rig.rig.core.excitation import Excitation
from vscl_rig.rig.core.faults import ActuatorFaults, load_scenario, parse_fault_message
from vscl_rig.rig.core.lockstep import LockstepWait
from vscl_rig.rig.core.params import PLANT_PARAMS
from vscl_rig.rig.core.plant_sim import HeldCommand, PlantSimulator, StampedInputs
from vscl_rig.rig.core.rig_config import rig_config_json
from vscl_rig.rig.core.safety import check_actuator_command, check_tip_force, check_tip_impulse
from vscl_rig.rig.core.startup import FirstStepResender, prestart_failure
from vscl_rig.rig.core.time_policy import PauseAccount
from vscl_rig.rig.core.timing import DeadlineClock, LatencyTracker, TimingStats
from vscl_rig.rig.node_common import ERROR, OK, WARN, RigNode, run_node, set_stamp
from vscl_rig.rig.wire import JointStateEncoder, StampedXyzEncoder, decode_joint_state, decode_stamped_xyz

_WAKE_GUARD_NS = 150_000  # stop waiting for messages this long before a deadline; sleep the rest


class PlantNode(RigNode):
    def __init__(self):
        super().__init__("plant", PLANT_PARAMS)
        p = self.params
        if not p["model_file"]:
            raise ConfigError("parameter plant.model_file='': set it to a model file from `vscl-rig build`")
        self.model_path = str(Path(p["model_file"]).resolve())
        self.plant_model = load_plant_model(self.model_path)
        self.model = FrozenKPlant(self.plant_model) if p["aero_model"] == "frozen_k" else self.plant_model
        self.sim = PlantSimulator(self.model, p["rate_hz"], p["airspeed_quantum_m_s"],
                                  p["divergence_limit_m"], p["tip_force_noise_rms_n"], p["noise_seed"])
        self.sim.set_initial_state(initial_state(self.model, p["initial_disturbance_shape"],
                                                 p["initial_disturbance_m"]))
        self.tip_exciter = Excitation(1, self.sim.dt_ns, p["tip_excitation_rms_n"], p["tip_excitation_pulse_n"],
                                      p["tip_excitation_pulse_width_s"], p["tip_excitation_pulse_period_s"],
                                      p["tip_excitation_seed"], prefix="tip_excitation_", unit="n")
        self.sim.tip_excitation = self.tip_exciter
        self.command = HeldCommand(self.model.n_actuators, p["command_timeout_s"])
        self.command_stale = True
        self.stats = TimingStats()
        self.latency = LatencyTracker(self.stats)
        self.airspeeds: StampedInputs[float] = StampedInputs()
        self.first_airspeed = False
        self.waiting_for = ""
        self.lockstep_wait = LockstepWait()
        scenario = load_scenario(p["faults_file"], p["lockstep"]) if p["faults_file"] else []
        self.faults = ActuatorFaults(scenario, self.model.n_actuators)
        self._fault_messages = 0
        self.pause = PauseAccount(p["time_policy"], int(round(self.sim.dt_ns / p["real_time_factor"])))
        self._slip_absent_stamp: int | None = None
        self._run_wall_start_ns: int | None = None

        self.clock_pub = topics.create_publisher(self, topics.CLOCK)
        self.state_pub = topics.create_publisher(self, topics.PLANT_STATE)
        self.tip_pub = topics.create_publisher(self, topics.TIP_DISPLACEMENT)
        self.diagnostics_pub = topics.create_publisher(self, topics.DIAGNOSTICS)
        self.config_pub = topics.create_publisher(self, topics.RIG_CONFIG)
        hot = [topics.create_subscription(self, topics.ACTUATOR_VOLTAGE, self._on_command, raw=True),
               topics.create_subscription(self, topics.AIRSPEED, self._on_airspeed, raw=True)]
        self.use_fast_subscriptions(hot)  # every one: the inputs are looked up by stamp
        topics.create_subscription(self, topics.TIP_FORCE, self._on_tip_force)
        topics.create_subscription(self, topics.TIP_IMPULSE, self._on_tip_impulse)
        topics.create_subscription(self, topics.RIG_FAULT, self._on_fault)

        n = self.model.n_modes
        self._state_encoder = JointStateEncoder([f"mode{i + 1}" for i in range(n)], n_velocity=n)
        self._tip_encoder = StampedXyzEncoder(topics.message_class(topics.TIP_DISPLACEMENT))
        self._tip_xy = (float(self.model.tip_position_m[0]), float(self.model.tip_position_m[1]))
        self._clock_msg = topics.message_class(topics.CLOCK)()
        clock_hz = p["clock_rate_hz"]
        self._clock_every = 1 if clock_hz <= 0 else max(1, int(round(p["rate_hz"] / clock_hz)))
        self._publish_config()
        self.get_logger().info(
            f"model {self.model_path} ({self.model.plate_name}, {n} modes, {self.model.n_lags} lags, "
            f"flutter {self.model.flutter_speed_m_s} m/s); {'lockstep' if p['lockstep'] else 'real time'} "
            f"at {p['rate_hz']:g} Hz")

    # ------------------------------------------------------------------ subscriptions
    def _on_command(self, data: bytes) -> None:
        now_ns = time.perf_counter_ns()
        decoded = self.decoded(decode_joint_state, data, "actuator command")
        if decoded is None:
            return
        stamp_ns, volts, _ = decoded
        problem = check_actuator_command(volts, self.model.n_actuators, self.plant_model.voltage_limit_v)
        if problem:
            self.refuse(topics.ACTUATOR_VOLTAGE, problem)
            return
        self.command.update(volts, now_ns * 1e-9, stamp_ns)
        self.latency.answered(stamp_ns // self.sim.dt_ns, now_ns)

    def _on_airspeed(self, data: bytes) -> None:
        decoded = self.decoded(decode_stamped_xyz, data, "airspeed")
        if decoded is None:
            return
        self.airspeeds.add(decoded[0], decoded[1])
        self.first_airspeed = True

    def _on_tip_force(self, msg) -> None:
        f, m = msg.wrench.force, msg.wrench.torque
        problem = check_tip_force((f.x, f.y, f.z), (m.x, m.y, m.z), msg.header.frame_id,
                                  self.params["max_tip_force_n"])
        if problem:
            self.refuse(topics.TIP_FORCE, problem)
            return
        self.sim.tip_force_n = float(f.z)

    def _on_tip_impulse(self, msg) -> None:
        v = msg.vector
        problem = check_tip_impulse((v.x, v.y, v.z), msg.header.frame_id, self.params["max_tip_impulse_n_s"])
        if problem:
            self.refuse(topics.TIP_IMPULSE, problem)
            return
        self.sim.apply_impulse(float(v.z))

    def _on_fault(self, msg) -> None:
        """/rig/fault: an actuator fault is applied from the next step; a malformed one is refused
        (and reported here, once for the rig)."""
        self._fault_messages += 1
        try:
            fault = parse_fault_message(msg.data, self._fault_messages)
        except ConfigError as exc:
            self.refuse(topics.RIG_FAULT, str(exc))
            return
        if fault.node == "plant":
            self.faults.add(fault)

    def sim_time_s(self) -> float:
        return self.sim.time_ns * 1e-9

    def check_parameter_change(self, typed) -> None:
        if "tip_excitation_pulse_n" in typed:
            self.tip_exciter.check_pulses_on(typed["tip_excitation_pulse_n"])

    def on_parameter_change(self, name, value) -> None:
        if name == "tip_force_noise_rms_n":
            self.sim.tip_force_noise_rms_n = value
        elif name == "tip_excitation_pulse_n":
            self.tip_exciter.pulse_v = value
        elif name == "tip_excitation_rms_n":
            self.tip_exciter.white_rms_v = value
        elif name == "command_timeout_s":
            self.command.timeout_s = value

    # ------------------------------------------------------------------ publishing
    def _publish_config(self) -> None:
        lo, hi = self.model.airspeed_range_m_s
        text = rig_config_json(
            self.model_path, file_sha256(self.model_path),
            plate=self.plant_model.plate_name, plate_config_sha256=self.plant_model.config_sha256,
            flutter_speed_m_s=self.model.flutter_speed_m_s, airspeed_range_m_s=[lo, hi],
            n_modes=self.model.n_modes, n_lags=self.model.n_lags,
            n_actuators=self.model.n_actuators, n_sensors=self.model.n_sensors,
            voltage_limit_v=self.plant_model.voltage_limit_v, step_ns=self.sim.dt_ns,
            aero_model=self.params["aero_model"], plant_parameters=self.params)
        msg = topics.message_class(topics.RIG_CONFIG)()
        msg.data = text
        self.publish_counted(self.config_pub, topics.RIG_CONFIG, msg)

    def _publish_step(self, resend: bool = False) -> None:
        """Publish /plant/state, /plant/tip_displacement and /clock for the current step (``resend``:
        the start-up handshake's copy of step 0, not counted as published)."""
        sim = self.sim
        t_ns = sim.time_ns
        state = self._state_encoder.encode(t_ns, sim.q, sim.dq)
        tip = self._tip_encoder.encode(t_ns, *self._tip_xy, sim.tip_displacement_m)
        self.latency.published(sim.step_index, time.perf_counter_ns())
        self.state_pub.publish(state)
        self.tip_pub.publish(tip)
        clock = sim.step_index % self._clock_every == 0
        if clock:
            set_stamp(self._clock_msg.clock, t_ns)
            self.clock_pub.publish(self._clock_msg)
        if not resend:
            counts = self.published.counts
            counts[topics.PLANT_STATE] = counts.get(topics.PLANT_STATE, 0) + 1
            counts[topics.TIP_DISPLACEMENT] = counts.get(topics.TIP_DISPLACEMENT, 0) + 1
            if clock:
                counts[topics.CLOCK] = counts.get(topics.CLOCK, 0) + 1

    def _apply_inputs(self, now_ns: int | None) -> None:
        """Set the command and the airspeed in effect for the next step (stamped <= t_(k-1))."""
        t_max = self.sim.time_ns - self.sim.dt_ns
        volts, self.command_stale = self.command.value(None if now_ns is None else now_ns * 1e-9, t_max)
        if self.lockstep_wait.command_absent:
            volts, self.command_stale = self.command.zero_v, True
        applied = self.command.applied_stamp_ns
        if t_max >= 0 and not self.command_stale and (applied is None or applied < t_max):
            self.stats.late_commands += 1  # the answer to the sample at t_(k-1) is not in yet
        if not self.faults.idle:
            for ev in self.faults.advance(self.sim.time_ns * 1e-9):
                self.emit_event(ev)
            volts = self.faults.apply(volts)
        self.sim.set_actuator_voltages(volts)
        hit = self.airspeeds.at(t_max)
        if hit is None:
            hit = self.airspeeds.newest_item  # before the first reply: the initial airspeed
        if hit is not None:
            report = self.sim.set_airspeed(hit[1])
            if report.clamped:
                lo, hi = self.model.airspeed_range_m_s
                self.get_logger().warning(
                    f"airspeed {report.requested_m_s:g} m/s outside the model's range [{lo:g}, {hi:g}] "
                    f"m/s: clamped to {report.applied_m_s:g} m/s", throttle_duration_sec=2.0)

    def publish_diagnostics(self, wall_elapsed_s: float) -> None:
        sim = self.sim
        report = sim.last_airspeed_report
        achieved_rate_hz = sim.step_index / wall_elapsed_s if wall_elapsed_s > 0 else 0.0
        values: dict[str, Any] = {
            "mode": "lockstep" if self.params["lockstep"] else "real_time",
            "sim_time_s": sim.time_ns * 1e-9, "steps": sim.step_index,
            "wall_time_s": wall_elapsed_s,
            "achieved_rate_hz": achieved_rate_hz,
            "airspeed_requested_m_s": report.requested_m_s, "airspeed_m_s": report.applied_m_s,
            "airspeed_clamped": report.clamped, "airspeed_clamped_count": sim.clamp_count,
            "tip_displacement_m": sim.tip_displacement_m, "max_abs_tip_m": sim.max_abs_tip_m,
            "actuator_voltage_v": sim.actuator_v.tolist(), "command_stale": self.command_stale,
            "stale_events": self.command.stale_events, "diverged": sim.diverged,
            "divergence_reason": sim.divergence_reason, "discretisations": sim.discretisations,
            "waiting_for": self.waiting_for,
            "active_faults": ",".join(f.id for f, _, _ in self.faults.active),
        }
        values.update(self.stats.summary())
        if self.params["lockstep"]:
            values.update({"time_policy": "lockstep", "real_time_factor": achieved_rate_hz * sim.dt_s})
        else:
            wall_ns = 0 if self._run_wall_start_ns is None else time.perf_counter_ns() - self._run_wall_start_ns
            values.update(self.pause.summary(sim.time_ns, wall_ns))
        stamp_ns = sim.time_ns
        if sim.diverged:
            level, message = ERROR, f"diverged: {sim.divergence_reason}"
        elif report.clamped:
            level, message = WARN, (f"airspeed {report.requested_m_s:g} m/s clamped to "
                                    f"{report.applied_m_s:g} m/s (model range)")
        elif self.command_stale and sim.step_index > 0:
            level, message = WARN, "actuator command stale: 0 V applied"
        else:
            level, message = OK, "running"
        self.publish_status(level, message, values, stamp_ns)

    # ------------------------------------------------------------------ loops
    def run(self) -> None:
        if self.params["lockstep"]:
            self._run_lockstep()
        else:
            self._run_real_time()

    def _diagnostics_due(self, state: dict) -> None:
        now = time.perf_counter()
        if now >= state["next"]:
            state["next"] = now + self.params["diagnostics_period_s"]
            self.publish_diagnostics(now - state["t0"])

    def _run_real_time(self) -> None:
        diag = {"next": time.perf_counter(), "t0": time.perf_counter()}
        while not (self.first_airspeed and self._subscribers_ok()):
            self.waiting_for = "airspeed" if not self.first_airspeed else "subscribers"
            self._check_prestart(diag["t0"])
            self._diagnostics_due(diag)
            self.spin_some(0.02)
            if not self.ok():
                return
        self.waiting_for = ""
        period_ns = int(round(self.sim.dt_ns / self.params["real_time_factor"]))
        clock = DeadlineClock(period_ns, time.perf_counter_ns())
        self._run_wall_start_ns = clock.start_ns
        diag["t0"] = time.perf_counter()
        self._apply_inputs(clock.start_ns)
        self._publish_step()
        while self.ok():
            deadline = clock.next_deadline_ns()
            # take the messages (commands, airspeed) as they come until just before the deadline,
            # then sleep the rest precisely: this thread is the only one, nothing takes the GIL
            while True:
                remaining = deadline - time.perf_counter_ns()
                if remaining <= _WAKE_GUARD_NS:
                    break
                self.poll_hot((remaining - _WAKE_GUARD_NS) * 1e-9)
            remaining = deadline - time.perf_counter_ns()
            if remaining > 0:
                time.sleep(remaining * 1e-9)
            now = time.perf_counter_ns()
            due = clock.due_steps(now)
            if due == 0:
                continue
            self.stats.record_wake(now, deadline, due)
            steps, shift = self.pause.steps_after_wake(due, now - deadline)
            if due > 1:  # this process was stalled: not the controller's silence
                self.command.excuse((due - 1) * period_ns * 1e-9)
            if shift:  # slip: simulation time pauses with the host
                clock.shift(shift)
            if self.pause.slip:
                self._slip_wait(clock)
                now = time.perf_counter_ns()
            for _ in range(steps):  # catch_up: missed steps integrated exactly with the inputs in effect
                self._apply_inputs(now)
                self.sim.step()
                self._publish_step()
            clock.advance(steps)
            # housekeeping right after a step, when the next deadline is a whole period away
            self.spin_slow()
            self._diagnostics_due(diag)

    def _slip_wait(self, clock: DeadlineClock) -> None:
        """slip: wait (at most ``slip_max_wait_s``) for the command answering the sample at t_(k-1),
        needed by the step about to be integrated; the wait shifts the deadlines. After a timeout the
        plant goes on with the held command and waits again only once a newer command has come."""
        t_need = self.sim.time_ns - self.sim.dt_ns
        stamp = self.command.stamp_ns
        if t_need < 0 or stamp is None or stamp >= t_need:
            return
        if self._slip_absent_stamp is not None and stamp == self._slip_absent_stamp:
            return
        start = time.perf_counter_ns()
        limit_ns = int(self.params["slip_max_wait_s"] * 1e9)
        timed_out = False
        while self.ok():
            self.poll_hot(0.002)
            stamp = self.command.stamp_ns
            if stamp is not None and stamp >= t_need:
                break
            if time.perf_counter_ns() - start > limit_ns:
                timed_out = True
                self._slip_absent_stamp = stamp
                break
        waited = time.perf_counter_ns() - start
        clock.shift(self.pause.waited(waited, timed_out))
        self.command.excuse(waited * 1e-9)

    def _check_prestart(self, start_s: float, missing: list[str] | None = None) -> None:
        """Raise :class:`StartError` naming what the plant waits for once the start has taken longer
        than ``prestart_timeout_s`` (0: no limit). ``missing``: the lockstep wait's ``command``,
        ``airspeed``, ``subscribers`` (default: the first airspeed and the subscribers)."""
        limit = self.params["prestart_timeout_s"]
        if limit <= 0 or time.perf_counter() - start_s <= limit:
            return
        missing = ["airspeed", "subscribers"] if missing is None else missing
        waiting = []
        if "command" in missing:
            waiting.append(f"the first command on {topics.ACTUATOR_VOLTAGE}")
        if "airspeed" in missing and (not self.first_airspeed or self.params["lockstep"]):
            waiting.append(f"the first airspeed on {topics.AIRSPEED}")
        if "subscribers" in missing:
            waiting += self.missing_subscribers(self.state_pub, self.tip_pub)
            need = self.params["clock_min_subscribers"]
            if self.clock_pub.get_subscription_count() < need:
                waiting += self.missing_subscribers(self.clock_pub, need=need)
        raise StartError(prestart_failure("the plant", limit, waiting))

    def _subscribers_ok(self) -> bool:
        # the state (sensor) and the tip displacement (tunnel) each have one rig subscriber, +1 per recorder
        # or probe (start_min_subscribers); /clock has none of the rig's own (clock_min_subscribers: recorders)
        return (self.subscribers_matched(self.state_pub, self.tip_pub)
                and self.clock_pub.get_subscription_count() >= self.params["clock_min_subscribers"])

    def _lockstep_wait(self, t_need_ns: int, timeout_s: float, resender: FirstStepResender | None,
                       diag: dict) -> bool:
        """Spin until a command and an airspeed stamped >= t_need_ns are in (or declared absent);
        ``resender``: the first step (subscribers must match; step 0 is re-sent until its answers are in).

        Returns False if the node is shutting down.
        """
        start = time.perf_counter()
        while True:
            subscribers_ok = resender is None or self._subscribers_ok()
            now = time.perf_counter()
            status = self.lockstep_wait.check(t_need_ns, self.command.stamp_ns, self.airspeeds.newest_stamp_ns,
                                              subscribers_ok, now - start, timeout_s)
            if status.command_timed_out:
                self.command.stale_events += 1
                self.get_logger().warning(
                    f"lockstep: no actuator command stamped >= {t_need_ns * 1e-9:.6f} s within {timeout_s:g} s: "
                    "commanding 0 V until the controller is back")
            if status.airspeed_timed_out:
                self.get_logger().warning(
                    f"lockstep: no airspeed stamped >= {t_need_ns * 1e-9:.6f} s within {timeout_s:g} s: "
                    "holding the last airspeed until the tunnel is back")
            if resender is not None and resender.due(now, subscribers_ok, status.ready):
                self._publish_step(resend=True)  # late subscribers get step 0 too; a lost answer is asked again
            if status.ready:
                return True
            self.waiting_for = status.waiting_for
            if resender is not None:
                self._check_prestart(start, status.waiting_for.split(","))
            self._diagnostics_due(diag)
            self.spin_some(0.05)
            if not self.ok():
                return False

    def _run_lockstep(self) -> None:
        p = self.params
        diag = {"next": time.perf_counter(), "t0": time.perf_counter()}
        self._publish_step()
        resender: FirstStepResender | None = FirstStepResender(time.perf_counter())
        while self.ok():
            # [t_k, t_k+1) needs the answers to the sample at t_(k-1); the first step waits for the
            # answers to step 0 (the graph is connected), which also serve step 1
            t_need = max(self.sim.time_ns - self.sim.dt_ns, 0)
            timeout_s = p["startup_timeout_s"] if resender is not None else p["lockstep_timeout_s"]
            if not self._lockstep_wait(t_need, timeout_s, resender, diag):
                return
            if resender is not None:
                diag["t0"] = time.perf_counter()
                resender = None
            self.waiting_for = ""
            self._apply_inputs(None)
            self.sim.step()
            self._publish_step()
            self.spin_slow()
            self._diagnostics_due(diag)


def main(args: list[str] | None = None) -> int:
    return run_node(PlantNode, "vscl-rig-plant", args)


if __name__ == "__main__":
    raise SystemExit(main())
