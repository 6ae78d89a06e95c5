"""Live flutter-test monitor: streaming identification and flutter-speed prediction (no ROS).

:class:`FlutterMonitor` takes the measured signals sample by sample (tip displacement, AFC sensor
voltages, airspeed; never the plant's state) and, every ``step_s`` of simulation time, identifies the
modes of the last ``window_s`` with :func:`vscl_rig.analysis.identification.identify_window` (NExT-ERA,
the offline analysis' identification), tracks them across updates by frequency, and predicts the
flutter or divergence speed with the methods of :mod:`vscl_rig.analysis.prediction`.

Bounded cost: the samples live in a ring buffer of one window; an update identifies one window of fixed
length and fits at most ``fit_span_m_s`` worth of estimates, however long the run. Windows end on a
fixed grid of simulation time (``t_end = k * step_s``), so the live node and a replay of a bag
(:func:`replay`, used by ``vscl-rig analyze``) identify exactly the same windows from the same samples.
A window with a missing sample is skipped (counted in ``skipped_windows``).
"""

from __future__ import annotations

import dataclasses
import math
import threading
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from vscl_rig.analysis.identification import IdentificationSettings, identify_window
from vscl_rig.analysis.prediction import (
    Prediction,
    PredictionSettings,
    damping_extrapolation,
    flutter_margin,
    frequency_extrapolation,
)
from vscl_rig.errors import InputError

#: The window's airspeed is averaged up to this long before its last sample, s.
AIRSPEED_LAG_S = 0.02

#: Smallest significance (slope / its standard deviation) of a rising damping trend.
MIN_TREND_SCORE = 2.0

#: The flutter margin is computed only for a coupled pair found in the data (see ``_predict``).
REQUIRE_PAIR_FOR_MARGIN = True

#: A mode more damped than this (g of its last five estimates, median) is not taken as the critical one:
#: flutter-critical modes are lightly damped, and a heavily damped mode's estimates scatter most.
MAX_CRITICAL_DAMPING = -0.15

#: Columns of one estimate row (the layout of /monitor/estimates; ``track`` was added after the first
#: seven: a reader of the first seven columns by the layout's stride is unaffected).
ESTIMATE_COLUMNS = ("time_s", "airspeed_m_s", "mode", "frequency_hz", "damping_g", "frequency_std_hz",
                    "damping_g_std", "track")


