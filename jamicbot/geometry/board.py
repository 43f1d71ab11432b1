"""Chessboard (or ChArUco) calibration of a fixed stereo rig (left, right).

Steps: sub-pixel corners in every image (a whole chessboard, or a ChArUco board where
partial views count); intrinsics per camera (OpenCV's calibrateCamera as the start); stereo
extrinsics from the per-view board poses (rotation chordal mean); then one joint
Levenberg-Marquardt refinement (our own: dense normal equations, block-wise finite-difference
Jacobian) of both cameras' fx, fy, cx, cy, k1, k2, p1, p2 (and k3 unless fixed), the right
camera's pose relative to the left, and every board pose, over all corners of all views.

Board frame: inner corner (i, j) at (i * square, j * square, 0) m. World frame: the left
camera (origin="left") or the board of view N (origin="view:N", N counted from 0 over the
image pairs given, the board then defines the rack frame).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Sequence

import cv2
import numpy as np

from jamicbot.geometry.camera import CameraModel
from jamicbot.geometry.dlt import CalibrationError
from jamicbot.geometry.rotations import exp_so3, log_so3, nearest_rotation

CAMERAS = ("left", "right")
#: a view is flagged bad when its RMS exceeds this multiple of the median view RMS
BAD_VIEW_FACTOR = 3.0


def board_points(pattern: tuple[int, int], square: float) -> np.ndarray:
    """Inner-corner positions (cols*rows, 3) in the board frame, OpenCV's corner order."""
    cols, rows = pattern
    j, i = np.mgrid[0:rows, 0:cols]
    return np.stack([i.ravel() * square, j.ravel() * square, np.zeros(cols * rows)], axis=1)


def detect_chessboard(image: np.ndarray, pattern: tuple[int, int]) -> np.ndarray | None:
    """Sub-pixel inner corners (cols*rows, 2) of a chessboard in a grey or BGR image, or None.

    Orientation is made consistent: the first corner is the one nearer the image's top-left
    (boards turned by less than 90 degrees in the image keep the same numbering).
    """
    gray = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    flags = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
    found, corners = cv2.findChessboardCorners(gray, pattern, flags=flags)
    if not found:
        found, corners = cv2.findChessboardCornersSB(gray, pattern, flags=cv2.CALIB_CB_EXHAUSTIVE)
        if not found:
            return None
    else:
        # search window: a third of the smallest corner spacing
        c = corners.reshape(-1, 2)
        spacing = np.min(np.linalg.norm(np.diff(c.reshape(pattern[1], pattern[0], 2), axis=1), axis=2))
        win = int(np.clip(spacing / 3, 2, 11))
        corners = cv2.cornerSubPix(gray, corners, (win, win), (-1, -1),
                                   (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 100, 1e-4))
    c = corners.reshape(-1, 2).astype(float)
    if c[0].sum() > c[-1].sum():
        c = c[::-1].copy()
    return c


#: ChArUco dictionaries accepted by name (OpenCV's aruco module)
CHARUCO_DICTS = ("DICT_4X4_50", "DICT_4X4_100", "DICT_5X5_50", "DICT_5X5_100", "DICT_6X6_50", "DICT_6X6_250",
                 "DICT_ARUCO_ORIGINAL")


def charuco_board(pattern: tuple[int, int], square: float, marker: float, dictionary: str = "DICT_4X4_50"):
    """OpenCV CharucoBoard with pattern = inner corners (columns, rows), i.e. one square more
    each way; its corner id k is our inner corner (k % columns, k // columns)."""
    if dictionary not in CHARUCO_DICTS:
        raise CalibrationError(f"unknown ChArUco dictionary {dictionary!r}; use one of {', '.join(CHARUCO_DICTS)}")
    if not 0 < marker < square:
        raise CalibrationError(f"marker side {marker} m must be positive and smaller than the square {square} m")
    d = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, dictionary))
    return cv2.aruco.CharucoBoard((pattern[0] + 1, pattern[1] + 1), square, marker, d)


