"""The controller node's sensor-data watchdog (no ROS). The control law itself is
:class:`vscl_rig.model.observer.ObserverController`, shared with the offline closed-loop analyses."""

from __future__ import annotations


class Watchdog:
    """Expires when ``feed`` has not been called for ``timeout_s`` (wall time)."""

    def __init__(self, timeout_s: float):
        self.timeout_s = float(timeout_s)
        self._last_s: float | None = None
        self.expirations = 0
        self._expired = False

    def feed(self, now_s: float) -> None:
        self._last_s = now_s
        self._expired = False

    def check(self, now_s: float) -> bool:
        """True while expired (counts each expiry once). Never expires before the first feed."""
        if self._last_s is None:
            return False
        expired = now_s - self._last_s > self.timeout_s
        if expired and not self._expired:
            self.expirations += 1
        self._expired = expired
        return expired
