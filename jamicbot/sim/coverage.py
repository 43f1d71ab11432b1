"""Which pose methods have their marks in view along a scenario's truth trajectory.

For checking and tuning bench scenarios, a drop is run on the twin with a truth-fed reach
(``ReachOracle``: damped least-squares IK on the true base pose; not the drop loop's
controller), and at every frame the twin's ground-truth visibility decides which methods
could run, counting only marks that a camera sees *and* that are meant for it (the marks
its tracker follows):

- stereo: at least 3 marks seen by two cameras;
- nonstereo (the paper's): every camera sees at least 3 of the marks meant for it alone;
- joint: at least 3 marks seen in all (the tracked pose is the prior).

Times in seconds, positions in metres (rack frame).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np

from ..clock import VirtualClock
from ..rig.schema import Rig
from .twin import Truth, Twin

METHODS = ("stereo", "nonstereo", "joint")


def methods_in_view(rig: Rig, seen: dict[str, list[str]]) -> dict[str, bool]:
    """Which methods could run when camera c sees the base marks ``seen[c]``."""
    meant = {m.name: set(m.cameras) for m in rig.base.marks}
    tracked = {c: {n for n in names if c in meant[n]} for c, names in seen.items()}
    cams = list(tracked)
    multi = set.union(*(tracked[a] & tracked[b] for i, a in enumerate(cams) for b in cams[i + 1:])) if len(cams) > 1 else set()
    own = {c: {n for n in tracked[c] if meant[n] == {c}} for c in cams}
    return {
        "stereo": len(multi) >= 3,
        "nonstereo": len(cams) > 1 and all(len(own[c]) >= 3 for c in cams),
        "joint": len(set().union(*tracked.values())) >= 3,
    }


class ReachOracle:
    """Joint goals that bring the tip to the target, from the twin's true base pose.

    Damped least squares on the tip position (``iterations`` steps per call, damping
    ``damping`` m), joint limits enforced, joint speed limited to each joint's ``rate_limit``.
    """

    def __init__(self, twin: Twin, iterations: int = 4, damping: float = 0.02) -> None:
        self.twin = twin
        self.iterations = iterations
        self.damping = damping
        self._d = mujoco.MjData(twin.model)
        rig = twin.rig
        self.limits = np.array([j.limits for j in rig.arm.joints], dtype=float)
        self.rate = np.array([j.rate_limit for j in rig.arm.joints], dtype=float)
        self.goal = np.asarray(rig.arm.stow, dtype=float).copy()

    def step(self, truth: Truth, dt: float) -> np.ndarray:
        """New joint goals (rad) after ``dt`` s, given the present truth."""
        tw, d = self.twin, self._d
        m, tm = tw.model, tw.tm
        target = truth.target
        d.qpos[:] = tw.data.qpos
        q = self.goal.copy()
        jp = np.zeros((3, m.nv))
        for _ in range(self.iterations):
            d.qpos[tm.hinge_qpos] = q
            mujoco.mj_kinematics(m, d)
            mujoco.mj_comPos(m, d)
            err = target - d.site_xpos[tm.tip_site]
            mujoco.mj_jacSite(m, d, jp, None, tm.tip_site)
            J = jp[:, tm.hinge_dof]
            dq = J.T @ np.linalg.solve(J @ J.T + self.damping ** 2 * np.eye(3), err)
            q = np.clip(q + dq, self.limits[:, 0], self.limits[:, 1])
        step = np.clip(q - self.goal, -self.rate * dt, self.rate * dt)
        self.goal = self.goal + step
        return self.goal


@dataclass
class Sample:
    t: float  # s after release
    methods: dict[str, bool]
    seen: dict[str, list[str]]
    tip_error: float  # m
    base_rpy: np.ndarray  # rad, fixed axes (R = Rz Ry Rx)
    base_t: np.ndarray  # m


@dataclass
class Coverage:
    """A scenario's drop: samples at the frame rate from release on, and the capture time
    (s after release; None when the oracle did not capture within the window)."""

    tolerance: float
    samples: list[Sample] = field(default_factory=list)
    capture_time: float | None = None

    def first_loss(self, method: str) -> float | None:
        """First time (s after release) the method could not run, or None."""
        for s in self.samples:
            if not s.methods[method]:
                return s.t
        return None

    def reach_until(self) -> float | None:
        """After capture, the last time (s after release) before the tip first leaves the
        target's tolerance again (the end of the samples when it never does)."""
        if self.capture_time is None:
            return None
        last = self.capture_time
        for s in self.samples:
            if s.t > self.capture_time:
                if s.tip_error >= self.tolerance:
                    break
                last = s.t
        return last

    def held_until_capture(self, method: str) -> bool:
        """The method could run at every frame from release to capture."""
        end = self.capture_time if self.capture_time is not None else float("inf")
        return all(s.methods[method] for s in self.samples if s.t <= end)


