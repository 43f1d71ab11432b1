"""Bench scenarios: names, rig files, and which pose methods keep their marks in view."""

from __future__ import annotations

import pytest

from jamicbot.errors import UsageError
from jamicbot.rig import load_rig
from jamicbot.sim.coverage import methods_in_view, run_coverage
from jamicbot.sim.scenarios import SCENARIOS, scenario_path
from jamicbot.devices.registry import uses_twin


def test_scenario_names_map_to_rig_files():
    for name in SCENARIOS:
        p = scenario_path(name)
        assert p.is_file()
        rig = load_rig(p)
        assert uses_twin(rig) and rig.target.position is not None
    assert scenario_path(str(scenario_path("bench"))) == scenario_path("bench")


def test_unknown_scenario_lists_the_names():
    with pytest.raises(UsageError, match="valid names: bench, soft-holder, tumble"):
        scenario_path("nosuch")
    with pytest.raises(UsageError, match="not found"):
        scenario_path("missing.yaml")


def test_method_rules():
    rig = load_rig(scenario_path("bench"))
    all_seen = {"left": ["F1", "F2", "F3", "L1", "L2", "L3"], "right": ["F1", "F2", "F3", "R1", "R2", "R3"]}
    assert methods_in_view(rig, all_seen) == {"stereo": True, "nonstereo": True, "joint": True}
    tumble = {"left": ["L1", "L2", "L3"], "right": ["F1", "F2", "F3"]}
    assert methods_in_view(rig, tumble) == {"stereo": False, "nonstereo": False, "joint": True}
    # marks a camera sees but is not meant for are not tracked
    assert methods_in_view(rig, {"left": ["R1", "R2", "R3"], "right": []})["joint"] is False


def test_nominal_bench_keeps_every_method_until_capture():
    cov = run_coverage(load_rig(scenario_path("bench")), duration=4.0)
    assert cov.capture_time is not None
    assert all(cov.held_until_capture(m) for m in ("stereo", "nonstereo", "joint"))


def test_soft_holder_loses_stereo_before_capture_but_not_the_others():
    cov = run_coverage(load_rig(scenario_path("soft-holder")), duration=4.0)
    assert cov.capture_time is not None
    assert cov.first_loss("stereo") < cov.capture_time
    assert cov.held_until_capture("nonstereo") and cov.held_until_capture("joint")


def test_tumble_keeps_only_the_joint_method():
    cov = run_coverage(load_rig(scenario_path("tumble")), duration=4.0, stop_at_capture=False)
    assert cov.capture_time is not None
    assert cov.first_loss("stereo") < min(0.5, cov.capture_time)
    assert cov.first_loss("nonstereo") < cov.capture_time
    assert cov.held_until_capture("joint")
    assert cov.first_loss("joint") > cov.capture_time + 1.0  # s of margin for a slower controller
