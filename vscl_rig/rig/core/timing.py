"""Absolute-deadline step scheduling and timing statistics (no ROS, no threads).

The plant's real-time thread sleeps to absolute ``time.perf_counter_ns()`` deadlines
``t0 + k * period`` (an rclpy wall timer drifts to 900-950 Hz at 1 kHz on these machines and never
catches up). When it wakes late by more than a period, the missed steps are counted as overruns and
integrated exactly (simulation time never drifts; only the command is late).
"""

from __future__ import annotations

from collections import deque

import numpy as np


class DeadlineClock:
    """Arithmetic of the step deadlines ``start_ns + k * period_ns``.

    Parameters
    ----------
    period_ns : int
        Wall-clock period of one step (simulation step / real-time factor), ns.
    start_ns : int
        Wall-clock time (perf_counter_ns) of step 0.
    """

    def __init__(self, period_ns: int, start_ns: int):
        if period_ns <= 0:
            raise ValueError(f"period_ns={period_ns}: must be > 0")
        self.period_ns = int(period_ns)
        self.start_ns = int(start_ns)
        self.steps_done = 0

    def deadline_ns(self, step: int) -> int:
        """Wall-clock time at which step ``step`` is due."""
        return self.start_ns + step * self.period_ns

    def next_deadline_ns(self) -> int:
        return self.deadline_ns(self.steps_done + 1)

    def due_steps(self, now_ns: int) -> int:
        """Number of steps due at ``now_ns`` (0 if early; > 1 after a stall)."""
        due = (now_ns - self.start_ns) // self.period_ns
        return max(0, int(due) - self.steps_done)

    def advance(self, n: int) -> None:
        self.steps_done += n


class TimingStats:
    """Wake-up lateness, step gaps, overruns and latencies over a bounded recent window.

    Parameters
    ----------
    window : int
        Number of recent samples kept for the percentiles (the maxima are over the whole run).
    """

    def __init__(self, window: int = 60000):
        self.lateness_ns: deque[int] = deque(maxlen=window)
        self.latency_ns: deque[int] = deque(maxlen=window)
        self.max_lateness_ns = 0
        self.longest_gap_ns = 0
        self.overruns = 0
        self._last_wake_ns: int | None = None

    def record_wake(self, now_ns: int, deadline_ns: int, steps_due: int) -> None:
        """Record one wake-up: its lateness, the gap since the last one, the missed steps."""
        late = max(0, now_ns - deadline_ns)
        self.lateness_ns.append(late)
        self.max_lateness_ns = max(self.max_lateness_ns, late)
        if self._last_wake_ns is not None:
            self.longest_gap_ns = max(self.longest_gap_ns, now_ns - self._last_wake_ns)
        self._last_wake_ns = now_ns
        if steps_due > 1:
            self.overruns += steps_due - 1

    def record_latency(self, latency_ns: int) -> None:
        self.latency_ns.append(latency_ns)

    @staticmethod
    def _pct(values, q: float) -> float:
        return float(np.percentile(np.fromiter(values, float), q)) if values else float("nan")

    def summary(self) -> dict[str, float]:
        """Percentiles (us / ms) and counters, for /diagnostics."""
        return {
            "jitter_p50_us": self._pct(self.lateness_ns, 50) / 1e3,
            "jitter_p99_us": self._pct(self.lateness_ns, 99) / 1e3,
            "jitter_max_us": self.max_lateness_ns / 1e3,
            "longest_gap_ms": self.longest_gap_ns / 1e6,
            "overruns": self.overruns,
            "latency_p50_ms": self._pct(self.latency_ns, 50) / 1e6,
            "latency_p99_ms": self._pct(self.latency_ns, 99) / 1e6,
        }
