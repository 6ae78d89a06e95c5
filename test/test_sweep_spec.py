"""Sweep files: validation before any work (one line naming field and value, exit 2), the points they
generate, the per-point record and its failure handling, the report functions. No Dask here."""

from __future__ import annotations

import math

import numpy as np
import pytest
import yaml
from conftest import PLATES

from vscl_rig.cli import main
from vscl_rig.errors import ConfigError
from vscl_rig.sweep.report import best_point, pareto_front, sensitivity
from vscl_rig.sweep.spec import load_sweep, parse_path, point_key

BASE = str(PLATES / "bkwd1.yaml")


def _write(tmp_path, doc: dict, name="s.yaml"):
    path = tmp_path / name
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


def _sweep(**over):
    doc = {"name": "t", "base": BASE,
           "parameters": [{"path": "laminate.plies[0].T0_deg", "values": [80, 90]},
                          {"path": "laminate.plies[0].T1_deg", "range": {"start": 50, "stop": 60, "num": 3}}]}
    doc.update(over)
    return doc


# (what is wrong, sweep document, text the one-line message must contain: the field and the value)
BAD = [
    ("path not in the base", _sweep(parameters=[{"path": "laminate.plies[0].T9_deg", "values": [1.0]}]),
     ["parameters[0].path", "T9_deg"]),
    ("index past the list", _sweep(parameters=[{"path": "patches[5].region", "values": [{}]}]),
     ["parameters[0].path", "patches[5]"]),
    ("unparsable path", _sweep(parameters=[{"path": "laminate..plies", "values": [1]}]),
     ["parameters[0].path", "laminate..plies"]),
    ("string for a number", _sweep(parameters=[{"path": "planform.alpha_deg", "values": [20.0, "steep"]}]),
     ["parameters[0].values[1]", "planform.alpha_deg", "'steep'"]),
    ("number for a mapping", _sweep(parameters=[{"path": "patches[0].region", "values": [0.5]}]),
     ["parameters[0].values[0]", "patches[0].region", "0.5"]),
    ("region with a bad key", _sweep(parameters=[{"path": "patches[0].region",
                                                    "values": [{"s": [0.1, 0.5], "u": [0, 0.4]}]}]),
     ["parameters[0]", "patches[0].region"]),
    ("fractional value of an integer field", _sweep(parameters=[{"path": "aero.boxes_chordwise", "values": [8.5]}]),
     ["parameters[0].values[0]", "aero.boxes_chordwise", "8.5"]),
    ("empty list", _sweep(parameters=[{"path": "planform.alpha_deg", "values": []}]),
     ["parameters.0", "empty list"]),
    ("empty range", _sweep(parameters=[{"path": "planform.alpha_deg", "range": {"start": 30, "stop": 10, "step": 5}}]),
     ["parameters.0.range", "empty range"]),
    ("zero samples", _sweep(sampling={"method": "lhs", "samples": 0}),
     ["sampling.samples", "0"]),
    ("lhs without a count", _sweep(sampling={"method": "lhs"}), ["sampling.samples", "None"]),
    ("lhs over an empty interval", _sweep(sampling={"method": "random", "samples": 4},
                                           parameters=[{"path": "aero.mach", "range": {"start": 0.5, "stop": 0.5}}]),
     ["parameters[0].range", "0.5"]),
    ("unknown compute", _sweep(compute=["flutter", "buckling"]), ["compute.1", "buckling"]),
    ("unknown objective", _sweep(objectives=[{"name": "speed"}]), ["objectives.0", "speed"]),
    ("objective needs control", _sweep(objectives=[{"name": "recoverable_disturbance_m"}]),
     ["objectives[0].name", "control"]),
    ("unknown top-level key", _sweep(paramters=[]), ["paramters"]),
    ("zip of unequal lists", _sweep(sampling={"method": "zip"}), ["zip", "2", "3"]),
    ("mark of an unswept field", _sweep(marks=[{"label": "x", "at": {"planform.alpha_deg": 20}}]),
     ["marks[0].at", "planform.alpha_deg"]),
    ("bad speeds", _sweep(analysis={"speeds": "50:40:5"}), ["analysis.speeds", "50:40:5"]),
    ("missing base", _sweep(base="no_such_plate.yaml"), ["base", "no_such_plate.yaml"]),
]


