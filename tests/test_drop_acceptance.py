"""Acceptance on the twin: the paper's two drop experiments and a harder one, through the whole
loop (sim cameras -> canvas -> windows -> pose -> control -> sim servos), on the virtual clock.

The captured runs end at the stow time; to keep the suite short the window is cut to 3 s
(captures come within 1 s of release), except in the one full-length nominal run.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from jamicbot.cli import main
from jamicbot.rig import load_rig
from jamicbot.runtime.session import RunOptions, run_drop
from jamicbot.sim.scenarios import scenario_path


def _run(scenario: str, method: str, window: float | None = 3.0, law: str = "ik") -> dict:
    rig = load_rig(scenario_path(scenario))
    upd = {"pose": rig.pose.model_copy(update={"method": method}),
           "control": rig.control.model_copy(update={"law": law})}
    if window is not None:
        upd["window"] = rig.window.model_copy(update={"duration": window})
    rig = rig.model_copy(update=upd)
    return run_drop(rig, RunOptions(fast=True, log=False, progress=False)).summary


@pytest.mark.parametrize("method", ["joint", "stereo", "nonstereo"])
def test_nominal_bench_captures_with_every_method(method):
    s = _run("bench", method)
    assert s["outcome"] == "captured", s["transitions"]
    assert 0.1 < s["capture_time_s"] < 1.5
    assert s["pose_method"] == method
    assert s["method_availability"] == {"stereo": 1.0, "nonstereo": 1.0, "joint": 1.0}
    # the pose error against the twin's truth is reported and small
    assert s["pose_error"]["pos_mm_rms"] < 0.5 and s["pose_error"]["rot_deg_rms"] < 0.5


def test_nominal_bench_captures_with_the_generalized_jacobian_law():
    """Resolved-rate control with the free-floating robot's generalized Jacobian."""
    s = _run("bench", "joint", law="gjm")
    assert s["outcome"] == "captured", s["transitions"]
    assert s["min_tip_to_target_mm"] < 10.0


@pytest.mark.parametrize("method, outcome", [("stereo", "lost"), ("nonstereo", "captured"), ("joint", "captured")])
def test_soft_holder_loses_the_base_with_stereo_only(method, outcome):
    """The aluminium holder: the front face leaves the view; the paper's stereo method fails."""
    s = _run("soft-holder", method)
    assert s["outcome"] == outcome, s["transitions"]
    assert s["method_availability"]["stereo"] < 0.6
    assert s["method_availability"]["joint"] == 1.0


@pytest.mark.parametrize("method, outcome", [("stereo", "lost"), ("nonstereo", "lost"), ("joint", "captured")])
def test_tumble_captures_with_the_joint_method_only(method, outcome):
    s = _run("tumble", method)
    assert s["outcome"] == outcome, s["transitions"]
    assert s["method_availability"]["stereo"] < 0.8 and s["method_availability"]["nonstereo"] < 0.6


def test_release_estimate_matches_the_twin():
    """The base's velocity after release, fitted from the measured poses, within 10 % of the
    same fit on the twin's true poses; and the robot's momentum near the configured push."""
    rig = load_rig(scenario_path("soft-holder"))
    s = _run("soft-holder", "joint")
    est, truth = s["release"], s["release_truth"]
    for key in ("linear_velocity", "angular_velocity"):
        e, t = np.array(est[key]), np.array(truth[key])
        assert np.linalg.norm(e - t) < 0.1 * np.linalg.norm(t), key
    p = np.array(est["system_linear_momentum"])
    want = np.array(rig.twin.release.linear_momentum)
    assert np.linalg.norm(p - want) < 0.5 * np.linalg.norm(want)


def test_full_bench_drop_from_the_command_line(tmp_path, capsys):
    """`jamicbot bench --fast`: the whole window, stow at the end, summary and log written."""
    summary = tmp_path / "s.json"
    rc = main(["bench", "--fast", "--summary", str(summary), "--log", str(tmp_path / "logs"), "--no-progress",
               "--preview", str(tmp_path / "p.png")])
    out = capsys.readouterr().out
    assert rc == 0 and "captured" in out
    s = json.loads(summary.read_text())
    for key in ("outcome", "capture_time_s", "frames", "rate_hz", "deadline_misses", "latency_ms", "pose_method",
                "method_availability", "release", "log", "pose_error", "release_truth"):
        assert key in s, key
    assert s["outcome"] == "captured" and s["frames"] > 500
    assert s["duration_s"] > 9.0  # ran to the stow time near the end of the window
    assert [t["to"] for t in s["transitions"]] == ["armed", "drop_start", "release", "capture", "captured", "safe"]
    assert (tmp_path / "p.png").stat().st_size > 1000
    log = tmp_path / "logs"
    assert len(list(log.glob("jamicbot-bench-*.mcap"))) == 1 and s["log"].endswith(".mcap")
    assert s["telemetry"]["images_dropped"] == 0 or s["telemetry"]["images_dropped"] < s["frames"] // 10
