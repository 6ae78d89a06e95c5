"""The monitor in the lockstep (no ROS): :mod:`vscl_rig.rig.core.monitor_sync`.

A toy lockstep graph in one process: the tunnel takes tip samples in order; the monitor handles each
sample after a random delay (its identification time) and publishes its estimates, predictions and
progress, which reach the tunnel in a random order. Whatever the delays, each update must be applied
at the same sample (its window's last sample + the lag), and no sample past that may be processed
before the update is in.
"""

from __future__ import annotations

import numpy as np
import pytest

from vscl_rig.errors import InputError
from vscl_rig.rig.core.monitor_sync import MonitorBarrier, MonitorProgress, is_boundary, steps_per_update


def test_grid_and_the_boundary_a_sample_needs():
    assert steps_per_update(0.5, 1000.0) == 500
    assert is_boundary(499, 500) and not is_boundary(500, 500)
    b = MonitorBarrier(0.5, 1000.0, lag_s=0.1)
    assert b.lag_steps == 100
    assert b.boundary_for(598) == -1  # 499 + 100 = 599 is the first sample that needs window 499
    assert b.boundary_for(599) == 499
    assert b.boundary_for(1098) == 499
    assert b.boundary_for(1099) == 999
    with pytest.raises(InputError, match="step_s"):
        MonitorBarrier(0.0, 1000.0)
    with pytest.raises(InputError, match="lag_s"):
        MonitorBarrier(0.5, 1000.0, lag_s=-1.0)


def test_progress_reports_boundaries_the_first_sample_and_a_jump_over_a_lost_boundary():
    p = MonitorProgress(0.5, 1000.0)
    assert p.report_after(230) == 229  # joined late: nothing owed before its first sample
    assert p.report_after(231) is None
    assert p.report_after(499) == 499
    assert p.report_after(500) is None
    assert p.report_after(1001) == 1001  # sample 999 never came: progress through 1001
    assert MonitorProgress(0.5, 1000.0).report_after(499) == 499


def _run(seed: int, n: int = 3000, lag_s: float = 0.05):
    """The toy graph (see the module docstring); returns {window end: sample where it was applied}
    and the largest number of samples processed ahead of the monitor's progress."""
    rng = np.random.default_rng(seed)
    rate, step_s = 1000.0, 0.2
    barrier = MonitorBarrier(step_s, rate, lag_s=lag_s, timeout_s=1e9)
    progress = MonitorProgress(step_s, rate)
    n_step = steps_per_update(step_s, rate)
    # (arrival time, kind, payload): a window's last sample, or progress's (done through, updates)
    in_flight: list[tuple[float, str, int | tuple[int, int]]] = []
    clock = 0.0
    applied, updates, k, ahead = {}, 0, 0, 0
    monitor_busy_until = 0.0
    fed = 0  # next sample the monitor handles
    while k < n:
        clock += 1.0
        # the monitor handles the samples produced so far, slowly at random
        while fed <= k and clock >= monitor_busy_until:
            done = progress.report_after(fed)
            if is_boundary(fed, n_step) and fed >= 2 * n_step - 1:  # a full window: an update
                monitor_busy_until = clock + rng.exponential(150.0)
                updates += 1
                for kind in ("estimates", "predictions"):
                    in_flight.append((monitor_busy_until + rng.uniform(0, 30), kind, fed))
            if done is not None:
                in_flight.append((monitor_busy_until + rng.uniform(0, 30), "progress", (done, updates)))
            fed += 1
        for item in sorted(i for i in in_flight if i[0] <= clock):
            in_flight.remove(item)
            _t, kind, payload = item
            if kind == "estimates":
                barrier.on_estimates(payload)
            elif kind == "predictions":
                assert isinstance(payload, int)
                barrier.on_predictions(payload, payload)
            else:
                assert isinstance(payload, tuple)
                barrier.on_progress(*payload)
        # the tunnel: the next sample if the barrier lets it through
        if barrier.check(k, 0.0).ready:
            for est, pred in barrier.due(k):
                assert est == pred
                applied[pred] = k
            ahead = max(ahead, k - barrier.done_through)
            k += 1
    return applied, ahead


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_updates_act_at_the_same_sample_whatever_the_monitor_delay(seed):
    applied, ahead = _run(seed)
    assert len(applied) >= 10
    for window_end, k in applied.items():
        assert k == window_end + 50  # lag 0.05 s at 1 kHz
    assert ahead <= 50 + steps_per_update(0.2, 1000.0)  # never beyond the next boundary + lag
    assert applied == _run(seed + 100)[0]


def test_silent_monitor_is_declared_absent_then_waited_for_again():
    b = MonitorBarrier(0.5, 1000.0, lag_s=0.0, timeout_s=2.0)
    assert b.check(498, 0.0).ready  # before the first boundary
    status = b.check(499, 1.0)  # lag 0: the boundary sample waits for its own window's update
    assert not status.ready and status.waiting_for == "progress" and status.boundary == 499
    status = b.check(499, 2.5)
    assert status.ready and status.timed_out and b.absent and b.timeouts == 1
    assert b.check(1000, 0.0).ready  # absent: no waiting
    b.on_progress(999, 1)
    assert not b.absent
    status = b.check(1000, 0.0)
    assert not status.ready and status.waiting_for == "messages"  # its estimates and predictions
    b.on_estimates("e")
    b.on_predictions(999, "p")
    assert b.check(1000, 0.0).ready
    assert b.due(998) == [] and b.due(999) == [("e", "p")]


def test_lockstep_profile_starts_at_time_zero_whichever_sample_comes_first():
    from vscl_rig.rig.core.tunnel_logic import AirspeedProfile, TunnelLogic

    ramp = [{"ramp": {"to_m_s": 220.0, "rate_m_s2": 2.0}}]
    a, b = TunnelLogic(AirspeedProfile(150.0, ramp)), TunnelLogic(AirspeedProfile(150.0, ramp))
    a.start_profile_at(0.0)
    b.start_profile_at(0.0)
    a.update(0.0)
    b.update(0.001)  # this one missed the first sample
    assert a.update(10.0) == b.update(10.0) == pytest.approx(170.0)
    c = TunnelLogic(AirspeedProfile(150.0, ramp))
    c.update(0.001)
    assert c.update(10.0) == pytest.approx(169.998)  # without: the origin is the first sample taken
