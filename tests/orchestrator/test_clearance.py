"""Trajectories against the backup-bearing clearance of the scenario's plant:
a warning with the first time the reference leaves it, before the first step."""
from __future__ import annotations

import json
import logging

import pytest

from orchestrator.mapping import mapped_interface
from orchestrator.master import run_scenario
from orchestrator.paper.clearance import clearance_warnings
from orchestrator.scenario import builtin_scenarios, load_scenario, read_interface


def _interfaces(sc):
    return {i.name: mapped_interface(read_interface(i.fmu), i.mapping) for i in sc.instances}


def test_a_move_beyond_the_backup_clearance_is_warned_with_its_first_time(fmu_dir):
    move = {"Y": {"initial": 0.0, "moves": [{"start": 0.01, "duration": 0.005, "to": 3e-4}]}}
    sc = load_scenario("study-step", fmu_dir, {"controller.trajectory": json.dumps(move)})
    (line,) = clearance_warnings(sc, _interfaces(sc))
    assert "radial clearance at bearing v of plant (0.00025 m)" in line and "(Y = " in line
    t = float(line.split("first at t = ")[1].split(" s")[0])
    assert 0.01 < t < 0.015                 # during the move, where Y passes 0.25 mm
    # a larger clearance of the plant: inside it, no warning
    sc = load_scenario("study-step", fmu_dir, {"controller.trajectory": json.dumps(move),
                                               "plant.clearance_radial": 4e-4})
    assert clearance_warnings(sc, _interfaces(sc)) == []


def test_the_warning_is_logged_before_the_run(fmu_dir, caplog):
    move = {"X": {"initial": 0.0, "moves": [{"start": 0.001, "duration": 0.002, "to": 3.5e-4}]}}
    sc = load_scenario("study-step", fmu_dir, {"controller.trajectory": json.dumps(move),
                                               "scenario.stop_time": 0.002})
    with caplog.at_level(logging.WARNING, logger="orchestrator"):
        run_scenario(sc)                                 # the generic master knows no clearance
    assert not any("clearance" in r.getMessage() for r in caplog.records)
    with caplog.at_level(logging.WARNING, logger="orchestrator"):
        run_scenario(sc, checks=(clearance_warnings,))   # as orchestrate run and sweeps run it
    assert any("leaves the axial clearance of plant" in r.getMessage() for r in caplog.records)


def test_orchestrate_run_warns_of_the_clearance(fmu_dir, tmp_path, caplog):
    from orchestrator.paper.analysis import run_into

    move = {"X": {"initial": 0.0, "moves": [{"start": 0.001, "duration": 0.002, "to": 3.5e-4}]}}
    sc = load_scenario("study-step", fmu_dir, {"controller.trajectory": json.dumps(move)})
    with caplog.at_level(logging.WARNING, logger="orchestrator"):
        run_into(sc, tmp_path)
    assert any("leaves the axial clearance of plant" in r.getMessage() for r in caplog.records)


@pytest.mark.parametrize("name", sorted(builtin_scenarios()))
def test_builtin_scenarios_stay_inside_the_clearance(fmu_dir, name):
    sc = load_scenario(name, fmu_dir)
    assert clearance_warnings(sc, _interfaces(sc)) == []
