"""Aerodynamic mesh convergence (``--boxes auto``, vscl_rig.model.aeroelastic.convergence).

The decision logic of the strategies is checked first on a synthetic speed law with a known limit
(``V(nc, ns) = V_inf - a / nc - b / ns``, first order in each direction as the DLM results are), where
every step can be predicted by hand; the predictive strategy also on a law with a chordwise-spanwise
interaction its first-order fit cannot see (its first pair fails the test and it must recover). Then
on real analyses by property: the uniform sequence refines strictly and stops at the first level whose
change is below the tolerance; the directional one moves to the refinement that changed the speed more
and ends with a mesh refined in both directions whose change is below the tolerance; the predictive
one ends the same way after the base mesh, its two refinements and the pair it chose; each level's
speed is what an independent uncached run on that mesh gives, every level is cached, and the config
option turns it on from the CLI. Small base meshes keep it fast; the tolerance is loose for the same
reason (the logic does not depend on it).
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest
import yaml
from conftest import PLATES, REPO, print_table

from vscl_rig.errors import InputError
from vscl_rig.model.aeroelastic.convergence import (
    PREDICTION_MARGIN,
    REFINEMENT_RATIO,
    ConvergenceLevel,
    _directional,
    _predictive,
    _uniform,
    box_sequence,
    mesh_convergence,
)
from vscl_rig.model.aeroelastic.flutter import flutter_analysis
from vscl_rig.model.config import load_plate_config
from vscl_rig.model.structure.assembly import build_structural_model

SPEEDS = np.arange(150.0, 261.0, 10.0)


def test_box_sequence_refines_strictly_by_the_ratio():
    seq = box_sequence((10, 10))
    assert seq[:5] == [(10, 10), (14, 14), (20, 20), (28, 28), (40, 40)]
    assert all(b[0] > a[0] and b[1] > a[1] for a, b in zip(seq, seq[1:], strict=False))
    assert all(nc * ns <= 2000 for nc, ns in seq)
    tall = box_sequence((3, 6), max_boxes=300)
    assert tall[0] == (3, 6) and all(abs(ns / nc - 2.0) < 0.5 for nc, ns in tall)
    assert REFINEMENT_RATIO == pytest.approx(math.sqrt(2.0))
    with pytest.raises(InputError, match="boxes"):
        box_sequence((0, 4))


def _synthetic(v_inf=200.0, a=20.0, b=60.0, law=None):
    """evaluate() of the convergence loops on V = v_inf - a/nc - b/ns (spanwise dominant) or on ``law(nc, ns)``,
    recording calls."""
    calls = []

    def evaluate(boxes, refined, parent):
        speed = v_inf - a / boxes[0] - b / boxes[1] if law is None else law(*boxes)
        calls.append(boxes)
        change = None if parent is None or parent.speed_m_s is None else abs(speed - parent.speed_m_s) / speed
        return ConvergenceLevel(boxes=boxes, n_boxes=boxes[0] * boxes[1], kind="flutter", mode=2, speed_m_s=speed,
                                frequency_hz=50.0, relative_change=change, qhh_s=0.0, qhh_from_cache=False,
                                refined=refined, parent=None if parent is None else parent.boxes)

    return evaluate, calls


def test_directional_criterion_logic_on_a_known_speed_law():
    evaluate, calls = _synthetic()
    tol = 0.005
    converged, reason, final = _directional(evaluate, (4, 4), tol, 20, 10**6)
    assert converged and "both directions" in reason
    # replay by hand: from each mesh, refine chord and span by the ratio, move to the larger change; stop when
    # the two changes sum below tol and the mesh refined in both changes by less than tol
    speed = lambda b: 200.0 - 20.0 / b[0] - 60.0 / b[1]  # noqa: E731
    refine = lambda n: max(int(round(n * REFINEMENT_RATIO)), n + 1)  # noqa: E731
    mesh, expected = (4, 4), [(4, 4)]
    while True:
        chord, span = (refine(mesh[0]), mesh[1]), (mesh[0], refine(mesh[1]))
        expected += [chord, span]
        dc = abs(speed(chord) - speed(mesh)) / speed(chord)
        ds = abs(speed(span) - speed(mesh)) / speed(span)
        if dc + ds < tol:
            both = (chord[0], span[1])
            expected.append(both)
            if abs(speed(both) - speed(mesh)) / speed(both) < tol:
                break
            mesh = both
            continue
        mesh = chord if dc > ds else span
    assert calls == expected and final.boxes == expected[-1]
    # spanwise (b = 3a) is refined more than chordwise, and the result is finer spanwise
    assert final.boxes[1] > 2 * final.boxes[0]
    # the criterion bounds the change of a uniform refinement, not the error: first order, error ~ change/(r-1)
    err = (200.0 - final.speed_m_s) / 200.0
    assert final.relative_change < tol < err < final.relative_change / (REFINEMENT_RATIO - 1) * 1.2
    # and the first-order Richardson estimate from the result and its parent recovers the limit
    parent_speed = speed(final.parent)
    h = math.sqrt(final.n_boxes / (final.parent[0] * final.parent[1]))
    richardson = final.speed_m_s + (final.speed_m_s - parent_speed) / (h - 1.0)
    assert abs(richardson - 200.0) < 0.25 * abs(final.speed_m_s - 200.0)


def _refine(n):
    return max(int(round(n * REFINEMENT_RATIO)), n + 1)


@pytest.mark.parametrize("a, b", [(20.0, 60.0), (9.45, 69.0), (-1.0, 47.0)])
def test_predictive_criterion_logic_on_a_known_speed_law(a, b):
    """On an exact first-order law the fit on the base mesh and its two refinements is exact, so the pair
    computed next is, by brute force over the lattice, the cheapest one whose true change is below
    PREDICTION_MARGIN x tol, and it meets the criterion at once: five meshes in all."""
    speed = lambda m: 200.0 - a / m[0] - b / m[1]  # noqa: E731
    evaluate, calls = _synthetic(a=a, b=b)
    tol = 0.005
    converged, reason, final = _predictive(evaluate, (10, 10), tol, 20, 2500)
    assert converged and "both directions" in reason
    assert calls[:3] == [(10, 10), (14, 10), (10, 14)] and len(calls) == 5
    pair, both = calls[3], calls[4]
    assert both == (_refine(pair[0]), _refine(pair[1])) and final.boxes == both and final.parent == pair
    change = abs(speed(both) - speed(pair)) / speed(both)
    assert final.relative_change == pytest.approx(change) and change < PREDICTION_MARGIN * tol

    def lattice(n):
        out = [n]
        while out[-1] < 2500:
            out.append(_refine(out[-1]))
        return out

    costs = {}
    for nc in lattice(10):
        for ns in lattice(10):
            fine = (_refine(nc), _refine(ns))
            true_change = abs(speed(fine) - speed((nc, ns))) / speed(fine)
            if fine[0] * fine[1] <= 2500 and true_change < PREDICTION_MARGIN * tol:
                costs[(nc, ns)] = sum((m[0] * m[1]) ** 3 for m in ((nc, ns), fine) if m not in calls[:3])
    assert costs[pair] == min(costs.values())
    # fewer meshes than the directional walk to the same criterion
    evaluate, walk = _synthetic(a=a, b=b)
    assert _directional(evaluate, (10, 10), tol, 20, 2500)[0] and len(walk) > len(calls)


def test_predictive_recovers_when_the_law_it_fitted_is_wrong():
    """A chordwise term that grows with the spanwise count (narrow boxes), ``c ns / nc^2``, is nearly invisible
    on 10x10 and its two refinements: the first pair's change exceeds the tolerance, and the strategy goes on
    from the finer mesh of that pair until a pair meets the criterion (never reporting the failed one)."""
    law = lambda nc, ns: 200.0 - 9.0 / nc - 60.0 / ns - 3.0 * ns / nc**2  # noqa: E731
    evaluate, calls = _synthetic(law=law)
    levels = []

    def evaluate_and_keep(*args):
        levels.append(evaluate(*args))
        return levels[-1]

    converged, reason, final = _predictive(evaluate_and_keep, (10, 10), 0.005, 20, 2500)
    failed = [lv for lv in levels if lv.refined == "both" and lv.relative_change >= 0.005]
    assert failed and levels.index(failed[0]) < len(levels) - 1  # the first pair failed, more meshes followed
    assert converged and final.refined == "both" and final.relative_change < 0.005
    assert abs(law(*final.boxes) - law(*final.parent)) / law(*final.boxes) < 0.005
    assert final.parent == failed[-1].boxes or final.parent[0] >= failed[-1].boxes[0]
    # the box limit ends it unconverged, with the reason
    evaluate, _ = _synthetic(law=law)
    converged, reason, _ = _predictive(evaluate, (10, 10), 0.005, 20, 1200)
    assert not converged and "exceeds 1200 boxes" in reason


def test_predictive_walks_when_a_crossing_appears_inside_the_sweep():
    """No crossing on the base mesh (it lies beyond the sweep there): no law can be fitted, the directional
    walk takes over and ends with its criterion."""
    evaluate, calls = _synthetic()
    seen = {}

    def edge(boxes, refined, parent):  # cached by mesh, as mesh_convergence's evaluate is
        if boxes not in seen:
            seen[boxes] = _edge(boxes, refined, parent)
        return seen[boxes]

    def _edge(boxes, refined, parent):
        level = evaluate(boxes, refined, parent)
        if boxes[0] * boxes[1] > 16:
            return level
        return ConvergenceLevel(boxes=boxes, n_boxes=level.n_boxes, kind=None, mode=None, speed_m_s=None,
                                frequency_hz=None, relative_change=None, qhh_s=0.0, qhh_from_cache=False,
                                refined=refined, parent=level.parent)

    converged, reason, final = _predictive(edge, (4, 4), 0.005, 20, 10**6)
    assert converged and "both directions" in reason and final.relative_change < 0.005
    assert calls[:3] == [(4, 4), (6, 4), (4, 6)] and calls[3] == (6, 6)  # the walk's "refine both" step


def test_uniform_criterion_logic_and_limits_on_a_known_speed_law():
    evaluate, calls = _synthetic()
    converged, _, final = _uniform(evaluate, (4, 4), 0.005, 20, 10**6)
    seq = box_sequence((4, 4), max_levels=20, max_boxes=10**6)
    assert converged and calls == seq[:len(calls)] and final.boxes == calls[-1]
    changes = [abs(evaluate(b, "both", None).speed_m_s - evaluate(a, "both", None).speed_m_s) / (200.0 - 20.0 / b[0] -
               60.0 / b[1]) for a, b in zip(calls, calls[1:], strict=False)]
    assert changes[-1] < 0.005 and all(c >= 0.005 for c in changes[:-1])
    # the box limit ends either strategy unconverged, with the reason
    evaluate, _ = _synthetic()
    converged, reason, _ = _directional(evaluate, (4, 4), 0.005, 20, 60)
    assert not converged and "exceeds 60 boxes" in reason
    evaluate, _ = _synthetic()
    converged, reason, _ = _uniform(evaluate, (4, 4), 0.005, 20, 60)
    assert not converged and "finest level" in reason


@pytest.fixture(scope="module")
def swept30():
    config = load_plate_config(PLATES / "swept30_bkwd.yaml")
    return config, build_structural_model(config, n_modes=3)


def test_uniform_mesh_convergence_stops_at_the_first_level_below_the_tolerance(swept30, tmp_path, monkeypatch):
    monkeypatch.setenv("VSCL_RIG_CACHE", str(tmp_path))
    config, model = swept30
    tol = 0.02
    conv = mesh_convergence(config, SPEEDS, tolerance=tol, base_boxes=(3, 3), structural_model=model,
                            strategy="uniform")
    rows = [[f"{lv.boxes[0]}x{lv.boxes[1]}", lv.kind, lv.speed_m_s,
             "" if lv.relative_change is None else f"{100 * lv.relative_change:.2f} %"] for lv in conv.levels]
    print_table("swept30_bkwd mesh convergence, uniform (3 modes)", ["boxes", "crossing", "V m/s", "change"], rows)
    final = conv.final
    assert conv.converged and final is conv.levels[-1]
    assert final.relative_change is not None and final.relative_change < tol
    assert all(lv.relative_change is not None and lv.relative_change >= tol for lv in conv.levels[1:-1])
    assert [lv.boxes for lv in conv.levels] == box_sequence((3, 3))[:len(conv.levels)]
    assert final.kind == "flutter" and final.mode == 2
    # the reported level is an ordinary analysis on that mesh
    k_list = conv.analysis.gaf.k
    direct = flutter_analysis(config, SPEEDS, boxes=final.boxes, structural_model=model, k_list=k_list,
                              use_cache=False)
    crossing = direct.result.first("flutter")
    assert crossing is not None and final.speed_m_s is not None, "no flutter crossing on the final mesh"
    assert crossing.speed_m_s == pytest.approx(final.speed_m_s, abs=1e-9)
    # first-order Richardson estimate lies beyond the last level, on the side the sequence moves to
    previous = conv.levels[-2]
    assert previous.speed_m_s is not None and conv.extrapolated_m_s is not None
    sign = np.sign(final.speed_m_s - previous.speed_m_s)
    assert sign * (conv.extrapolated_m_s - final.speed_m_s) >= 0
    again = mesh_convergence(config, SPEEDS, tolerance=tol, base_boxes=(3, 3), structural_model=model,
                             strategy="uniform")
    assert all(lv.qhh_from_cache for lv in again.levels)
    assert [lv.speed_m_s for lv in again.levels] == [lv.speed_m_s for lv in conv.levels]


# predictive from 4x4: the law fitted on 3x3 (pre-asymptotic, 157-167 m/s) sends it to 23x33 (9 s here)
@pytest.mark.parametrize("strategy, base", [("directional", (3, 3)), ("predictive", (4, 4))])
def test_refining_mesh_convergence_on_a_real_plate(swept30, tmp_path, monkeypatch, strategy, base):
    monkeypatch.setenv("VSCL_RIG_CACHE", str(tmp_path))
    config, model = swept30
    tol = 0.02
    conv = mesh_convergence(config, SPEEDS, tolerance=tol, base_boxes=base, structural_model=model,
                            strategy=strategy)
    rows = [[f"{lv.boxes[0]}x{lv.boxes[1]}", lv.refined, lv.kind, lv.speed_m_s,
             "" if lv.relative_change is None else f"{100 * lv.relative_change:.2f} %"] for lv in conv.levels]
    print_table(f"swept30_bkwd mesh convergence, {strategy} (3 modes)", ["boxes", "refines", "crossing", "V m/s",
                                                                        "change"], rows)
    assert conv.strategy == strategy and conv.converged
    by_boxes = {lv.boxes: lv for lv in conv.levels}
    for lv in conv.levels[1:]:  # every change is relative to the mesh it refines, in the direction it names
        assert lv.parent is not None and lv.speed_m_s is not None, lv
        parent = by_boxes[lv.parent]
        assert parent.speed_m_s is not None, parent
        assert lv.relative_change == pytest.approx(abs(lv.speed_m_s - parent.speed_m_s) / lv.speed_m_s)
        grow = (lv.boxes[0] > parent.boxes[0], lv.boxes[1] > parent.boxes[1])
        assert grow == {"chordwise": (True, False), "spanwise": (False, True), "both": (True, True)}[lv.refined]
    final = conv.final
    assert final.relative_change is not None and final.parent is not None, final
    assert final.refined == "both" and final.relative_change < tol
    parent = by_boxes[final.parent]
    assert final.boxes == (_refine(parent.boxes[0]), _refine(parent.boxes[1]))
    if strategy == "directional":
        steps = [lv for lv in conv.levels if lv.parent == parent.boxes and lv.refined != "both"]
        changes = [lv.relative_change for lv in steps if lv.relative_change is not None]
        assert len(changes) == len(steps) and sum(changes) < tol
    else:  # the base mesh, its two refinements, then what the fitted law chose
        assert [lv.refined for lv in conv.levels[:3]] == ["base", "chordwise", "spanwise"]
    # the reported level is an ordinary analysis on that mesh
    direct = flutter_analysis(config, SPEEDS, boxes=final.boxes, structural_model=model, k_list=conv.analysis.gaf.k,
                              use_cache=False)
    crossing = direct.result.first("flutter")
    assert crossing is not None, "no flutter crossing on the final mesh"
    assert crossing.speed_m_s == pytest.approx(final.speed_m_s, abs=1e-9)
    again = mesh_convergence(config, SPEEDS, tolerance=tol, base_boxes=base, structural_model=model,
                             strategy=strategy)
    assert all(lv.qhh_from_cache for lv in again.levels)
    assert [lv.speed_m_s for lv in again.levels] == [lv.speed_m_s for lv in conv.levels]
    with pytest.raises(InputError, match="strategy"):
        mesh_convergence(config, SPEEDS, tolerance=tol, base_boxes=(3, 3), structural_model=model, strategy="random")


def test_mesh_convergence_bad_tolerance(swept30):
    config, model = swept30
    with pytest.raises(InputError, match="tolerance"):
        mesh_convergence(config, SPEEDS, tolerance=0.0, structural_model=model)


def test_cli_boxes_auto_from_the_config_option(tmp_path):
    data = load_plate_config(PLATES / "swept30_bkwd.yaml").model_dump(mode="json")
    data["aero"].update(boxes_chordwise=3, boxes_spanwise=3, boxes_auto=True, boxes_auto_tolerance=0.03)
    path = tmp_path / "plate.yaml"
    path.write_text(yaml.safe_dump(data))
    env = dict(os.environ, VSCL_RIG_CACHE=str(tmp_path / "cache"), MPLBACKEND="Agg")
    cmd = [sys.executable, "-m", "vscl_rig.cli", "flutter", str(path), "--speeds", "150:260:10", "--modes", "3"]
    proc = subprocess.run([*cmd, "--json"], capture_output=True, text=True, env=env, cwd=REPO, timeout=600)
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    conv = out["mesh_convergence"]
    assert conv["converged"] and conv["levels"][0]["boxes"] == [3, 3] and len(conv["levels"]) >= 2
    assert out["boxes"] == conv["boxes"] and out["flutter_speed_m_s"] == pytest.approx(conv["speed_m_s"])
    human = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=REPO, timeout=600)
    assert human.returncode == 0 and "mesh convergence" in human.stdout and "converged" in human.stdout
    # an explicit mesh overrides the config's boxes_auto
    fixed = subprocess.run([*cmd, "--boxes", "4x4", "--json"], capture_output=True, text=True, env=env, cwd=REPO,
                           timeout=600)
    assert fixed.returncode == 0 and "mesh_convergence" not in json.loads(fixed.stdout)
