"""Airspeed-ramp analysis of a recorded bag: signals, sliding-window modes, flutter onset, trip (no ROS).

Pipeline: :func:`extract_signals` (bag -> time-aligned tip displacement, sensor voltages, airspeed,
diagnostics, /rig/config) -> :func:`analyze_ramp` (NExT-ERA on sliding windows, see
:mod:`vscl_rig.analysis.identification`; modes labelled by the model's p-k frequencies when a model is
given, else by frequency tracking; flutter onset where the critical mode's damping g crosses zero;
trip airspeed).

Time base: the header stamps (simulation time) of the messages; the bag's log times only when the
stamps are all zero.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import numpy.typing as npt

from vscl_rig.analysis.bagio import BagContents, read_bag
from vscl_rig.analysis.identification import IdentificationSettings, ModeEstimate, sliding_window_identification
from vscl_rig.errors import BagError
from vscl_rig.rig import topics
from vscl_rig.rig.core.diagnostics import decode_values, node_of
from vscl_rig.rig.core.rig_config import model_file_of

TIP_TOPIC = topics.TIP_DISPLACEMENT
AIRSPEED_TOPIC = topics.AIRSPEED
SENSOR_TOPIC = topics.SENSOR_VOLTAGE
ACTUATOR_TOPIC = topics.ACTUATOR_VOLTAGE
DIAGNOSTICS_TOPIC = topics.DIAGNOSTICS
CONFIG_TOPIC = topics.RIG_CONFIG
MONITOR_ESTIMATES_TOPIC = topics.MONITOR_ESTIMATES
NEEDED_TOPICS = (TIP_TOPIC, AIRSPEED_TOPIC)
LOADED_TOPICS = (TIP_TOPIC, AIRSPEED_TOPIC, SENSOR_TOPIC, ACTUATOR_TOPIC, DIAGNOSTICS_TOPIC, CONFIG_TOPIC,
                 MONITOR_ESTIMATES_TOPIC)


@dataclass
class RampSignals:
    """Signals of one bag, on the simulation time axis (s).

    Attributes
    ----------
    t_s : (N,) uniform time grid of the tip displacement
    channels : (N, m) identification channels: tip displacement (m) then sensor voltages (V)
    channel_names : (m,)
    airspeed_t_s, airspeed_m_s : airspeed samples
    actuator_t_s, actuator_v : actuator voltages (may be empty)
    diagnostics : list of (t_s, name, level, message, {key: value decoded by the node's schema})
    rig_config : parsed /rig/config JSON (None if absent)
    topics : {topic: message count}
    notes : remarks (recovered bag, resampling ...)
    monitor_rows : rows of the live monitor's /monitor/estimates recorded in the bag (the layout's columns:
        8, or 7 in a bag of a monitor that published no track)
    """

    path: Path
    t_s: np.ndarray
    channels: np.ndarray
    channel_names: list[str]
    airspeed_t_s: np.ndarray
    airspeed_m_s: np.ndarray
    actuator_t_s: np.ndarray
    actuator_v: np.ndarray
    diagnostics: list
    rig_config: dict | None
    topics: dict[str, int]
    notes: list[str] = field(default_factory=list)
    monitor_rows: list[tuple[float, ...]] = field(default_factory=list)

    @property
    def tip_displacement_m(self) -> np.ndarray:
        return self.channels[:, 0]

    def airspeed_at(self, t_s) -> np.ndarray:
        return np.interp(t_s, self.airspeed_t_s, self.airspeed_m_s)


def _stamp_s(msg) -> float:
    return msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec


def _times(items, log_times_ns) -> np.ndarray:
    stamps = np.array([_stamp_s(m) for m in items])
    if stamps.size and not np.any(stamps):
        return (np.asarray(log_times_ns, dtype=float) - log_times_ns[0]) * 1e-9
    return stamps


def extract_signals(bag: BagContents | str | Path) -> RampSignals:
    """Time-aligned signals of a bag (see :class:`RampSignals`).

    Raises
    ------
    BagError : the bag lacks /plant/tip_displacement or /tunnel/airspeed, or they are empty
    """
    if not isinstance(bag, BagContents):
        bag = read_bag(bag, topics=LOADED_TOPICS)
    missing = [t for t in NEEDED_TOPICS if bag.topics.get(t) is None or not bag.raw.get(t)]
    if missing:
        raise BagError(
            f"bag {str(bag.path)!r} lacks the topics needed for the analysis: {', '.join(missing)} "
            f"(it has: {', '.join(sorted(bag.topics)) or 'none'})"
        )
    notes = list(bag.notes)
    grid, tip_channel = _tip_on_uniform_grid(bag, notes)
    sensor_names, sensor_channels = _sensor_channels(bag, grid, notes)
    air_t, air_v = _airspeed(bag)
    act = bag.messages(ACTUATOR_TOPIC) if bag.raw.get(ACTUATOR_TOPIC) else []
    act_t = _times([m for _, m in act], [t for t, _ in act]) if act else np.zeros(0)
    act_v = np.array([list(m.position) for _, m in act]) if act else np.zeros((0, 0))
    first_tip_log_ns = bag.raw[TIP_TOPIC][0][0]  # log time of the first message as recorded
    return RampSignals(
        monitor_rows=_monitor_rows(bag),
        path=bag.path, t_s=grid, channels=np.column_stack([tip_channel, *sensor_channels]),
        channel_names=["tip_displacement_m", *sensor_names],
        airspeed_t_s=air_t, airspeed_m_s=air_v, actuator_t_s=act_t, actuator_v=act_v,
        diagnostics=_diagnostics(bag, first_tip_log_ns), rig_config=_rig_config(bag, notes),
        topics={name: info.count for name, info in sorted(bag.topics.items())}, notes=notes,
    )


def _tip_on_uniform_grid(bag: BagContents, notes: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """(uniform time grid at the median step, tip displacement on it); a resampling is noted."""
    tip = bag.messages(TIP_TOPIC)
    tip_t = _times([m for _, m in tip], [t for t, _ in tip])
    tip_z = np.array([m.point.z for _, m in tip])
    order = np.argsort(tip_t, kind="stable")
    tip_t, tip_z = tip_t[order], tip_z[order]
    keep = np.concatenate([[True], np.diff(tip_t) > 0])
    tip_t, tip_z = tip_t[keep], tip_z[keep]
    if tip_t.size < 100:
        raise BagError(f"bag {str(bag.path)!r}: only {tip_t.size} samples on {TIP_TOPIC}")
    dt_s = float(np.median(np.diff(tip_t)))
    grid = tip_t[0] + dt_s * np.arange(int(round((tip_t[-1] - tip_t[0]) / dt_s)) + 1)
    if grid.size != tip_t.size or np.max(np.abs(grid - tip_t)) > 0.01 * dt_s:
        notes.append(f"{TIP_TOPIC}: {tip_t.size} samples resampled to a uniform {1 / dt_s:.6g} Hz grid "
                     f"({grid.size - tip_t.size} missing)")
    return grid, np.interp(grid, tip_t, tip_z)


def _airspeed(bag: BagContents) -> tuple[np.ndarray, np.ndarray]:
    """(times, airspeeds) of the tunnel's airspeed, in time order."""
    air = bag.messages(AIRSPEED_TOPIC)
    air_t = _times([m for _, m in air], [t for t, _ in air])
    air_v = np.array([m.vector.x for _, m in air])
    order = np.argsort(air_t, kind="stable")
    return air_t[order], air_v[order]


def _sensor_channels(bag: BagContents, grid: np.ndarray, notes: list[str]) -> tuple[list[str], list[np.ndarray]]:
    """The sensor voltages on the tip displacement's grid (names, channels): none when the sensor samples
    slower (below 90 % of the grid's samples) or its channel count varies (noted)."""
    sensor = bag.messages(SENSOR_TOPIC) if bag.raw.get(SENSOR_TOPIC) else []
    if not sensor:
        return [], []
    sens_t = _times([m for _, m in sensor], [t for t, _ in sensor])
    widths = {len(m.position) for _, m in sensor}
    if not (len(widths) == 1 and widths.pop() > 0 and sens_t.size >= 0.9 * grid.size):
        notes.append(f"{SENSOR_TOPIC}: not used (sample rate below the tip displacement's or "
                     "varying channel count)")
        return [], []
    values = np.array([list(m.position) for _, m in sensor])
    order = np.argsort(sens_t, kind="stable")
    names = [f"sensor_voltage{j + 1}_v" for j in range(values.shape[1])]
    return names, [np.interp(grid, sens_t[order], values[order, j]) for j in range(values.shape[1])]


def _diagnostics(bag: BagContents, first_tip_log_ns: int) -> list:
    """(t_s, name, level, message, decoded values) of every /diagnostics status; a status without a stamp
    is timed by its log time from the first tip-displacement message."""
    diagnostics = []
    for log_t, msg in (bag.messages(DIAGNOSTICS_TOPIC) if bag.raw.get(DIAGNOSTICS_TOPIC) else []):
        t = _stamp_s(msg) or (log_t - first_tip_log_ns) * 1e-9
        for status in msg.status:
            level = status.level if isinstance(status.level, int) else int.from_bytes(bytes(status.level))
            values = decode_values(node_of(status.name), ((kv.key, kv.value) for kv in status.values))
            diagnostics.append((t, status.name, int(level), status.message, values))
    return diagnostics


def _rig_config(bag: BagContents, notes: list[str]) -> dict | None:
    """The last /rig/config message (else the bag's custom data ``rig_config``), parsed; None if absent."""
    if bag.raw.get(CONFIG_TOPIC):
        text = bag.messages(CONFIG_TOPIC)[-1][1].data
        try:
            return json.loads(text)
        except json.JSONDecodeError:
            notes.append(f"{CONFIG_TOPIC}: not JSON, ignored")
            return None
    if "rig_config" in bag.custom_data:
        try:
            return json.loads(bag.custom_data["rig_config"])
        except json.JSONDecodeError:
            pass
    return None


def _monitor_rows(bag: BagContents) -> list[tuple[float, ...]]:
    """The rows of the live monitor's /monitor/estimates recorded in the bag (the layout's columns: 8,
    or 7 in a bag of a monitor that published no track)."""
    rows: list[tuple[float, ...]] = []
    for _log_t, msg in (bag.messages(MONITOR_ESTIMATES_TOPIC) if bag.raw.get(MONITOR_ESTIMATES_TOPIC) else []):
        data = list(msg.data)
        width = int(msg.layout.dim[1].size) if len(msg.layout.dim) == 2 and msg.layout.dim[1].size >= 7 else 7
        rows += [tuple(data[i : i + width]) for i in range(0, len(data) - width + 1, width)]
    return rows


# ---------------------------------------------------------------------------------------- trip
def find_trip(signals: RampSignals) -> tuple[float | None, float | None, str]:
    """(trip time s, trip airspeed m/s, source) of the safety trip, or (None, None, "none").

    Sources, in order: the tunnel's /diagnostics status with ``tripped`` true (airspeed from
    ``trip_airspeed_m_s`` or ``airspeed_m_s``, else the tunnel airspeed then; time from ``trip_time_s``
    or the stamp; keys of :mod:`vscl_rig.rig.core.diagnostics`); ``airspeed_rampdown``: the airspeed
    falls from its maximum by more than 2 % while the tip amplitude there is near its record maximum;
    ``last_sample``: the tip amplitude peaks at the end of the record (the rig stopped on growth): the
    airspeed at the last sample.
    """
    for t, name, _level, _message, values in signals.diagnostics:
        if node_of(name) == "tunnel" and values.get("tripped") is True:
            if values.get("trip_time_s") is not None:
                t = values["trip_time_s"]
            for key in ("trip_airspeed_m_s", "airspeed_m_s"):
                if values.get(key) is not None:
                    return t, values[key], "diagnostics"
            return t, float(signals.airspeed_at(t)), "diagnostics"
    v, tv = signals.airspeed_m_s, signals.airspeed_t_s
    amplitude = np.abs(signals.tip_displacement_m)
    i_max = int(np.argmax(v))
    if v[-1] < v[i_max] - max(1.0, 0.02 * v[i_max]):
        near = (signals.t_s > tv[i_max] - 2.0) & (signals.t_s <= tv[i_max] + 2.0)
        if near.any() and amplitude[near].max() >= 0.5 * amplitude.max():
            return float(tv[i_max]), float(v[i_max]), "airspeed_rampdown"
    tail = signals.t_s >= signals.t_s[-1] - 0.05 * (signals.t_s[-1] - signals.t_s[0])
    if amplitude[tail].max() >= amplitude.max() and amplitude.max() > 0:
        return float(tv[-1]), float(v[-1]), "last_sample"
    return None, None, "none"


def loop_state(signals: RampSignals) -> str:
    """Whether the run was open or closed loop, from the recorded signals: the controller's
    /diagnostics ``enabled`` key (the rig's controller publishes it), else the actuator voltage
    (a non-zero command = closed loop). Returns "closed loop", "open loop", "open and closed loop"
    (switched during the run) or "not recorded" (neither is in the bag)."""
    enabled = [str(values.get("enabled", "")).strip().lower() in ("true", "1", "yes")
               for _t, name, _level, _message, values in signals.diagnostics
               if node_of(name) == "controller" and values.get("enabled") is not None]
    if enabled:
        if all(enabled):
            return "closed loop"
        return "open loop" if not any(enabled) else "open and closed loop"
    if signals.actuator_v.size:
        return "closed loop" if np.any(np.abs(signals.actuator_v) > 0) else "open loop"
    return "not recorded"


def pk_flutter_mode(curves: dict, flutter_speed_m_s: float | None) -> str | None:
    """The p-k mode whose damping crosses zero at the model's flutter speed (None without one)."""
    if not curves or flutter_speed_m_s is None:
        return None
    return min(curves, key=lambda name: abs(float(np.interp(flutter_speed_m_s, curves[name]["V_m_s"],
                                                             curves[name]["g"]))))


# ---------------------------------------------------------------------------------------- onset
def zero_crossing(v_m_s: npt.ArrayLike, g: npt.ArrayLike, g_std: npt.ArrayLike | None = None
                  ) -> tuple[float | None, float | None]:
    """Airspeed where the damping g crosses zero from below and stays above (flutter onset).

    The first index where the 3-point running median of g turns >= 0 and stays >= 0 for the next (up
    to) three points; the crossing is the root of a weighted straight-line fit of g(V) over the 4 points
    before and after (weights 1/(g_std^2 + 0.002^2)), or linear interpolation if that fit is not rising.

    Returns
    -------
    (onset_m_s, onset_std_m_s) : None if g never crosses zero (or is >= 0 from the start)
    """
    v = np.asarray(v_m_s, dtype=float)
    g = np.asarray(g, dtype=float)
    if v.size < 2:
        return None, None
    order = np.argsort(v, kind="stable")
    v, g = v[order], g[order]
    sd = np.zeros_like(g) if g_std is None else np.asarray(g_std, dtype=float)[order]
    smooth = np.array([np.median(g[max(0, i - 1) : i + 2]) for i in range(g.size)])
    for j in range(1, g.size):
        if smooth[j - 1] < 0 <= smooth[j] and np.all(smooth[j : j + 3] >= 0):
            break
    else:
        return None, None
    lo, hi = max(0, j - 4), min(g.size, j + 4)
    w = 1.0 / (sd[lo:hi] ** 2 + 0.002**2)
    if hi - lo >= 3:
        design = np.column_stack([np.ones(hi - lo), v[lo:hi]])
        cov = np.linalg.inv(design.T @ (w[:, None] * design))
        a, b = cov @ design.T @ (w * g[lo:hi])
        if b > 0:
            onset = -a / b
            if v[lo] <= onset <= v[hi - 1]:
                grad = np.array([-1.0 / b, a / b**2])
                resid = g[lo:hi] - (a + b * v[lo:hi])
                scale = max(1.0, float(np.sum(w * resid**2) / max(1, hi - lo - 2)))
                return float(onset), float(np.sqrt(grad @ cov @ grad * scale))
    v0, v1, g0, g1 = v[j - 1], v[j], smooth[j - 1], smooth[j]
    return float(v0 + (v1 - v0) * (-g0) / (g1 - g0)) if g1 != g0 else float(v1), None


# ---------------------------------------------------------------------------------------- the analysis
@dataclass
class RampAnalysis:
    """Result of :func:`analyze_ramp` (``to_json`` gives the CLI's --json object)."""

    bag: str
    estimates: list[ModeEstimate]
    critical_mode: str | None
    flutter_onset_m_s: float | None
    flutter_onset_std_m_s: float | None
    trip_airspeed_m_s: float | None
    trip_time_s: float | None
    trip_source: str
    max_airspeed_m_s: float
    max_tip_amplitude_m: float
    pk_flutter_speed_m_s: float | None
    pk_flutter_frequency_hz: float | None
    topics: dict[str, int]
    settings: dict
    model_file: str | None = None
    notes: list[str] = field(default_factory=list)
    monitor: dict | None = None
    loop: str = "not recorded"  # open loop / closed loop / open and closed loop, from the recorded signals
    pk_flutter_mode: str | None = None  # the model's flutter mode (p-k), for comparison

    def critical_mode_note(self) -> str:
        """Why the critical mode from data differs from the p-k flutter mode ("" when they agree)."""
        if self.pk_flutter_mode is None or self.critical_mode in (None, self.pk_flutter_mode):
            return ""
        if self.flutter_onset_m_s is None and "closed" in self.loop:
            return (f"closed loop: no identified damping crosses zero, so the critical mode from data is the "
                    f"least damped one ({self.critical_mode}); the controller damps the p-k flutter mode "
                    f"({self.pk_flutter_mode})")
        if self.flutter_onset_m_s is None:
            return (f"no identified damping crosses zero; {self.critical_mode} is the least damped mode in the "
                    f"data (p-k flutter mode {self.pk_flutter_mode})")
        return (f"the mode whose identified damping crosses zero ({self.critical_mode}) is not the p-k flutter "
                f"mode ({self.pk_flutter_mode})")

    def to_json(self) -> dict:
        extra = {"monitor": self.monitor} if self.monitor is not None else {}
        return {**extra,
            "bag": self.bag, "estimates": [e.to_json() for e in self.estimates], "critical_mode": self.critical_mode,
            "flutter_onset_m_s": self.flutter_onset_m_s, "flutter_onset_std_m_s": self.flutter_onset_std_m_s,
            "trip_airspeed_m_s": self.trip_airspeed_m_s, "trip_time_s": self.trip_time_s,
            "trip_source": self.trip_source, "max_airspeed_m_s": self.max_airspeed_m_s,
            "max_tip_amplitude_m": self.max_tip_amplitude_m,
            "pk_flutter_speed_m_s": self.pk_flutter_speed_m_s,
            "pk_flutter_frequency_hz": self.pk_flutter_frequency_hz, "topics": self.topics,
            "model_file": self.model_file, "settings": self.settings, "notes": self.notes,
            "loop": self.loop, "pk_flutter_mode": self.pk_flutter_mode,
            "critical_mode_note": self.critical_mode_note(),
        }

    def estimate_at(self, airspeed_m_s: float, mode: str | None = None) -> ModeEstimate | None:
        """The estimate of ``mode`` (default: the critical mode) nearest in airspeed."""
        mode = mode or self.critical_mode
        rows = [e for e in self.estimates if e.mode == mode]
        return min(rows, key=lambda e: abs(e.airspeed_m_s - airspeed_m_s)) if rows else None


def pk_curves(model) -> dict[str, dict[str, np.ndarray]]:
    """p-k curves of a :class:`~vscl_rig.model.aeroelastic.plant.PlantModel`: {mode: {V_m_s, g, frequency_hz}}."""
    if model is None or model.pk_table is None:
        return {}
    table = np.asarray(model.pk_table)
    return {f"mode{i + 1}": {"V_m_s": table[i, :, 0], "g": table[i, :, 2], "frequency_hz": table[i, :, 3]}
            for i in range(table.shape[0])}


def _label_modes(rows: list[ModeEstimate], curves: dict) -> list[ModeEstimate]:
    """Labelled estimates: nearest p-k frequency at the same airspeed (within 30 %), else frequency tracks
    (tracks of fewer than 3 estimates stay unlabelled, None)."""
    if curves:
        out = []
        for row in rows:
            best, best_err = None, 0.3
            for name, c in curves.items():
                f_pk = np.interp(row.airspeed_m_s, c["V_m_s"], c["frequency_hz"])
                err = abs(row.frequency_hz - f_pk) / max(f_pk, 1e-9)
                if err < best_err:
                    best, best_err = name, err
            out.append(row.labelled(best))
        return out
    tracks: list[list[int]] = []  # indices into rows
    order = sorted(range(len(rows)), key=lambda i: (rows[i].time_s, -rows[i].energy))
    for i in order:
        row = rows[i]
        candidates = [tr for tr in tracks if rows[tr[-1]].time_s < row.time_s
                      and abs(rows[tr[-1]].frequency_hz - row.frequency_hz) <= 0.1 * row.frequency_hz]
        if candidates:
            min(candidates, key=lambda tr: abs(rows[tr[-1]].frequency_hz - row.frequency_hz)).append(i)
        else:
            tracks.append([i])
    tracks = [tr for tr in tracks if len(tr) >= 3]
    tracks.sort(key=lambda tr: np.median([rows[i].frequency_hz for i in tr]))
    label: dict[int, str] = {i: f"mode{k + 1}" for k, tr in enumerate(tracks) for i in tr}
    return [row.labelled(label.get(i)) for i, row in enumerate(rows)]


def analyze_ramp(signals: RampSignals, model=None, window_s: float = 2.0, step_s: float = 0.5,
                 min_energy: float = 0.01, settings: IdentificationSettings | None = None,
                 model_file: str | None = None, progress=None) -> RampAnalysis:
    """Identify frequency and damping along the ramp and find the flutter onset.

    Parameters
    ----------
    signals : :class:`RampSignals`
    model : PlantModel (optional): its p-k table labels the modes and its flutter speed is reported
    window_s, step_s : sliding window length and step, s (a window spans ``window_s`` x ramp rate of
        airspeed: 2 s at 2 m/s^2 is 4 m/s)
    min_energy : modes contributing less than this fraction of a window's correlation energy are dropped
    settings : identification settings (default: :class:`IdentificationSettings`, band from the model)
    progress : callable(done, total, t_center_s), optional: called after each identified window

    Returns
    -------
    :class:`RampAnalysis` with labelled :class:`~vscl_rig.analysis.identification.ModeEstimate` s
    """
    settings = settings or IdentificationSettings()
    curves = pk_curves(model)
    if curves and np.isinf(settings.frequency_range_hz[1]):
        f_max = max(float(np.max(c["frequency_hz"])) for c in curves.values())
        settings.frequency_range_hz = (settings.frequency_range_hz[0], 1.5 * f_max)
    trip_t, trip_v, trip_source = find_trip(signals)
    use = _before_trip(signals, trip_t, window_s)
    windows = sliding_window_identification(signals.t_s[use], signals.channels[use], window_s, step_s, settings,
                                            progress=progress)
    rows = _labelled_estimates(windows, signals, curves, min_energy)
    critical, onset, onset_std = _critical_mode_and_onset(rows)
    notes = list(signals.notes)
    if not rows:
        notes.append("no mode identified (no excitation in the record?)")
    return RampAnalysis(
        bag=str(signals.path), estimates=rows, critical_mode=critical, flutter_onset_m_s=onset,
        flutter_onset_std_m_s=onset_std, trip_airspeed_m_s=trip_v, trip_time_s=trip_t,
        trip_source=trip_source, max_airspeed_m_s=float(np.max(signals.airspeed_m_s)),
        max_tip_amplitude_m=float(np.max(np.abs(signals.tip_displacement_m))),
        pk_flutter_speed_m_s=None if model is None else model.flutter_speed_m_s,
        pk_flutter_frequency_hz=None if model is None else model.flutter_frequency_hz,
        topics=signals.topics,
        settings={"method": settings.method, "window_s": window_s, "step_s": step_s,
                  "max_lag_s": settings.max_lag_s, "orders": list(settings.orders),
                  "n_subwindows": settings.n_subwindows, "channels": signals.channel_names,
                  "min_energy": min_energy},
        model_file=model_file, notes=notes, loop=loop_state(signals),
        pk_flutter_mode=pk_flutter_mode(curves, None if model is None else model.flutter_speed_m_s),
    )


def _before_trip(signals: RampSignals, trip_t: float | None, window_s: float) -> np.ndarray:
    """Mask of the samples on the way up: before the trip (or the airspeed maximum); the whole record when
    that leaves less than one window."""
    t_end = trip_t if trip_t is not None else signals.airspeed_t_s[int(np.argmax(signals.airspeed_m_s))]
    if t_end <= signals.t_s[0] + window_s:
        t_end = signals.t_s[-1]
    use = signals.t_s <= t_end
    if np.count_nonzero(use) < int(window_s / np.median(np.diff(signals.t_s))):
        raise BagError(f"bag {str(signals.path)!r}: record before the trip is shorter than one "
                       f"{window_s} s window")
    return use


def _labelled_estimates(windows, signals: RampSignals, curves: dict, min_energy: float) -> list[ModeEstimate]:
    """The windows' modes above ``min_energy`` at the window's mean airspeed, labelled by the p-k curves
    (unlabelled ones dropped), one per mode and window (the most energetic of split poles), ordered by
    mode and time."""
    rows = []
    for w in windows:
        v = float(np.mean(signals.airspeed_at(np.linspace(w.t_start_s, w.t_end_s, 21))))
        rows += [ModeEstimate.from_modal(m, v, w.t_center_s) for m in w.modes if m.energy >= min_energy]
    rows = [r for r in _label_modes(rows, curves) if r.mode is not None]
    unique: dict[tuple, ModeEstimate] = {}
    for r in rows:
        key = (r.time_s, r.mode)
        if key not in unique or r.energy > unique[key].energy:
            unique[key] = r
    return sorted(unique.values(), key=lambda r: (r.mode, r.time_s))


def _critical_mode_and_onset(rows: list[ModeEstimate]) -> tuple[str | None, float | None, float | None]:
    """(critical mode, flutter onset airspeed, its standard deviation) from the identified damping.

    Of the well-supported modes (found in >= 25 % of the windows), the critical one is the one with the most
    signal energy among those whose damping crosses zero (the onset is that crossing), else the least
    damped one (no onset).
    """
    by_mode: dict[str, list[ModeEstimate]] = {}
    for r in rows:
        by_mode.setdefault(str(r.mode), []).append(r)
    crossings = {}
    for mode, items in by_mode.items():
        c = zero_crossing([r.airspeed_m_s for r in items], [r.damping_g for r in items],
                          [r.damping_g_std for r in items])
        if c[0] is not None:
            crossings[mode] = c
    n_windows = max(1, len({r.time_s for r in rows}))
    supported = {k: v for k, v in by_mode.items() if len(v) >= max(3, 0.25 * n_windows)} or by_mode
    crossing_modes = [k for k in supported if k in crossings]
    if crossing_modes:
        critical = max(crossing_modes, key=lambda k: sum(r.energy for r in supported[k]))
        onset, onset_std = crossings[critical]
        return critical, onset, onset_std
    if supported:
        return max(supported, key=lambda k: max(r.damping_g for r in supported[k])), None, None
    return None, None, None


def model_file_from_config(rig_config: dict | None, bag_path: Path) -> tuple[str | None, str | None]:
    """(model file path, sha256) named in the /rig/config JSON by its keys, the path resolved against the
    working directory or the bag's directory if not absolute."""
    found_path, found_hash = model_file_of(rig_config)
    if found_path is not None and not Path(found_path).is_absolute():
        for base in (Path.cwd(), bag_path.parent, bag_path):
            if (base / found_path).exists():
                found_path = str(base / found_path)
                break
    return found_path, found_hash
