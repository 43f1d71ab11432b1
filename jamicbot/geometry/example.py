"""The example rig geometry (synthetic, metres): two cameras about a 10 cm base cube.

World (rack) frame: z up, the holder (cube centre) at the origin. Cameras at 0.8 m,
azimuth -25 deg (left) and +25 deg (right) about the -y axis (50 deg apart), 640x480,
f = 800 px, mild barrel distortion. Nine marks: three on the -x face (seen by the left camera
only), three on the +x face (right camera only), three on the -y face (both cameras).
Used by the pose and calibration benchmarks and tests.
"""

from __future__ import annotations

import numpy as np

from jamicbot.geometry.camera import CameraModel


def look_at(center: np.ndarray, target: np.ndarray, up=(0.0, 0.0, 1.0)) -> tuple[np.ndarray, np.ndarray]:
    """World->camera R, t for a camera at center looking at target, image v axis along -up."""
    center, target, up = (np.asarray(v, dtype=float) for v in (center, target, up))
    z = target - center
    z /= np.linalg.norm(z)
    x = np.cross(-up, z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    R = np.stack([x, y, z])
    return R, -R @ center


def example_cameras(distance: float = 0.8, half_angle_deg: float = 25.0, f: float = 800.0,
                    dist=(-0.05, 0.01, 0.0, 0.0, 0.0)) -> dict[str, CameraModel]:
    """{'left', 'right'} cameras of the example rig."""
    K = np.array([[f, 0.0, 320.0], [0.0, f, 240.0], [0.0, 0.0, 1.0]])
    cams = {}
    for name, sign in (("left", -1.0), ("right", 1.0)):
        az = np.deg2rad(sign * half_angle_deg)
        c = distance * np.array([np.sin(az), -np.cos(az), 0.05])
        R, t = look_at(c, np.zeros(3))
        cams[name] = CameraModel(K, list(dist), R, t, (640, 480))
    return cams


def example_marks(half: float = 0.05) -> dict[str, np.ndarray]:
    """Nine marks (base frame, m) on three faces of a cube of side 2*half."""
    s = 0.6 * half
    return {
        "L1": np.array([-half, -s, s]), "L2": np.array([-half, s, s * 0.2]), "L3": np.array([-half, -s * 0.3, -s]),
        "R1": np.array([half, -s, s]), "R2": np.array([half, s, -s * 0.2]), "R3": np.array([half, -s * 0.4, -s]),
        "S1": np.array([-s, -half, s]), "S2": np.array([s, -half, s * 0.5]), "S3": np.array([0.0, -half, -s]),
    }


def example_visibility() -> dict[str, list[str]]:
    """Which marks each camera sees in the nominal pose."""
    return {"left": ["L1", "L2", "L3", "S1", "S2", "S3"], "right": ["R1", "R2", "R3", "S1", "S2", "S3"]}


def example_board_views(n: int, pattern: tuple[int, int] = (9, 6), square: float = 0.03, seed: int = 0,
                        tilt_deg: float = 25.0, spread: float = 0.08) -> list[tuple[np.ndarray, np.ndarray]]:
    """n board poses (R, t) board -> world for the example rig: the board faces the cameras
    near the rack origin, tilted up to tilt_deg and shifted up to spread metres."""
    rng = np.random.default_rng(seed)
    cols, rows = pattern
    centre = np.array([(cols - 1) * square / 2, (rows - 1) * square / 2, 0.0])
    R_wb = np.array([[1.0, 0, 0], [0, 0, 1], [0, -1, 0]])  # board x -> world x, y -> -z, z -> +y
    from jamicbot.geometry.rotations import exp_so3
    out = []
    for _ in range(n):
        w = np.deg2rad(rng.uniform(-tilt_deg, tilt_deg, 3)) * np.array([1.0, 1.0, 0.5])
        R = exp_so3(w) @ R_wb
        t = rng.uniform(-spread, spread, 3) * np.array([1.0, 0.5, 1.0]) - R @ centre
        out.append((R, t))
    return out