def detect_charuco(image: np.ndarray, board, min_corners: int = 6) -> tuple[np.ndarray, np.ndarray] | None:
    """ChArUco corners: (ids (K,), sub-pixel uv (K,2)) with ids indexing board_points, or None
    when fewer than min_corners are found. Partial views are fine."""
    gray = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    cc, ci, _, _ = cv2.aruco.CharucoDetector(board).detectBoard(gray)
    if cc is None or ci is None or len(ci) < min_corners:
        return None
    return ci.ravel().astype(int), cc.reshape(-1, 2).astype(float)


@dataclass
class StereoBoardCalibration:
    """Result of calibrate_stereo_board: cameras in the chosen world frame, RMS (px)."""

    cameras: dict[str, CameraModel]
    world_frame: str
    rms_px: dict[str, float]                     # per camera over all its corners
    view_rms_px: list[dict[str, float | None]]   # per view: {"left": rms or None, "right": ...}
    bad_views: list[int]                         # views with RMS > BAD_VIEW_FACTOR x median
    board_poses: list[tuple[np.ndarray, np.ndarray]]  # per view (R, t) board -> left camera
    residuals: dict[str, list[np.ndarray | None]] = field(default_factory=dict)  # per camera, per view (N,2)
    rms_total_px: float = 0.0


