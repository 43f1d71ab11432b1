"""Small rotation helpers for the control layer (radians, right-handed frames)."""

from __future__ import annotations

from typing import Any

import numpy as np


def skew(v: Any) -> np.ndarray:
    """3x3 cross-product matrix: skew(a) @ b == a x b."""
    x, y, z = (float(c) for c in np.asarray(v, dtype=float).reshape(3))
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def rpy_to_matrix(rpy: Any) -> np.ndarray:
    """Fixed-axis roll-pitch-yaw (rad) to a rotation matrix: R = Rz(yaw) Ry(pitch) Rx(roll)."""
    r, p, y = (float(c) for c in np.asarray(rpy, dtype=float).reshape(3))
    cr, sr = np.cos(r), np.sin(r)
    cp, sp = np.cos(p), np.sin(p)
    cy, sy = np.cos(y), np.sin(y)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )
