"""Visual-feedback control laws: measured base pose and target in, desired joint angles out.

Every law has `reset(q)` and `step(q, base_pose, target_world, dt) -> q_des`:
q (n,) rad is the measured joint angles (or the last command when the actuator gives no
feedback), base_pose the measured base pose (R0, r0) with X_world = R0 @ a + r0 (a tuple or
an object with `.R` and `.t`, such as geometry's Pose), target_world (3,) m, dt s. The output
is rate-limited per joint (rad/s from the arm model) and clamped to the joint limits.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from jamicbot.control.kinematics import ArmModel, IkResult, dls_step_within_limits


@dataclass(frozen=True)
class LawOptions:
    """Gains and options of the control laws.

    gain: tip velocity per metre of error (1/s, gjm); damping: damped-least-squares lambda
    (m; ik starts its adaptive damping here, gjm uses it as is); max_tip_speed: tip speed
    command saturation (m/s, gjm); approach_offset: aim this far short of the target along
    the line from the first joint to the target (m); ik_iterations, ik_tol (m): per-frame
    IK effort of the ik law.
    """

    gain: float = 4.0
    damping: float = 0.01
    max_tip_speed: float = 0.3
    approach_offset: float = 0.0
    ik_iterations: int = 8
    ik_tol: float = 1e-6

    def __post_init__(self) -> None:
        checks = {
            "gain": self.gain > 0.0,
            "damping": self.damping >= 0.0,
            "max_tip_speed": self.max_tip_speed > 0.0,
            "approach_offset": self.approach_offset >= 0.0,
            "ik_iterations": self.ik_iterations >= 1,
            "ik_tol": self.ik_tol > 0.0,
        }
        for name, ok in checks.items():
            value = getattr(self, name)
            if not ok or not np.isfinite(value):
                raise ValueError(f"control options: {name} = {value!r} is out of range")


def base_pose_parts(base_pose: Any) -> tuple[np.ndarray, np.ndarray]:
    """(R0 (3, 3), r0 (3,)) from a (R, t) pair or an object with `.R` and `.t`."""
    if hasattr(base_pose, "R") and hasattr(base_pose, "t"):
        rot, pos = base_pose.R, base_pose.t
    else:
        rot, pos = base_pose
    R0 = np.asarray(rot, dtype=float)
    r0 = np.asarray(pos, dtype=float).reshape(-1)
    if R0.shape != (3, 3) or r0.shape != (3,):
        raise ValueError(f"base_pose: need R (3, 3) and t (3,), got {R0.shape} and {r0.shape}")
    return R0, r0


def rate_limit(q_from: np.ndarray, q_goal: np.ndarray, rates: np.ndarray, dt: float) -> np.ndarray:
    """Move from q_from toward q_goal by at most rates * dt per joint (rad)."""
    step = rates * dt
    return q_from + np.minimum(np.maximum(q_goal - q_from, -step), step)


def _check_dt(dt: float) -> float:
    dt = float(dt)
    if not (np.isfinite(dt) and dt > 0.0):
        raise ValueError(f"dt: must be a positive number of seconds, got {dt}")
    return dt


class _Law:
    name = ""

    def __init__(self, arm: ArmModel, options: LawOptions | None = None) -> None:
        self.arm = arm
        self.options = options or LawOptions()
        self._q = arm.stow.copy()

    def reset(self, q: Any) -> None:
        """Start over from joint angles q (rad), e.g. when commands become enabled."""
        self._q = self.arm.clamp(q)

    def aim_point(self, R0: np.ndarray, r0: np.ndarray, target_world: np.ndarray) -> np.ndarray:
        """World point the tip is driven to: the target, or approach_offset short of it
        along the line from the first joint (fixed on the base) to the target."""
        offset = self.options.approach_offset
        if offset == 0.0:
            return target_world
        shoulder = R0 @ self.arm.xyz[0] + r0
        line = target_world - shoulder
        dist = float(np.sqrt(line @ line))
        if dist <= offset:
            return shoulder
        return target_world - line * (offset / dist)

    def _inputs(
        self, q: Any, base_pose: Any, target_world: Any, dt: float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float]:
        qa = np.asarray(q, dtype=float)
        if qa.shape != (self.arm.n,):
            raise ValueError(f"q: expected shape ({self.arm.n},), got {qa.shape}")
        R0, r0 = base_pose_parts(base_pose)
        tgt = np.asarray(target_world, dtype=float).reshape(-1)
        if tgt.shape != (3,):
            raise ValueError(f"target_world: expected 3 numbers, got shape {tgt.shape}")
        return qa, R0, r0, self.aim_point(R0, r0, tgt), _check_dt(dt)


class IkLaw(_Law):
    """The paper's law: target into the measured base frame, IK every frame, rate limit.

    a = R0^T (p - r0); q_ik = IK(a) warm-started from the previous frame's solution;
    q_des = clamp(q + clip(q_ik - q, -rate dt, rate dt)). When the warm start does not
    converge (a joint-limit local minimum on the wrong elbow branch, say), one of the arm's
    IK seeds is tried per frame, in turn, and taken if it halves the residual. `last_ik`
    holds the IK answer.
    """

    name = "ik"

    def __init__(self, arm: ArmModel, options: LawOptions | None = None) -> None:
        super().__init__(arm, options)
        self.last_ik: IkResult | None = None
        self._seeds = arm.ik_seeds
        self._next_seed = 0

    def step(self, q: Any, base_pose: Any, target_world: Any, dt: float) -> np.ndarray:
        qa, R0, r0, aim, dt = self._inputs(q, base_pose, target_world, dt)
        opts = self.options
        target_base = R0.T @ (aim - r0)
        kw = {"max_iter": opts.ik_iterations, "tol": opts.ik_tol, "damping": opts.damping}
        res = self.arm.solve_ik(target_base, self._q, **kw)
        if res.residual > opts.ik_tol:
            seed = self._seeds[self._next_seed % len(self._seeds)]
            self._next_seed += 1
            alt = self.arm.solve_ik(target_base, seed, **kw)
            if alt.residual < 0.5 * res.residual:
                res = alt
        self._q = res.q
        self.last_ik = res
        return self.arm.clamp(rate_limit(qa, res.q, self.arm.rate_limits, dt))


class GjmLaw(_Law):
    """Resolved-rate control with the generalized Jacobian of the free-floating robot.

    v = gain (p_aim - p_tip) saturated at max_tip_speed (world, m/s), with p_tip from q and
    the measured base pose; qd = J*^T (J* J*^T + damping^2 I)^-1 v with J* in the world
    (joints at a limit that qd would push outward are frozen); qd scaled down uniformly so
    that no joint exceeds its rate limit; q_des = clamp(q + qd dt).
    """

    name = "gjm"

    def __init__(self, arm: ArmModel, options: LawOptions | None = None) -> None:
        super().__init__(arm, options)
        self.last_tip_velocity = np.zeros(3)

    def step(self, q: Any, base_pose: Any, target_world: Any, dt: float) -> np.ndarray:
        qa, R0, r0, aim, dt = self._inputs(q, base_pose, target_world, dt)
        arm, opts = self.arm, self.options
        q_lim = arm.clamp(qa)
        tip_b, jac_b = arm.tip_and_generalized_jacobian(q_lim)
        v = opts.gain * (aim - (R0 @ tip_b + r0))
        speed = float(np.sqrt(v @ v))
        if speed > opts.max_tip_speed:
            v = v * (opts.max_tip_speed / speed)
        self.last_tip_velocity = v
        qd = dls_step_within_limits(R0 @ jac_b, v, opts.damping**2, q_lim, arm.lower, arm.upper)
        ratio = float(np.max(np.abs(qd) / arm.rate_limits))
        if ratio > 1.0:
            qd = qd / ratio
        q_des = arm.clamp(q_lim + qd * dt)
        return q_des


LAWS: dict[str, type[_Law]] = {"ik": IkLaw, "gjm": GjmLaw}


def make_law(name: str, arm: ArmModel, options: LawOptions | None = None) -> IkLaw | GjmLaw:
    """The control law called `name` ("ik" or "gjm") for this arm."""
    try:
        cls = LAWS[name]
    except KeyError:
        raise ValueError(f"control law {name!r} is unknown; choose one of {sorted(LAWS)}") from None
    return cls(arm, options)  # type: ignore[return-value]
