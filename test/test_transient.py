"""The source's transient study (its Figs. 14-15): transient vibration of the four tapered plates."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import PLATES, print_table

from vscl_rig.model.aeroelastic.modal import ModalModel
from vscl_rig.model.aeroelastic.transient import newmark
from vscl_rig.model.config import load_plate_config
from vscl_rig.model.control.design import poles_match
from vscl_rig.model.structure.assembly import build_structural_model
from vscl_rig.model.studies.scenarios import transient_scenario

PLATE_NAMES = ["bkwd1", "bkwd2", "frwd1", "frwd2"]


@pytest.fixture(scope="module")
def results():
    out = {}
    for name in PLATE_NAMES:
        model = ModalModel.from_structural(build_structural_model(load_plate_config(PLATES / f"{name}.yaml")))
        out[name] = (model, transient_scenario(model), transient_scenario(model, controlled=True, sigma=10.0))
    rows = [[n, 1e3 * f.tip_peak_m, 1e3 * f.tip_amplitude_last_0p1s_m, 1e3 * c.tip_amplitude_last_0p1s_m,
             f.tip_amplitude_last_0p1s_m / c.tip_amplitude_last_0p1s_m] for n, (_, f, c) in out.items()]
    print_table("tip load of docs/spec.md §4 [mm]", ["plate", "peak", "last 0.1 s", "ctrl last", "ratio"], rows)
    return out


def test_uncontrolled_does_not_decay_and_frwd2_is_largest(results):
    for _, free, _ in results.values():
        after = free.t_s > 0.1
        # no damping: the free vibration after the load keeps its energy; its envelope over the last 0.1 s is
        # comparable to that just after the load (beating between modes, not decay: > 30 %)
        first = np.max(np.abs(free.tip_newmark_m[after & (free.t_s < 0.2)]))
        assert free.tip_amplitude_last_0p1s_m > 0.3 * first
        np.testing.assert_allclose(np.real(free.open_loop_poles), 0.0, atol=1e-6)
    peaks = {n: r[1].tip_peak_m for n, r in results.items()}
    assert max(peaks, key=peaks.__getitem__) == "frwd2"  # its mode 2 (about 48 Hz) is near the 50 Hz load


def test_controlled_poles_placed_and_response_decays(results):
    for _, free, ctrl in results.values():
        assert poles_match(ctrl.closed_loop_poles, ctrl.target_poles, 1e-6)
        np.testing.assert_allclose(np.real(ctrl.closed_loop_poles), -10.0, atol=1e-6)
        # the controlled tip amplitude over 0.4-0.5 s is at least 20x smaller (the source's Figs. 14-15 show more)
        assert free.tip_amplitude_last_0p1s_m / ctrl.tip_amplitude_last_0p1s_m >= 20.0


def test_newmark_and_state_space_agree(results):
    for _, free, ctrl in results.values():
        # max difference < 1 % of peak (dt = 2e-5 s keeps Newmark's period error far below that)
        assert free.newmark_vs_statespace < 0.01
        assert ctrl.newmark_vs_statespace < 0.01


def test_newmark_single_dof_exact_solution():
    """Undamped SDOF under a step force: q = F/w^2 (1 - cos w t); average acceleration converges O(dt^2)."""
    w, F = 2 * np.pi * 20.0, 3.0
    errs = []
    for dt in (1e-3, 5e-4):
        t = np.arange(0, 0.5 + dt / 2, dt)
        q, dq = newmark(np.array([[w * w]]), np.zeros((1, 1)), np.full((t.size, 1), F), t)
        errs.append(np.max(np.abs(q[:, 0] - F / w**2 * (1 - np.cos(w * t)))) / (2 * F / w**2))
    assert errs[1] < 0.02
    assert 3.5 < errs[0] / errs[1] < 4.5  # second-order accuracy
