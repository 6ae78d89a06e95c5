"""The open-loop identification excitation (vscl_rig.rig.core.excitation, no ROS)."""

from __future__ import annotations

import numpy as np
import pytest

from vscl_rig.errors import ConfigError
from vscl_rig.rig.core.excitation import Excitation

PERIOD_NS = 1_000_000  # 1 kHz


def _run(exc: Excitation, n: int, limit: float = 1000.0) -> np.ndarray:
    return np.array([exc.command(k * PERIOD_NS, limit) for k in range(n)])


def test_pulses_width_sign_spacing_and_reproducible():
    u = _run(Excitation(1, PERIOD_NS, pulse_v=800.0, pulse_width_s=0.005, pulse_period_s=0.5, seed=7), 60_000)[:, 0]
    assert set(np.unique(u)) <= {-800.0, 0.0, 800.0}
    on = np.flatnonzero(u != 0)
    starts = on[np.r_[True, np.diff(on) > 1]]
    ends = on[np.r_[np.diff(on) > 1, True]]
    assert np.all(ends - starts + 1 == 5)  # 5 ms pulses
    gaps = np.diff(starts) * 1e-3
    assert gaps.min() >= 0.375 - 1e-9 and gaps.max() <= 0.625 + 1e-9  # 0.75-1.25 x 0.5 s
    assert gaps.mean() == pytest.approx(0.5, rel=0.05)  # 119 intervals
    signs = np.sign(u[starts])
    assert abs(signs.mean()) < 0.3 and {-1.0, 1.0} == set(signs)  # random sign, zero mean
    again = _run(Excitation(1, PERIOD_NS, pulse_v=800.0, seed=7), 60_000)[:, 0]
    assert np.array_equal(u, again)


def test_pulse_spectrum_covers_the_monitor_band():
    """The train's spectrum is that of one 5 ms pulse, |sinc(f w)|: within 3 dB up to 89 Hz, first zero
    at 200 Hz (the monitor's upper band edge)."""
    u = _run(Excitation(1, PERIOD_NS, pulse_v=1000.0, pulse_width_s=0.005, seed=3), 100_000)[:, 0]
    f = np.fft.rfftfreq(u.size, 1e-3)
    power = np.abs(np.fft.rfft(u)) ** 2
    def band(lo, hi):
        return power[(f >= lo) & (f < hi)].mean()
    ref = band(5, 15)
    expected = lambda fc: np.sinc(fc * 0.005) ** 2  # noqa: E731 - np.sinc(x) = sin(pi x)/(pi x)
    for lo, hi in ((25, 35), (50, 70), (80, 100), (140, 160)):
        ratio = band(lo, hi) / ref
        assert ratio == pytest.approx(expected(0.5 * (lo + hi)) / expected(10), rel=0.15), (lo, hi)
    assert band(195, 205) / ref < 0.01


def test_white_matches_one_draw_per_sample_and_both_clip():
    exc = Excitation(2, PERIOD_NS, white_rms_v=300.0, seed=3)
    u = _run(exc, 1000, limit=500.0)
    rng = np.random.default_rng(3)
    want = np.clip(np.array([300.0 * rng.standard_normal(2) for _ in range(1000)]), -500, 500)
    assert np.array_equal(u, want)
    both = _run(Excitation(1, PERIOD_NS, white_rms_v=300.0, pulse_v=900.0, seed=3), 20_000, limit=1000.0)
    assert np.abs(both).max() == 1000.0
    assert not Excitation(1, PERIOD_NS).active and not Excitation(0, PERIOD_NS, pulse_v=5.0).active


@pytest.mark.parametrize("kwargs, match", [
    ({"pulse_v": -1.0}, "excitation_pulse_v=-1.0"),
    ({"white_rms_v": float("nan")}, "excitation_rms_v=nan"),
    ({"pulse_v": 10.0, "pulse_width_s": 1e-4}, "excitation_pulse_width_s=0.0001"),
    ({"pulse_v": 10.0, "pulse_width_s": 0.01, "pulse_period_s": 0.02}, "excitation_pulse_period_s=0.02"),
])
def test_bad_settings_name_the_parameter(kwargs, match):
    with pytest.raises(ConfigError, match=match):
        Excitation(1, PERIOD_NS, **kwargs)


def test_switching_pulses_on_checks_the_width_and_period_it_was_made_with():
    """Pulses off at the start accept any width; switching them on at run time (the controller's and the
    plant's set-parameters check) refuses one that does not fit, naming the parameter by its prefix."""
    exc = Excitation(1, PERIOD_NS, pulse_width_s=1e-4, prefix="tip_excitation_", unit="n")
    exc.check_pulses_on(0.0)  # staying off: nothing to check
    with pytest.raises(ConfigError, match=r"tip_excitation_pulse_width_s=0\.0001: must be at least one sample"):
        exc.check_pulses_on(10.0)
    on = Excitation(1, PERIOD_NS, pulse_v=5.0)
    on.check_pulses_on(50.0)  # already on: checked at the start