@pytest.mark.parametrize("what, doc, needles", BAD, ids=[b[0] for b in BAD])
def test_bad_sweep_file_is_one_line_exit_2(tmp_path, capsys, what, doc, needles):
    path = _write(tmp_path, doc)
    code = main(["sweep", str(path), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err.strip()
    assert code == 2, err
    assert len(err.splitlines()) == 1, err
    for needle in needles:
        assert needle in err, f"{what}: {needle!r} not in {err!r}"
    assert not (tmp_path / "out").exists()  # refused before any work


def test_not_yaml_and_not_mapping(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: [unclosed\n")
    assert main(["sweep", str(bad)]) == 2
    assert "not valid YAML" in capsys.readouterr().err
    bad.write_text("- 1\n- 2\n")
    assert main(["sweep", str(bad)]) == 2
    assert "mapping" in capsys.readouterr().err


def test_parse_path():
    assert parse_path("laminate.plies[*].T0_deg") == ["laminate", "plies", "*", "T0_deg"]
    assert parse_path("patches[0].region") == ["patches", 0, "region"]
    for bad in ("", "a.", ".a", "a[x]", "[0]", "a b"):
        with pytest.raises(ValueError):
            parse_path(bad)


def test_grid_and_star_path_set_every_ply(tmp_path):
    path = _write(tmp_path, _sweep(parameters=[
        {"path": "laminate.plies[*].T1_deg", "values": [50, 55]},
        {"path": "aero.mach", "range": {"start": 0.3, "stop": 0.5, "step": 0.1}}]))
    sweep = load_sweep(path)
    points = sweep.points()
    assert len(points) == 2 * 3
    assert [p["aero.mach"] for p in points[:3]] == [0.3, 0.4, 0.5]  # tidy values: no 0.30000000000000004
    cfg = sweep.point_config(points[4])
    assert [ply["T1_deg"] for ply in cfg["laminate"]["plies"]] == [55.0, 55.0, 55.0]
    assert cfg["aero"]["mach"] == 0.4
    # the base config is untouched and the keys differ point to point, and are reproducible
    assert sweep.base_config.laminate.plies[0].T1_deg == 60.0
    keys = {point_key(sweep.point_config(p), sweep.analysis_settings()) for p in points}
    assert len(keys) == 6
    again = load_sweep(path)
    assert [again.point_config(p) for p in again.points()] == [sweep.point_config(p) for p in points]


def test_latin_hypercube_and_random_are_seeded_and_stratified(tmp_path):
    doc = _sweep(parameters=[{"path": "laminate.plies[0].T0_deg", "range": {"start": 60, "stop": 90}},
                             {"path": "aero.mach", "range": {"start": 0.2, "stop": 0.6}},
                             {"path": "aero.boxes_chordwise", "values": [6, 8]}],
                 sampling={"method": "lhs", "samples": 10, "seed": 7})
    lhs = load_sweep(_write(tmp_path, doc)).points()
    assert lhs == load_sweep(_write(tmp_path, doc, "again.yaml")).points()
    t0 = np.array([p["laminate.plies[0].T0_deg"] for p in lhs])
    assert np.all((t0 >= 60) & (t0 <= 90))
    # Latin hypercube: one sample in each of the 10 equal strata of every continuous parameter
    assert sorted(np.floor((t0 - 60) / 3.0).astype(int).clip(0, 9)) == list(range(10))
    assert {p["aero.boxes_chordwise"] for p in lhs} <= {6, 8}
    assert all(isinstance(p["aero.boxes_chordwise"], int) for p in lhs)
    doc["sampling"] = {"method": "random", "samples": 5, "seed": 1}
    rnd = load_sweep(_write(tmp_path, doc)).points()
    assert len(rnd) == 5 and rnd == load_sweep(_write(tmp_path, doc, "b.yaml")).points()
    doc["sampling"]["seed"] = 2
    assert load_sweep(_write(tmp_path, doc, "c.yaml")).points() != rnd


def _small_plate(tmp_path, mesh=(4, 6), **aero):
    data = yaml.safe_load((PLATES / "bkwd1.yaml").read_text())
    data["mesh"] = {"nx": mesh[0], "ny": mesh[1]}
    data["aero"].update({"boxes_chordwise": 4, "boxes_spanwise": 4, **aero})
    path = tmp_path / "small_bkwd1.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_point_record_constraints_and_failures(tmp_path, fresh_gaf_cache):
    """Curvature over the limit: computed and flagged; too many modes for the mesh: a failed record with
    the reason (the sweep goes on); mass limit flagged."""
    from vscl_rig.sweep.evaluate import evaluate_point
    from vscl_rig.sweep.runner import plan

    plate = _small_plate(tmp_path, mesh=(2, 2))  # 80 free DOFs
    doc = {"name": "c", "base": str(plate), "compute": ["modes", "flutter"],
           "analysis": {"speeds": "100:300:25"}, "constraints": {"max_mass_kg": 1.4},
           "parameters": [{"path": "laminate.plies[0].T1_deg", "values": [60, 0]},
                          {"path": "modes", "values": [4, 100]}]}
    sweep = load_sweep(_write(tmp_path, doc))
    planned = plan(sweep, tmp_path / "out")
    assert [p.invalid_reason for p in planned] == [None] * 4  # over the curvature limit is not invalid
    over = planned[2]  # T1 = 0: <90/0> has 4.36 1/m > 3.28 1/m
    assert over.config_data["laminate"]["allow_curvature_over_limit"] is True
    rec = evaluate_point(over.config_data, sweep.analysis_settings(), over.key)
    assert rec["status"] == "ok"
    assert rec["curvature_ok"] is False and rec["feasible"] is False
    assert rec["max_curvature_1_m"] == pytest.approx(2 * math.radians(90) / 0.6, rel=1e-3)
    assert rec["mass_ok"] is False  # 1.43 kg > 1.4 kg
    bad = evaluate_point(planned[1].config_data, sweep.analysis_settings(), planned[1].key)
    assert bad["status"] == "failed" and "modes = 100" in bad["reason"], bad["reason"]
    # a non-physical planform is a failure of that point, found without a worker
    doc["parameters"] = [{"path": "planform.alpha_deg", "values": [20, 89]}]
    planned = plan(load_sweep(_write(tmp_path, doc)), tmp_path / "out2")
    assert planned[0].invalid_reason is None
    assert planned[1].invalid_reason and "planform" in planned[1].invalid_reason


def test_report_best_pareto_sensitivity():
    rows = [{"index": i, "status": "ok", "feasible": f, "a": a, "b": b, "x": x}
            for i, (f, a, b, x) in enumerate([(True, 1.0, 5.0, 0.0), (True, 2.0, 4.0, 1.0), (True, 3.0, 1.0, 2.0),
                                              (True, 1.5, 3.0, 3.0), (False, 9.0, 9.0, 4.0)])]
    rows.append({"index": 9, "status": "failed", "feasible": None, "a": None, "b": None, "x": 5.0})
    objs = [{"name": "a", "goal": "max"}, {"name": "b", "goal": "max"}]
    best = best_point(rows, objs)
    assert best is not None and best["index"] == 2  # the infeasible 9.0 is not chosen
    assert [r["index"] for r in pareto_front(rows, objs)] == [0, 1, 2]  # (1.5, 3) is dominated by (2, 4)
    objs[1]["goal"] = "min"
    assert [r["index"] for r in pareto_front(rows, objs)] == [2]
    sens = sensitivity(rows, [{"path": "x", "name": "x"}], ["a"])
    assert sens[0]["main_effect"] == pytest.approx(2.0) and sens[0]["n"] == 4
    assert sens[0]["spearman"] == pytest.approx(0.4)


def test_config_error_is_the_error_type():
    with pytest.raises(ConfigError):
        load_sweep("/nonexistent/sweep.yaml")


def test_patch_region_and_zip(tmp_path):
    regions = [{"s": [0.25, 0.75], "t": [0.0, 0.4]}, {"s": [0.1, 0.6], "t": [0.2, 0.6]}]
    doc = _sweep(parameters=[{"path": "patches[0].region", "values": regions},
                             {"path": "patches[1].region", "values": regions}], sampling={"method": "zip"})
    sweep = load_sweep(_write(tmp_path, doc))
    points = sweep.points()
    assert len(points) == 2
    cfg = sweep.point_config(points[1])
    assert cfg["patches"][0]["region"] == cfg["patches"][1]["region"] == {"s": [0.1, 0.6], "t": [0.2, 0.6]}
    assert sweep.plot_parameters() is None  # no two numeric parameters to map


def test_store_keeps_every_column_when_a_failed_row_comes_first(tmp_path):
    from vscl_rig.sweep.store import ResultStore, read_rows

    store = ResultStore(tmp_path, flush_rows=10)
    store.add({"point_key": "a", "index": 0, "status": "failed", "reason": "non-convex"})
    store.add({"point_key": "b", "index": 1, "status": "ok", "reason": None, "flutter_speed_m_s": 198.5})
    store.flush()
    rows = {r["point_key"]: r for r in read_rows(tmp_path)}
    assert rows["b"]["flutter_speed_m_s"] == 198.5 and rows["a"]["flutter_speed_m_s"] is None
    store.add({"point_key": "a", "index": 0, "status": "ok", "reason": None, "flutter_speed_m_s": 190.0})
    assert read_rows(store.consolidate())[0]["flutter_speed_m_s"] == 190.0  # a later row of a key wins