def _param_camera(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    fx, fy, cx, cy = x[:4]
    return np.array([[fx, 0, cx], [0, fy, cy], [0, 0, 1.0]]), x[4:9]


def _project(K, dist, R, t, X):
    """Project board points X (N,3) with board->camera R, t; vectorised OpenCV model."""
    Xc = X @ R.T + t
    x = Xc[:, 0] / Xc[:, 2]
    y = Xc[:, 1] / Xc[:, 2]
    k1, k2, p1, p2, k3 = dist
    r2 = x * x + y * y
    rad = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
    xd = x * rad + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
    yd = y * rad + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
    return np.stack([K[0, 0] * xd + K[0, 2], K[1, 1] * yd + K[1, 2]], axis=1)


def _block_residual(x: np.ndarray, ci: int, slot: int, X: np.ndarray, uv: np.ndarray) -> np.ndarray:
    K, d = _param_camera(x[9 * ci: 9 * ci + 9])
    p = x[24 + 6 * slot: 30 + 6 * slot]
    Rb, tb = exp_so3(p[:3]), p[3:]
    if ci == 1:
        Rrl = exp_so3(x[18:21])
        Rb, tb = Rrl @ Rb, Rrl @ tb + x[21:24]
    return (_project(K, d, Rb, tb, X) - uv).ravel()


def _refine(x0: np.ndarray, free: np.ndarray, blocks: list, max_iter: int = 50):
    """Levenberg-Marquardt over all parameters; the Jacobian by central differences, block by
    block (a view's pose only touches that view's corners, a camera's intrinsics only its own)."""
    starts = np.concatenate([[0], np.cumsum([2 * len(b[4]) for b in blocks])])

    def params_of(ci, slot):
        idx = list(range(9 * ci, 9 * ci + 9)) + (list(range(18, 24)) if ci == 1 else []) \
            + list(range(24 + 6 * slot, 30 + 6 * slot))
        return [i for i in idx if free[i]]

    cols = {i: k for k, i in enumerate(np.flatnonzero(free))}
    deps = [params_of(ci, slot) for ci, _, slot, _, _ in blocks]

    def residuals(x):
        return np.concatenate([_block_residual(x, ci, slot, Xb, uv) for ci, _, slot, Xb, uv in blocks])

    def jacobian(x, r):
        J = np.zeros((starts[-1], len(cols)))
        for b, ((ci, _, slot, Xb, uv), dep) in enumerate(zip(blocks, deps)):
            a, e = starts[b], starts[b + 1]
            for i in dep:
                h = 1e-6 * max(1.0, abs(x[i]))
                xp, xm = x.copy(), x.copy()
                xp[i] += h
                xm[i] -= h
                J[a:e, cols[i]] = (_block_residual(xp, ci, slot, Xb, uv) - _block_residual(xm, ci, slot, Xb, uv)) / (2 * h)
        return J

    x = x0.copy()
    r = residuals(x)
    cost = float(r @ r)
    lam = 1e-3
    for _ in range(max_iter):
        J = jacobian(x, r)
        H = J.T @ J
        g = J.T @ r
        D = np.diag(np.maximum(np.diag(H), 1e-12))
        improved = False
        while lam < 1e10:
            step = np.linalg.solve(H + lam * D, -g)
            xn = x.copy()
            xn[free] += step
            rn = residuals(xn)
            cn = float(rn @ rn)
            if np.isfinite(cn) and cn < cost:
                improved = True
                rel = (cost - cn) / cost
                x, r, cost = xn, rn, cn
                lam = max(lam / 10, 1e-9)
                break
            lam *= 10
        if not improved or rel < 1e-10:
            break
    return x, r


def _as_ids(view, n: int) -> tuple[np.ndarray, np.ndarray] | None:
    if view is None:
        return None
    if isinstance(view, tuple):
        ids, uv = view
        return np.asarray(ids, dtype=int), np.asarray(uv, dtype=float).reshape(-1, 2)
    uv = np.asarray(view, dtype=float).reshape(-1, 2)
    if len(uv) != n:
        raise CalibrationError(f"a view has {len(uv)} corners, the board has {n}; give (ids, uv) for partial views")
    return np.arange(n), uv


def calibrate_stereo_points(corners: dict[str, Sequence], pattern: tuple[int, int],
                            square: float, image_size: tuple[int, int], origin: str = "left",
                            fix_k3: bool = True) -> StereoBoardCalibration:
    """Stereo calibration from detected corners: corners["left"][v] is the (N,2) corners of a
    whole board, an (ids, uv) pair for a partial view (ChArUco), or None (board not found in
    view v); the same for "right"; image_size (width, height) shared by both cameras.
    fix_k3 keeps k3 = 0 (boards that do not reach the image corners cannot determine it)."""
    nviews = len(corners["left"])
    if len(corners["right"]) != nviews:
        raise CalibrationError("left and right need the same number of views")
    X = board_points(pattern, square)
    corners = {cam: [_as_ids(v, len(X)) for v in corners[cam]] for cam in CAMERAS}
    both = [v for v in range(nviews) if corners["left"][v] is not None and corners["right"][v] is not None]
    if len(both) < 3:
        raise CalibrationError(f"the board was found in both cameras in {len(both)} views; need 3 or more")
    origin_view = None
    if origin != "left":
        if not origin.startswith("view:") or not origin[5:].isdigit():
            raise CalibrationError(f"origin must be 'left' or 'view:N', got {origin!r}")
        origin_view = int(origin[5:])
        if origin_view >= nviews or corners["left"][origin_view] is None:
            raise CalibrationError(f"origin view {origin_view}: the board was not found in the left image")
    # intrinsics and per-view poses per camera (OpenCV's calibrateCamera as the start)
    intr, poses = {}, {}
    for cam in CAMERAS:
        views = [v for v in range(nviews) if corners[cam][v] is not None]
        if len(views) < 3:
            raise CalibrationError(f"the board was found in {len(views)} {cam} images; need 3 or more")
        _, K, d, rv, tv = cv2.calibrateCamera([X[corners[cam][v][0]].astype(np.float32) for v in views],
                                              [corners[cam][v][1].astype(np.float32) for v in views],
                                              image_size, None, None, flags=cv2.CALIB_FIX_K3 if fix_k3 else 0)
        intr[cam] = np.r_[K[0, 0], K[1, 1], K[0, 2], K[1, 2], d.ravel()[:5]]
        poses[cam] = {v: (cv2.Rodrigues(r)[0], t.ravel()) for v, r, t in zip(views, rv, tv)}
    # stereo extrinsics: right <- left
    rel = [(poses["right"][v][0] @ poses["left"][v][0].T, v) for v in both]
    R_rl = nearest_rotation(sum(r for r, _ in rel))
    t_rl = np.median([poses["right"][v][1] - R_rl @ poses["left"][v][1] for v in both], axis=0)
    # OpenCV's stereoCalibrate on the corners both cameras saw gives the start of the joint
    # refinement below (which also takes the views only one camera saw): it only goes down
    # from there, so it ends no worse than OpenCV
    common = [np.intersect1d(corners["left"][v][0], corners["right"][v][0]) for v in both]
    if all(len(c) >= 4 for c in common):
        def pick(cam: str, v: int, ids: np.ndarray) -> np.ndarray:
            """The corners of view v with the given ids, in that order."""
            i, uv = corners[cam][v]
            row = {int(k): n for n, k in enumerate(i)}
            return uv[[row[int(k)] for k in ids]].astype(np.float32)

        Ks = {cam: _param_camera(intr[cam])[0] for cam in CAMERAS}
        flags = cv2.CALIB_USE_INTRINSIC_GUESS | (cv2.CALIB_FIX_K3 if fix_k3 else 0)
        crit = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 200, 1e-12)
        _, K1, d1, K2, d2, R_rl, t_rl, _, _, rvs, tvs, _ = cv2.stereoCalibrateExtended(
            [X[c].astype(np.float32) for c in common], [pick("left", v, c) for v, c in zip(both, common)],
            [pick("right", v, c) for v, c in zip(both, common)], Ks["left"], intr["left"][4:9].copy(),
            Ks["right"], intr["right"][4:9].copy(), image_size, None, None, flags=flags, criteria=crit)
        t_rl = t_rl.ravel()
        for cam, K, d in (("left", K1, d1), ("right", K2, d2)):
            intr[cam] = np.r_[K[0, 0], K[1, 1], K[0, 2], K[1, 2], d.ravel()[:5]]
        for v, r, t in zip(both, rvs, tvs):
            poses["left"][v] = (cv2.Rodrigues(r)[0], t.ravel())
    # board poses in the left camera frame (from the right camera when the left missed it)
    board0 = []
    for v in range(nviews):
        if v in poses["left"]:
            board0.append(poses["left"][v])
        elif v in poses["right"]:
            Rr, tr = poses["right"][v]
            board0.append((R_rl.T @ Rr, R_rl.T @ (tr - t_rl)))
        else:
            board0.append(None)
    active = [v for v in range(nviews) if board0[v] is not None]
    # parameter vector: left intr (9), right intr (9), rel pose (6), then 6 per active view
    x0 = [intr["left"], intr["right"], log_so3(R_rl), t_rl]
    for v in active:
        x0 += [log_so3(board0[v][0]), board0[v][1]]
    x0 = np.concatenate(x0)
    blocks = []  # (camera index, view index, active slot, board points, observed corners)
    for ci, cam in enumerate(CAMERAS):
        for slot, v in enumerate(active):
            if corners[cam][v] is not None:
                ids, uv = corners[cam][v]
                blocks.append((ci, v, slot, X[ids], uv))

    free = np.ones(len(x0), dtype=bool)
    if fix_k3:
        free[[8, 17]] = False
        x0[[8, 17]] = 0.0
    x, r = _refine(x0, free, blocks)
    # report
    r = r.reshape(-1, 2)
    per_block = np.split(r, np.cumsum([len(b[4]) for b in blocks])[:-1])
    res = {cam: [None] * nviews for cam in CAMERAS}
    view_rms: list[dict[str, float | None]] = [{cam: None for cam in CAMERAS} for _ in range(nviews)]
    for (ci, v, *_), rb in zip(blocks, per_block):
        res[CAMERAS[ci]][v] = rb
        view_rms[v][CAMERAS[ci]] = float(np.sqrt(np.mean(np.sum(rb ** 2, axis=1))))
    rms = {}
    for ci, cam in enumerate(CAMERAS):
        rr = np.concatenate([rb for (c, *_), rb in zip(blocks, per_block) if c == ci])
        rms[cam] = float(np.sqrt(np.mean(np.sum(rr ** 2, axis=1))))
    combined = [float(np.sqrt(np.mean([s ** 2 for s in d.values() if s is not None]))) if any(
        s is not None for s in d.values()) else None for d in view_rms]
    med = np.median([c for c in combined if c is not None])
    bad = [v for v, c in enumerate(combined) if c is not None and c > BAD_VIEW_FACTOR * med]
    # cameras in the world frame
    Rrl, trl = exp_so3(x[18:21]), x[21:24]
    board_poses = [(exp_so3(x[24 + 6 * s: 27 + 6 * s]), x[27 + 6 * s: 30 + 6 * s]) for s in range(len(active))]
    pose_of_view = {v: board_poses[s] for s, v in enumerate(active)}
    if origin_view is None:
        Rw, tw, frame = np.eye(3), np.zeros(3), "left camera (x right, y down, z forward)"
    else:
        Rw, tw = pose_of_view[origin_view]
        frame = f"calibration board of view {origin_view} (x along columns, y along rows, z into the board)"
    cams = {}
    for ci, cam in enumerate(CAMERAS):
        K, d = _param_camera(x[9 * ci: 9 * ci + 9])
        R, t = (Rw, tw) if ci == 0 else (Rrl @ Rw, Rrl @ tw + trl)
        cams[cam] = CameraModel(K, d, R, t, image_size, rms_px=rms[cam])
    return StereoBoardCalibration(
        cameras=cams, world_frame=frame, rms_px=rms, view_rms_px=view_rms, bad_views=bad,
        board_poses=[pose_of_view.get(v) for v in range(nviews)], residuals=res,
        rms_total_px=float(np.sqrt(np.mean(np.sum(r ** 2, axis=1)))))


