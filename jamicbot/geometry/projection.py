"""Vectorised projection with analytic Jacobians over stacked observations.

Each observation row i belongs to a camera; the per-row camera data (R, t, K entries,
distortion) are gathered once so that one numpy pass projects every observation of every
camera. Used by triangulation, pose estimation and their covariance.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from jamicbot.geometry.camera import CameraModel


class StackedCameras:
    """Camera parameters gathered per observation row: index (M,) into cams."""

    __slots__ = ("R", "t", "fx", "fy", "s", "cx", "cy", "dist", "has_dist")

    def __init__(self, cams: Sequence[CameraModel], index: np.ndarray):
        F = np.array([c._flat for c in cams])[np.asarray(index, dtype=int)]
        self.R = F[:, :9].reshape(-1, 3, 3)
        self.t = F[:, 9:12]
        self.fx, self.fy, self.s, self.cx, self.cy = F[:, 12], F[:, 13], F[:, 14], F[:, 15], F[:, 16]
        self.has_dist = any(c._has_dist for c in cams)
        self.dist = F[:, 17:25].T if self.has_dist else None

    def project(self, Xw: np.ndarray, jacobian: bool = False):
        """World points (M,3), one per row -> pixels (M,2), camera depth (M,), and with
        jacobian=True d(uv)/d(Xw) (M,2,3)."""
        Xc = np.matmul(self.R, Xw[:, :, None])[:, :, 0] + self.t
        z = Xc[:, 2]
        iz = 1.0 / z
        x = Xc[:, 0] * iz
        y = Xc[:, 1] * iz
        if self.has_dist:
            k1, k2, p1, p2, k3, k4, k5, k6 = self.dist
            r2 = x * x + y * y
            num = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
            den = 1.0 + r2 * (k4 + r2 * (k5 + r2 * k6))
            rad = num / den
            xy2 = 2.0 * x * y
            xd = x * rad + p1 * xy2 + p2 * (r2 + 2.0 * x * x)
            yd = y * rad + p1 * (r2 + 2.0 * y * y) + p2 * xy2
        else:
            xd, yd = x, y
        uv = np.empty((len(z), 2))
        uv[:, 0] = self.fx * xd + self.s * yd + self.cx
        uv[:, 1] = self.fy * yd + self.cy
        if not jacobian:
            return uv, z
        if self.has_dist:
            dnum = k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2)
            dden = k4 + r2 * (2.0 * k5 + 3.0 * k6 * r2)
            drad = (dnum * den - num * dden) / (den * den)
            cross = 2.0 * x * y * drad + 2.0 * p1 * x + 2.0 * p2 * y
            a = rad + 2.0 * x * x * drad + 2.0 * p1 * y + 6.0 * p2 * x
            d = rad + 2.0 * y * y * drad + 6.0 * p1 * y + 2.0 * p2 * x
            # d(uv)/d(x,y) = Kp @ Jd, Kp = [[fx, s], [0, fy]]
            A00 = self.fx * a + self.s * cross
            A01 = self.fx * cross + self.s * d
            A10 = self.fy * cross
            A11 = self.fy * d
        else:
            A00, A01, A10, A11 = self.fx, self.s, 0.0 * self.fx, self.fy
        # d(x,y)/d(Xc) = [[iz, 0, -x iz], [0, iz, -y iz]]
        B = np.empty((len(z), 2, 3))
        B[:, 0, 0] = A00 * iz
        B[:, 0, 1] = A01 * iz
        B[:, 0, 2] = -(A00 * x + A01 * y) * iz
        B[:, 1, 0] = A10 * iz
        B[:, 1, 1] = A11 * iz
        B[:, 1, 2] = -(A10 * x + A11 * y) * iz
        return uv, z, np.matmul(B, self.R)
