"""Synthetic modal responses with known frequencies and damping (for tests and examples; no ROS).

Each mode i is ``q_i'' + 2 zeta_i omega_i q_i' + omega_i^2 q_i = f_i(t)`` (zeta may be negative: a
growing mode), omega_i and zeta_i may vary in time (piecewise constant over ``block`` samples), the
force is white noise held over each sample (zero-order hold) and/or an initial condition. Outputs are
``y = q @ shapes.T + noise``. Each block is discretised exactly (zero-order hold).
"""

from __future__ import annotations

import json

import numpy as np
import scipy.linalg

from vscl_rig.analysis.bagio import IncrementalBagWriter, typestore
from vscl_rig.rig import topics
from vscl_rig.rig.core.diagnostics import encode_values, status_name


def zeta_from_g(g: np.ndarray) -> np.ndarray:
    """Damping ratio of a pole with p-k damping g = 2 Re(p)/Im(p): zeta = -g / sqrt(4 + g^2)."""
    g = np.asarray(g, dtype=float)
    return -g / np.sqrt(4.0 + g**2)


def simulate_modes(t_s: np.ndarray, frequency_hz, zeta, shapes: np.ndarray, force_rms=0.0,
                   q0=None, noise_rms=0.0, seed: int = 0, block: int = 10) -> np.ndarray:
    """Simulate modal responses.

    Parameters
    ----------
    t_s : (N,) uniform sample times, s
    frequency_hz, zeta : (n,) constants or callables of time t (s) returning (n,) -- undamped natural
        frequency f = omega/(2 pi) and damping ratio of each mode
    shapes : (m, n) output matrix (channels x modes)
    force_rms : (n,) or scalar RMS of the white modal force per sample
    q0 : (n,) initial modal displacements (velocities zero)
    noise_rms : (m,) or scalar RMS of white measurement noise per channel
    seed : random seed
    block : samples per piecewise-constant parameter block

    Returns
    -------
    y : (N, m) outputs
    """
    rng = np.random.default_rng(seed)
    t_s = np.asarray(t_s, dtype=float)
    dt_s = float(t_s[1] - t_s[0])
    shapes = np.atleast_2d(np.asarray(shapes, dtype=float))
    n_modes = shapes.shape[1]
    freq_const, zeta_const = np.asarray(frequency_hz), np.asarray(zeta)
    freq = frequency_hz if callable(frequency_hz) else (lambda _t: freq_const)
    damp = zeta if callable(zeta) else (lambda _t: zeta_const)
    force = np.broadcast_to(np.asarray(force_rms, dtype=float), (n_modes,))
    x = np.zeros((n_modes, 2))
    if q0 is not None:
        x[:, 0] = q0
    q = np.zeros((t_s.size, n_modes))
    for start in range(0, t_s.size, block):
        stop = min(start + block, t_s.size)
        omega = 2 * np.pi * np.asarray(freq(t_s[start]), dtype=float) * np.ones(n_modes)
        zeta_now = np.asarray(damp(t_s[start]), dtype=float) * np.ones(n_modes)
        # exact ZOH of every mode at once: expm([[A, B], [0, 0]] dt), A = [[0, 1], [-w^2, -2 zeta w]]
        aug = np.zeros((n_modes, 3, 3))
        aug[:, 0, 1] = 1.0
        aug[:, 1, 0] = -(omega**2)
        aug[:, 1, 1] = -2.0 * zeta_now * omega
        aug[:, 1, 2] = 1.0
        phi = scipy.linalg.expm(aug * dt_s)
        ad, bd = phi[:, :2, :2], phi[:, :2, 2]
        w = rng.standard_normal((stop - start, n_modes)) * force
        for k in range(stop - start):
            q[start + k] = x[:, 0]
            x = np.einsum("nij,nj->ni", ad, x) + bd * w[k][:, None]
    y = q @ shapes.T
    noise = np.broadcast_to(np.asarray(noise_rms, dtype=float), (shapes.shape[0],))
    return y + rng.standard_normal(y.shape) * noise


# ---------------------------------------------------------------------------------------- ramp bag
def synthetic_ramp(onset_m_s: float = 195.0, v_start_m_s: float = 150.0, ramp_rate_m_s2: float = 2.0,
                   v_max_m_s: float = 215.0, rate_hz: float = 1000.0, trip_factor: float = 20.0,
                   seed: int = 0):
    """A two-mode 'plate' on an airspeed ramp whose mode 2 damping crosses zero at ``onset_m_s``.

    Mode 1: 25 -> 30 Hz, g = -0.2 (stable). Mode 2 (flutter mode): f = 57 - 0.15 (V - 150) Hz,
    g = 0.0015 (V - onset) (the shape of bkwd1's p-k curves). Random modal forces; the tunnel trips
    (ramps down at 20 m/s^2) when |tip| exceeds ``trip_factor`` x its RMS over the first 5 s.

    Returns
    -------
    dict with t_s, airspeed_m_s, tip_m, sensor_v (N, 1), trip_time_s, trip_airspeed_m_s, and the true
    curves ``frequency_hz(V)`` / ``g(V)`` (callables, (2,) per airspeed)
    """
    t_s = np.arange(0.0, (v_max_m_s - v_start_m_s) / ramp_rate_m_s2 + 1.5, 1.0 / rate_hz)

    def frequency(v):
        return np.array([25.0 + 5.0 * (v - 150.0) / 100.0, 57.0 - 0.15 * (v - 150.0)])

    def g_of_v(v):
        return np.array([-0.2, 0.0015 * (v - onset_m_s)])

    def run(airspeed):
        return simulate_modes(t_s, lambda t: frequency(airspeed(t)),
                              lambda t: zeta_from_g(g_of_v(airspeed(t))),
                              shapes=np.array([[1e-3, 1e-3], [0.4, -0.8]]), force_rms=[2.0, 1.0],
                              seed=seed, block=10)

    def ramp_up(t):
        return min(v_start_m_s + ramp_rate_m_s2 * t, v_max_m_s)

    ramp = ramp_up
    y = run(ramp)
    rms = np.sqrt(np.mean(y[t_s < 5.0, 0] ** 2))
    over = np.nonzero(np.abs(y[:, 0]) > trip_factor * rms)[0]
    trip_time_s = float(t_s[over[0]]) if over.size else None
    if trip_time_s is not None:
        v_trip = ramp_up(trip_time_s)

        def ramp_up_then_down(t):  # ramp down after the trip
            return ramp_up(t) if t < trip_time_s else max(v_start_m_s, v_trip - 20.0 * (t - trip_time_s))

        ramp = ramp_up_then_down
        y = run(ramp)
        keep = t_s <= trip_time_s + 1.0
        t_s, y = t_s[keep], y[keep]
    airspeed = np.array([ramp(t) for t in t_s])
    return {"t_s": t_s, "airspeed_m_s": airspeed, "tip_m": y[:, 0], "sensor_v": y[:, 1:],
            "trip_time_s": trip_time_s, "trip_airspeed_m_s": None if trip_time_s is None else v_trip,
            "frequency_hz": frequency, "g": g_of_v}


def write_ramp_bag(path, data: dict, rig_config: dict | None = None, airspeed_rate_hz: float = 100.0,
                   storage: str = "mcap") -> None:
    """Write :func:`synthetic_ramp` data as a rig bag (same topics and types as the rig)."""
    store = typestore()
    T = store.types
    Time, Header = T["builtin_interfaces/msg/Time"], T["std_msgs/msg/Header"]

    def header(t):
        sec = int(np.floor(t))
        nanosec = int(round((t - sec) * 1e9)) % 1_000_000_000
        return Header(stamp=Time(sec=sec, nanosec=nanosec), frame_id="plate")

    items = []  # (t_s, topic, message)
    for t, z in zip(data["t_s"], data["tip_m"], strict=True):
        items.append((t, topics.TIP_DISPLACEMENT, T["geometry_msgs/msg/PointStamped"](
            header=header(t), point=T["geometry_msgs/msg/Point"](x=0.3, y=0.5, z=float(z)))))
    for t, v in zip(data["t_s"], data["sensor_v"], strict=True):
        items.append((t, topics.SENSOR_VOLTAGE, T["sensor_msgs/msg/JointState"](
            header=header(t), name=[f"afc_sensor{j + 1}" for j in range(v.size)],
            position=np.asarray(v, dtype=float), velocity=np.zeros(0), effort=np.zeros(0))))
    step = max(1, int(round(1.0 / (airspeed_rate_hz * (data["t_s"][1] - data["t_s"][0])))))
    for t, v in zip(data["t_s"][::step], data["airspeed_m_s"][::step], strict=True):
        items.append((t, topics.AIRSPEED, T["geometry_msgs/msg/Vector3Stamped"](
            header=header(t), vector=T["geometry_msgs/msg/Vector3"](x=float(v), y=0.0, z=0.0))))
    if data.get("trip_time_s") is not None:
        kv = T["diagnostic_msgs/msg/KeyValue"]
        values = encode_values({"tripped": True, "trip_airspeed_m_s": float(data["trip_airspeed_m_s"])})
        status = T["diagnostic_msgs/msg/DiagnosticStatus"](
            level=1, name=status_name("tunnel"), message="tripped: tip amplitude over the limit",
            hardware_id="", values=[kv(key=k, value=v) for k, v in values])
        t = data["trip_time_s"]
        items.append((t, topics.DIAGNOSTICS, T["diagnostic_msgs/msg/DiagnosticArray"](header=header(t),
                                                                                  status=[status])))
    items.sort(key=lambda x: x[0])
    writer = IncrementalBagWriter(path, storage)
    for topic, msgtype in ((topics.TIP_DISPLACEMENT, "geometry_msgs/msg/PointStamped"),
                           (topics.SENSOR_VOLTAGE, "sensor_msgs/msg/JointState"),
                           (topics.AIRSPEED, "geometry_msgs/msg/Vector3Stamped"),
                           (topics.DIAGNOSTICS, "diagnostic_msgs/msg/DiagnosticArray"),
                           (topics.RIG_CONFIG, "std_msgs/msg/String")):
        writer.add_topic(topic, msgtype)
    t0_ns = 1_700_000_000_000_000_000
    config = json.dumps(rig_config or {"synthetic": True})
    config_msg = T["std_msgs/msg/String"](data=config)
    writer.write(topics.RIG_CONFIG, store.serialize_cdr(config_msg, "std_msgs/msg/String"), t0_ns)
    for t, topic, msg in items:
        writer.write(topic, store.serialize_cdr(msg, msg.__msgtype__), t0_ns + int(round(t * 1e9)))
    writer.close()