@dataclass
class MonitorSettings:
    """Settings of :class:`FlutterMonitor`.

    Attributes
    ----------
    sample_rate_hz : rate of the measured signals (1 kHz on the rig)
    window_s, step_s : identification window and update period, s of simulation time
    identification : NExT-ERA settings (band 1-200 Hz by default: the plate modes of interest; correlation
        length 0.08 s, the monitor node's ``max_lag_s``: on 2 s windows the damping of a lightly damped
        mode is less biased towards zero than with the 0.15 s of the offline analysis)
    min_energy : modes carrying less of a window's correlation energy are not reported
    track_tolerance : relative frequency change allowed between updates for one tracked mode
    prediction : settings of the prediction methods
    """

    sample_rate_hz: float = 1000.0
    window_s: float = 2.0
    step_s: float = 0.5
    identification: IdentificationSettings = field(
        default_factory=lambda: IdentificationSettings(max_lag_s=0.08, frequency_range_hz=(1.0, 200.0)))
    min_energy: float = 0.01
    track_tolerance: float = 0.15
    prediction: PredictionSettings = field(default_factory=PredictionSettings)

    def __post_init__(self):
        for name in ("sample_rate_hz", "window_s", "step_s"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise InputError(f"{name}={value!r}: must be a positive number")
        if self.window_s * self.sample_rate_hz < 100:
            raise InputError(f"window_s={self.window_s!r}: fewer than 100 samples at {self.sample_rate_hz:g} Hz")


@dataclass(frozen=True)
class MonitorEstimate:
    """One identified mode in one window (one row of /monitor/estimates).

    ``mode`` is the 1-based index by frequency in that window; ``track`` the monitor's tracked-mode id
    (stable across windows).
    """

    time_s: float
    airspeed_m_s: float
    mode: int
    frequency_hz: float
    damping_g: float
    frequency_std_hz: float
    damping_g_std: float
    track: int
    energy: float

    def row(self) -> list[float]:
        return [self.time_s, self.airspeed_m_s, float(self.mode), self.frequency_hz, self.damping_g,
                self.frequency_std_hz, self.damping_g_std, float(self.track)]

    def to_json(self) -> dict:
        return {"time_s": self.time_s, "airspeed_m_s": self.airspeed_m_s, "mode": self.mode,
                "frequency_hz": self.frequency_hz, "damping_g": self.damping_g,
                "frequency_std_hz": self.frequency_std_hz, "damping_g_std": self.damping_g_std,
                "track": self.track, "energy": self.energy}


@dataclass
class MonitorUpdate:
    """What one update produced: the window's estimates and every method's prediction."""

    time_s: float
    airspeed_m_s: float
    estimates: list[MonitorEstimate]
    predictions: list[Prediction]
    critical_track: int | None
    compute_s: float = 0.0


@dataclass(frozen=True)
class WindowJob:
    """A complete window waiting for its identification: last sample index, samples, and the airspeed
    (None: taken from the airspeed history when the job is processed, see :meth:`FlutterMonitor.airspeed_covers`)."""

    k_end: int
    values: np.ndarray
    airspeed_m_s: float | None = None


class _Track:
    def __init__(self, ident: int):
        self.ident = ident
        self.rows: deque[MonitorEstimate] = deque(maxlen=1000)

    @property
    def last_frequency_hz(self) -> float:
        """Median frequency of the last three estimates (one stray estimate does not move the track)."""
        return float(np.median([r.frequency_hz for r in list(self.rows)[-3:]]))

    def arrays(self, min_v: float) -> tuple[np.ndarray, ...]:
        rows = [r for r in self.rows if r.airspeed_m_s >= min_v]
        return tuple(np.array([getattr(r, k) for r in rows]) for k in
                     ("airspeed_m_s", "frequency_hz", "frequency_std_hz", "damping_g", "damping_g_std", "time_s"))


class FlutterMonitor:
    """Streaming identification and prediction (see the module docstring).

    Feed it with :meth:`add_sample` (one sample of every channel, stamped) and :meth:`add_airspeed`;
    each call to :meth:`add_sample` that completes a window on the grid returns a :class:`MonitorUpdate`.
    """

    def __init__(self, settings: MonitorSettings | None = None):
        self.settings = settings or MonitorSettings()
        s = self.settings
        self.dt_s = 1.0 / s.sample_rate_hz
        self.n_window = int(round(s.window_s * s.sample_rate_hz))
        self.n_step = max(1, int(round(s.step_s * s.sample_rate_hz)))
        self._index: deque[int] = deque(maxlen=self.n_window)
        self._values: deque[np.ndarray] = deque(maxlen=self.n_window)
        self._air_t: deque[float] = deque(maxlen=max(16, 4 * self.n_window))
        self._air_v: deque[float] = deque(maxlen=max(16, 4 * self.n_window))
        self._air_lock = threading.Lock()  # the live node adds airspeeds while its worker reads them
        self._channels: int | None = None
        self._first_index: int | None = None
        self.tracks: list[_Track] = []
        self.updates = 0
        self.estimates_count = 0
        self.skipped_windows = 0
        self.max_compute_s = 0.0
        self.last_predictions: list[Prediction] = []
        self._history: deque[MonitorUpdate] = deque()
        self.critical_track: int | None = None
        self.partner_track: int | None = None
        # critical-mode damping summary: highest airspeed up to which its g stayed negative
        self.critical_max_g = -math.inf
        self.critical_negative_up_to_m_s: float | None = None
        self._critical_positive = False
        self._last_g: dict[int, tuple[float, float]] = {}

    # ------------------------------------------------------------------ inputs
    def add_airspeed(self, t_s: float, airspeed_m_s: float) -> None:
        if not (math.isfinite(t_s) and math.isfinite(airspeed_m_s)):
            return
        with self._air_lock:
            if self._air_t and t_s < self._air_t[-1]:
                return
            self._air_t.append(float(t_s))
            self._air_v.append(float(airspeed_m_s))

    def add_sample(self, t_s: float, values, defer: bool = False):
        """One sample of every channel at ``t_s``; returns the update if a window completed (with
        ``defer``: the :class:`WindowJob` to give to :meth:`process`, e.g. on another thread, so that
        taking the samples never waits for an identification)."""
        values = np.asarray(values, dtype=float).ravel()
        if self._channels is None:
            self._channels = values.size
        elif values.size != self._channels:
            raise InputError(f"monitor sample: {values.size} channels, expected {self._channels}")
        if not np.all(np.isfinite(values)):
            return None
        k = int(round(t_s * self.settings.sample_rate_hz))
        if self._index and k <= self._index[-1]:
            return None
        if self._first_index is None:  # the first sample taken
            self._first_index = k
        self._index.append(k)
        self._values.append(values)
        if (k + 1) % self.n_step != 0:  # windows end on the grid t_end = m * step_s (last sample k)
            return None
        if len(self._index) < self.n_window or self._index[-1] - self._index[0] != self.n_window - 1:
            if k - self._first_index >= self.n_window - 1:  # not the start: a sample is missing
                self.skipped_windows += 1
            return None
        job = self._job(k)
        return job if defer else self.process(job)

    def airspeed_at(self, t_s: np.ndarray) -> np.ndarray:
        with self._air_lock:
            air_t, air_v = np.array(self._air_t), np.array(self._air_v)
        if not air_t.size:
            return np.full(np.shape(t_s), np.nan)
        return np.interp(t_s, air_t, air_v)

    def airspeed_covers(self, k_end: int) -> bool:
        """Whether the airspeed the window ending at sample ``k_end`` is averaged over has come (up to
        :data:`AIRSPEED_LAG_S` before its end). The live node waits for it before processing the
        window's job, so that its airspeed is the one a replay of the record computes."""
        with self._air_lock:
            newest = self._air_t[-1] if self._air_t else -math.inf
        return newest >= k_end * self.dt_s - AIRSPEED_LAG_S - 0.5 * self.dt_s

    def window_airspeed(self, k_end: int) -> float:
        """The window's airspeed: the mean over its span up to :data:`AIRSPEED_LAG_S` before its end."""
        t_start, t_end = (k_end - self.n_window + 1) * self.dt_s, k_end * self.dt_s
        return float(np.mean(self.airspeed_at(np.linspace(t_start, t_end - AIRSPEED_LAG_S, 21))))

    # ------------------------------------------------------------------ the update
    def _job(self, k_end: int) -> WindowJob:
        # the airspeed is read when the job is processed: the airspeed of the window's last samples may
        # reach a live node after them (live and replay must agree)
        return WindowJob(k_end, np.array(self._values))

    def process(self, job: WindowJob) -> MonitorUpdate:
        """Identify one window and update the tracks and predictions (jobs in the order made)."""
        import time

        t0 = time.perf_counter()
        s = self.settings
        k_end, y, v = job.k_end, job.values, job.airspeed_m_s
        if v is None:
            v = self.window_airspeed(k_end)
        t_start, t_end = (k_end - self.n_window + 1) * self.dt_s, k_end * self.dt_s
        t_center = 0.5 * (t_start + t_end)
        modes = [m for m in identify_window(y, self.dt_s, s.identification) if m.energy >= s.min_energy]
        modes.sort(key=lambda m: m.frequency_hz)
        tracks = self._assign(modes)
        estimates = [MonitorEstimate(t_center, v, i + 1, m.frequency_hz, m.g, m.frequency_std_hz, m.g_std,
                                     tr, m.energy)
                     for i, (m, tr) in enumerate(zip(modes, tracks, strict=True))]
        for est in estimates:
            track = self._track(est.track)
            track.rows.append(est)
            while track.rows and track.rows[0].airspeed_m_s < v - 2 * s.prediction.fit_span_m_s:
                track.rows.popleft()
        self.tracks = [tr for tr in self.tracks if tr.rows and tr.rows[-1].time_s >= t_center - 20 * s.step_s]
        update = MonitorUpdate(t_center, v, estimates, [], None)
        self._history.append(update)
        while self._history and self._history[0].airspeed_m_s < v - 2 * s.prediction.fit_span_m_s:
            self._history.popleft()
        while len(self._history) > 4 * int(s.prediction.fit_span_m_s / max(s.step_s, 1e-9)) + 16:
            self._history.popleft()  # a long hold at one airspeed: keep the window count bounded
        predictions = self._predict(v) if np.isfinite(v) else []
        self.updates += 1
        self.estimates_count += len(estimates)
        self.last_predictions = predictions
        self._summarise(estimates)
        dt = time.perf_counter() - t0
        self.max_compute_s = max(self.max_compute_s, dt)
        update.predictions, update.critical_track, update.compute_s = predictions, self.critical_track, dt
        return update

    def _track(self, ident: int) -> _Track:
        for tr in self.tracks:
            if tr.ident == ident:
                return tr
        tr = _Track(ident)
        self.tracks.append(tr)
        return tr

    def _assign(self, modes) -> list[int]:
        """Track id of each mode: the nearest free track in frequency within ``track_tolerance``."""
        tol = self.settings.track_tolerance
        pairs = []
        for i, m in enumerate(modes):
            for tr in self.tracks:
                err = abs(m.frequency_hz - tr.last_frequency_hz) / max(tr.last_frequency_hz, 1e-9)
                if err <= tol:
                    pairs.append((err, i, tr.ident))
        pairs.sort()
        out: dict[int, int] = {}
        used: set[int] = set()
        for _err, i, ident in pairs:
            if i not in out and ident not in used:
                out[i] = ident
                used.add(ident)
        next_id = max([tr.ident for tr in self.tracks] + [0]) + 1
        result = []
        for i in range(len(modes)):
            if i not in out:
                out[i] = next_id
                self.tracks.append(_Track(next_id))
                next_id += 1
            result.append(out[i])
        return result

    # ------------------------------------------------------------------ predictions
    def _predict(self, airspeed_m_s: float) -> list[Prediction]:
        ps = self.settings.prediction
        min_v = airspeed_m_s - ps.fit_span_m_s
        windows = [w for w in self._history if w.airspeed_m_s >= min_v]
        usable = self._persistent_tracks(min_v, len(windows))
        none = [Prediction(m, airspeed_m_s, np.nan, np.nan, np.nan, "none") for m in
                ("damping_extrapolation", "flutter_margin", "frequency_extrapolation")]
        if not usable:
            self.critical_track = None
            return none
        # Every persistent mode's damping fit is examined (the trend scores choose the critical mode
        # when no converging pair does).
        self.per_track = {}
        for tr, (v, f, _f_sd, g, g_sd, _t) in usable:
            self.per_track[tr.ident] = damping_extrapolation(v, g, g_sd, airspeed_m_s, ps, mode=f"track{tr.ident}",
                                                             frequency_hz=f)
        critical, damping = self._critical_mode_damping(usable, windows, none[0])
        # the flutter margin is that of the coupled pair: without one found in the data, none
        margin = self._flutter_margin(self._track(critical), windows, airspeed_m_s,
                                      partner=self.partner_track) if self.partner_track is not None or \
            not REQUIRE_PAIR_FOR_MARGIN else none[1]
        damping, divergence = self._divergence(usable, damping, critical, airspeed_m_s, min_v, none[2])
        flutter = [p.predicted_m_s for p in (damping, margin) if p.kind == "flutter"]
        # a flutter predicted clearly before the divergence (below its interval) comes first
        if divergence.kind == "divergence" and flutter and min(flutter) < divergence.low_m_s:
            divergence = Prediction("frequency_extrapolation", airspeed_m_s, np.nan, np.nan, np.nan, "none",
                                    divergence.based_on_m_s, divergence.mode)
        return [damping, margin, divergence]

    def _persistent_tracks(self, min_v: float, n_windows: int) -> list:
        """Tracks with enough estimates over enough airspeed above ``min_v``, in at least 40 % of the
        windows (a spurious pole of one window never builds a track), with their arrays."""
        ps = self.settings.prediction
        usable = []
        for tr in self.tracks:
            arrays = tr.arrays(min_v)
            if (arrays[0].size >= max(ps.min_points, 0.4 * n_windows)
                    and np.ptp(arrays[0]) >= ps.min_airspeed_spread_m_s):
                usable.append((tr, arrays))
        return usable

    def _critical_mode_damping(self, usable, windows, no_prediction: Prediction) -> tuple[int, Prediction]:
        """Choose the critical mode (``critical_track``, ``partner_track``): (its track, its damping fit).

        A binary flutter is a coalescence: the two modes of the coupled pair move towards each other in
        frequency as the airspeed rises. The pair whose frequency ratio falls most significantly (at least
        MIN_TREND_SCORE) is the coupled pair and its less damped member the critical mode. Without such a
        pair: the mode whose damping rises most significantly (slope of the damping fit at the newest
        airspeed over its standard deviation); else the least damped, whose damping shows no trend to
        extrapolate (no damping prediction then)."""
        light = {tr.ident for tr, arrays in usable if float(np.median(arrays[3][-5:])) > MAX_CRITICAL_DAMPING}
        pair = self._coupled_pair(usable, windows)
        rising = [(d.trend_score, ident) for ident, d in self.per_track.items()
                  if ident in light and np.isfinite(d.trend_score) and d.trend_score >= MIN_TREND_SCORE]
        g_recent = {tr.ident: float(np.median(arrays[3][-5:])) for tr, arrays in usable}
        if pair is not None:
            self.critical_track = max(pair, key=lambda ident: g_recent[ident])
            self.partner_track = pair[0] if self.critical_track == pair[1] else pair[1]
            damping = self.per_track[self.critical_track]
            if not (damping.trend_score >= MIN_TREND_SCORE):
                # a flat or falling damping trend says nothing of where it crosses zero
                damping = dataclasses.replace(no_prediction, based_on_m_s=damping.based_on_m_s, mode=damping.mode)
            return self.critical_track, damping
        self.partner_track = None
        if rising:
            self.critical_track = max(rising)[1]
            return self.critical_track, self.per_track[self.critical_track]
        self.critical_track = max(usable, key=lambda item: float(np.median(item[1][3][-3:])))[0].ident
        return self.critical_track, no_prediction

    def _divergence(self, usable, damping: Prediction, critical: int, airspeed_m_s: float, min_v: float,
                    no_prediction: Prediction) -> tuple[Prediction, Prediction]:
        """The lowest mode whose frequency falls towards zero (a divergence prediction), and the damping
        prediction relabelled a divergence when the ``critical`` track's own frequency reaches zero where its
        damping does (the frequency of a flutter mode falls too, as it coalesces, but not to zero there)."""
        ps = self.settings.prediction
        divergence = no_prediction
        for tr, (tv, tf, tf_sd, *_rest) in sorted(usable, key=lambda item: item[0].last_frequency_hz):
            candidate = frequency_extrapolation(tv, tf, tf_sd, airspeed_m_s, ps, mode=f"track{tr.ident}")
            if candidate.kind == "divergence" and (divergence.kind == "none"
                                                    or candidate.predicted_m_s < divergence.predicted_m_s):
                divergence = candidate
        if damping.kind == "flutter":
            tv, tf, tf_sd = self._track(critical).arrays(min_v)[:3]
            own = frequency_extrapolation(tv, tf, tf_sd, airspeed_m_s, ps, mode=f"track{critical}")
            if own.kind == "divergence" and own.predicted_m_s <= 1.1 * damping.predicted_m_s:
                damping = dataclasses.replace(damping, kind="divergence")
                if divergence.kind == "none" or own.predicted_m_s < divergence.predicted_m_s:
                    divergence = own
        return damping, divergence

    def _coupled_pair(self, usable, windows) -> tuple[int, int] | None:
        """The two persistent tracks converging most significantly in frequency (see :meth:`_predict`):
        a straight line of log(f_high/f_low) against airspeed over the windows where both were
        identified, its slope over its standard deviation at most -MIN_TREND_SCORE; None if no pair."""
        ps = self.settings.prediction
        idents = [tr.ident for tr, _arrays in usable]
        best, best_score = None, -MIN_TREND_SCORE
        for i, a in enumerate(idents):
            for b in idents[i + 1:]:
                v, ratio = [], []
                for w in windows:
                    ea = next((e for e in w.estimates if e.track == a), None)
                    eb = next((e for e in w.estimates if e.track == b), None)
                    if ea is not None and eb is not None:
                        v.append(w.airspeed_m_s)
                        ratio.append(abs(math.log(eb.frequency_hz / ea.frequency_hz)))
                if len(v) < ps.min_points or np.ptp(v) < ps.min_airspeed_spread_m_s:
                    continue
                v_, r_ = np.array(v), np.array(ratio)
                design = np.column_stack([v_ - v_.mean(), np.ones_like(v_)])
                coef, *_ = np.linalg.lstsq(design, r_, rcond=None)
                resid = r_ - design @ coef
                dof = max(v_.size - 2, 1)
                slope_sd = math.sqrt(max(float(resid @ resid) / dof, 1e-12) / float(np.sum((v_ - v_.mean()) ** 2)))
                score = float(coef[0]) / slope_sd
                if score < best_score:
                    best, best_score = (a, b), score
        return best

    def _flutter_margin(self, crit: _Track, windows: list[MonitorUpdate], airspeed_m_s: float,
                        partner: int | None = None) -> Prediction:
        """Zimmerman-Weissenburger margin of the critical mode and its partner: the ``partner`` track
        (the coupled pair) or, in each window, the other identified mode nearest to it in frequency (log
        scale) within a factor of 4."""
        a_rows, b_rows = [], []
        partner_f = self._track(partner).last_frequency_hz if partner is not None else math.nan
        for w in windows:
            mine = [e for e in w.estimates if e.track == crit.ident]
            if not mine:
                continue
            c = mine[0]
            if partner is not None:
                # the partner's track, or (where the track was not continued in that window) the mode
                # nearest to its frequency within the tracking tolerance
                others = [e for e in w.estimates if e.track == partner] or [
                    e for e in w.estimates if e.track != crit.ident
                    and abs(e.frequency_hz / partner_f - 1.0) <= self.settings.track_tolerance]
            else:
                others = [e for e in w.estimates if e.track != crit.ident
                          and abs(math.log(e.frequency_hz / c.frequency_hz)) < math.log(4.0)]
            if not others:
                continue
            partner_est = min(others, key=lambda e: abs(math.log(e.frequency_hz / c.frequency_hz)))
            lo, hi = sorted((c, partner_est), key=lambda e: e.frequency_hz)
            a_rows.append(lo)
            b_rows.append(hi)
        def cols(rows: list[MonitorEstimate]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
            f, f_sd, g, g_sd = (np.array([getattr(r, k) for r in rows]) for k in
                                ("frequency_hz", "frequency_std_hz", "damping_g", "damping_g_std"))
            return f, f_sd, g, g_sd
        return flutter_margin(np.array([r.airspeed_m_s for r in a_rows]), *cols(a_rows), *cols(b_rows),
                              airspeed_m_s, self.settings.prediction,
                              mode=f"track{crit.ident}+" + (f"track{partner}" if partner is not None else "partner"))

    def _summarise(self, estimates: list[MonitorEstimate]) -> None:
        """The critical mode's sustained damping: the smaller g of two successive estimates of its
        track (one stray window does not count), its largest value, and the highest airspeed up to which
        it stayed negative. As for the tunnel's damping rule, an estimate counts as positive when it is
        so by more than twice its stated spread (g - 2 g_std >= 0): a scattered estimate of a poorly
        identified window does not end the negative range."""
        for est in estimates:
            previous = self._last_g.get(est.track)
            lower = est.damping_g - 2.0 * (est.damping_g_std if math.isfinite(est.damping_g_std) else 0.0)
            self._last_g[est.track] = (est.damping_g, lower)
            if est.track != self.critical_track or previous is None:
                continue
            sustained = min(previous[0], est.damping_g)
            self.critical_max_g = max(self.critical_max_g, sustained)
            if min(previous[1], lower) >= 0:
                self._critical_positive = True
            elif not self._critical_positive:
                self.critical_negative_up_to_m_s = max(self.critical_negative_up_to_m_s or -math.inf,
                                                       est.airspeed_m_s)
        for track in [t for t in self._last_g if t not in {e.track for e in estimates}]:
            del self._last_g[track]


def monitor_settings(params: dict | None = None) -> MonitorSettings:
    """:class:`MonitorSettings` from the monitor node's parameters (defaults:
    :data:`vscl_rig.rig.core.params.MONITOR_PARAMS`); ``vscl-rig analyze`` uses the same."""
    from vscl_rig.rig.core.params import MONITOR_PARAMS

    p = {spec.name: spec.default for spec in MONITOR_PARAMS}
    p.update(params or {})
    return MonitorSettings(
        sample_rate_hz=float(p["sample_rate_hz"]), window_s=float(p["window_s"]), step_s=float(p["step_s"]),
        identification=IdentificationSettings(max_lag_s=float(p["max_lag_s"]),
                                              frequency_range_hz=(1.0, float(p["frequency_max_hz"]))),
        min_energy=float(p["min_energy"]),
        prediction=PredictionSettings(fit_span_m_s=float(p["fit_span_m_s"]), min_points=int(p["min_points"]),
                                      min_q_span_fraction=float(p["min_q_span_fraction"]),
                                      overlap=max(1.0, float(p["window_s"]) / float(p["step_s"]))))


def replay(t_s: np.ndarray, channels: np.ndarray, airspeed_t_s: np.ndarray, airspeed_m_s: np.ndarray,
           settings: MonitorSettings | None = None) -> tuple[FlutterMonitor, list[MonitorUpdate]]:
    """Run a :class:`FlutterMonitor` over a whole record (a bag's signals), as the live node would.

    The airspeed is fed up to each sample's time before the sample (the live node has the airspeed of
    a step before the step's response).
    """
    monitor = FlutterMonitor(settings)
    channels = np.asarray(channels, dtype=float)
    if channels.ndim == 1:
        channels = channels[:, None]
    updates = []
    j = 0
    air_t = np.asarray(airspeed_t_s, dtype=float)
    air_v = np.asarray(airspeed_m_s, dtype=float)
    for i, t in enumerate(np.asarray(t_s, dtype=float)):
        while j < air_t.size and air_t[j] <= t + 1e-12:
            monitor.add_airspeed(air_t[j], air_v[j])
            j += 1
        update = monitor.add_sample(t, channels[i])
        if update is not None:
            updates.append(update)
    return monitor, updates


def analyze_monitor(signals, settings: MonitorSettings | None = None) -> dict:
    """The live monitor's estimates and predictions recomputed from a bag's signals
    (:class:`~vscl_rig.analysis.ramp.RampSignals`), by :func:`replay` (the node's own code path), and,
    when the bag recorded /monitor/estimates, how they compare with what the monitor published live."""
    dt = float(np.median(np.diff(signals.t_s)))
    settings = settings or monitor_settings({"sample_rate_hz": round(1.0 / dt, 6)})
    monitor, updates = replay(signals.t_s, signals.channels, signals.airspeed_t_s, signals.airspeed_m_s, settings)
    estimates = [e.to_json() for u in updates for e in u.estimates]
    predictions = [p.to_json() for u in updates for p in u.predictions]
    out = {"estimates": estimates, "predictions": predictions, "estimates_count": len(estimates),
           "updates": len(updates), "skipped_windows": monitor.skipped_windows,
           "critical_max_g": monitor.critical_max_g if math.isfinite(monitor.critical_max_g) else None,
           "damping_negative_up_to_m_s": monitor.critical_negative_up_to_m_s,
           "settings": {"window_s": settings.window_s, "step_s": settings.step_s,
                        "sample_rate_hz": settings.sample_rate_hz, "channels": list(signals.channel_names),
                        "max_lag_s": settings.identification.max_lag_s,
                        "fit_span_m_s": settings.prediction.fit_span_m_s}}
    if signals.monitor_rows:
        out["live_comparison"] = compare_estimates(signals.monitor_rows, [e.row() for u in updates
                                                                          for e in u.estimates])
    return out


def compare_estimates(live_rows, replay_rows) -> dict:
    """Match rows (time_s, airspeed_m_s, mode, f, g, f_std, g_std[, track]) by (time, mode); the windows
    both have, the largest differences (of the columns both have), and the live windows the replay
    lacks (and the other way round)."""
    def key(r):
        return (round(float(r[0]), 4), int(round(r[2])))
    live = {key(r): r for r in live_rows}
    again = {key(r): r for r in replay_rows}
    common = sorted(set(live) & set(again))
    width = min([len(r) for r in list(live.values()) + list(again.values())] or [7])
    diff = np.array([np.abs(np.subtract(live[k][:width], again[k][:width])) for k in common]) if common \
        else np.zeros((0, width))
    live_windows = {k[0] for k in live}
    replay_windows = {k[0] for k in again}
    return {"rows_compared": len(common), "live_rows": len(live), "replay_rows": len(again),
            "windows_only_live": len(live_windows - replay_windows),
            "windows_only_replay": len(replay_windows - live_windows),
            "max_abs_diff": dict(zip(ESTIMATE_COLUMNS[:width], (float(x) for x in diff.max(axis=0)), strict=True))
            if common else None}