def calibrate_stereo_board(left: Sequence[np.ndarray], right: Sequence[np.ndarray], pattern: tuple[int, int],
                           square: float, origin: str = "left", fix_k3: bool = True,
                           progress: Callable[[int, int], None] | None = None,
                           charuco: tuple[str, float] | None = None) -> StereoBoardCalibration:
    """Calibrate a stereo rig from image pairs (grey or BGR arrays, left[v] with right[v]).

    pattern: inner corners (columns, rows), e.g. (9, 6); square: side in metres.
    charuco: (dictionary name, marker side in metres) for a ChArUco board of that pattern
    (partial views count); None for a plain chessboard.
    progress(done, total) is called after each image is searched for the board.
    """
    if len(left) != len(right):
        raise CalibrationError(f"got {len(left)} left and {len(right)} right images; they must pair up")
    if not left:
        raise CalibrationError("no images")
    sizes = {(im.shape[1], im.shape[0]) for im in list(left) + list(right)}
    if len(sizes) != 1:
        raise CalibrationError(f"all images must have the same size, got {sorted(sizes)}")
    total = 2 * len(left)
    corners: dict[str, list] = {"left": [], "right": []}
    done = 0
    board = charuco_board(pattern, square, charuco[1], charuco[0]) if charuco else None
    for cam, imgs in (("left", left), ("right", right)):
        for im in imgs:
            corners[cam].append(detect_charuco(im, board) if board is not None else detect_chessboard(im, pattern))
            done += 1
            if progress:
                progress(done, total)
    return calibrate_stereo_points(corners, pattern, square, sizes.pop(), origin, fix_k3)