def rpy(R: np.ndarray) -> np.ndarray:
    """Fixed-axis roll, pitch, yaw (rad) of R = Rz(yaw) Ry(pitch) Rx(roll)."""
    return np.array([np.arctan2(R[2, 1], R[2, 2]), np.arcsin(-np.clip(R[2, 0], -1, 1)), np.arctan2(R[1, 0], R[0, 0])])


def run_coverage(rig: Rig, duration: float | None = None, settle: float = 0.2,
                 stop_at_capture: bool = True) -> Coverage:
    """Hold, drop-start, release and reach on a virtual clock; sample visibility every frame.

    The drop starts ``settle`` s after the start, release is commanded at once; the samples
    run for ``duration`` s (default the window) after release, stopping at capture when
    ``stop_at_capture`` (else the oracle keeps tracking the target).
    """
    if rig.target.position is None:
        raise ValueError("coverage needs a target position")
    clock = VirtualClock()
    twin = Twin(rig, clock)
    oracle = ReachOracle(twin)
    frame = 1.0 / min(c.fps for c in rig.cameras)
    twin.schedule_drop_start(settle)
    clock.sleep_until(settle)
    twin.command_release(settle)
    t_rel = settle + rig.twin.release_delay
    clock.sleep_until(t_rel)
    out = Coverage(rig.target.tolerance)
    end = t_rel + (rig.window.duration if duration is None else duration)
    streak = 0
    k = 0
    while clock.now() < end - 1e-9:
        tr = twin.truth()
        seen = {c: twin.visible_marks(c) for c in rig.camera_names}
        err = float(np.linalg.norm(tr.tip - tr.target))
        out.samples.append(Sample(tr.t - t_rel, methods_in_view(rig, seen), seen, err, rpy(tr.base_R), tr.base_t))
        streak = streak + 1 if err < rig.target.tolerance else 0
        if streak >= rig.target.capture_frames and out.capture_time is None:
            out.capture_time = tr.t - t_rel
            if stop_at_capture:
                break
        twin.set_joint_goals(oracle.step(tr, frame))
        k += 1
        clock.sleep_until(t_rel + k * frame)
    return out


def format_coverage(name: str, cov: Coverage, every: float = 0.1) -> str:
    """A table of the coverage, a row every ``every`` s, and a verdict line per method."""
    lines = [f"scenario {name}: capture " + (f"at {cov.capture_time:.2f} s after release" if cov.capture_time is not None
                                             else "none within the window"),
             "   t s  stereo nonst joint  tip mm   roll  pitch    yaw deg   base xyz mm        seen"]
    next_t = 0.0
    for s in cov.samples:
        if s.t + 1e-9 < next_t and s is not cov.samples[-1]:
            continue
        next_t += every
        flags = "  ".join(f"{'yes' if s.methods[m] else ' - ':>5}" for m in METHODS)
        deg = np.degrees(s.base_rpy)
        seen = " ".join(f"{c}:{','.join(v) or '-'}" for c, v in s.seen.items())
        lines.append(f"{s.t:6.2f}  {flags} {s.tip_error * 1e3:7.1f} {deg[0]:6.1f} {deg[1]:6.1f} {deg[2]:6.1f}   "
                     f"{s.base_t[0] * 1e3:5.0f} {s.base_t[1] * 1e3:5.0f} {s.base_t[2] * 1e3:5.0f}   {seen}")
    for m in METHODS:
        loss = cov.first_loss(m)
        lines.append(f"{m:>9}: " + ("in view until capture" if cov.held_until_capture(m) else f"lost at {loss:.2f} s"))
    return "\n".join(lines)
