"""The overlay video: the logged quadrant canvases with the tracking windows drawn on them.

Windows come from ``/tracks`` (the message at or just before each canvas) and are drawn by
``jamicbot.vision.draw_overlay``: white squares around tracked marks, as the original tracking
vision showed them, red ones around lost marks, with the run time and sequence state on top.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np

from ..vision import Track, draw_overlay
from .logread import RunLog, decode_image
from .series import events

DEFAULT_TEMPLATE = 16
CODECS = ((".mp4", "mp4v"), (".avi", "MJPG"))
"""Tried in order; the first that OpenCV can open is used."""


def _tracks_of(message: dict) -> dict[str, Track]:
    out = {}
    for w in message.get("windows", []):
        if w.get("u") is None or w.get("v") is None:
            continue
        score = w.get("score")
        out[str(w["name"])] = Track((float(w["u"]), float(w["v"])), float(score) if score is not None else 0.0,
                                    bool(w.get("lost", False)), str(w.get("reason") or ""))
    return out


def _open_writer(path: Path, fps: float, size: tuple[int, int]) -> tuple[cv2.VideoWriter, Path]:
    for ext, fourcc in CODECS:
        p = path.with_suffix(ext)
        w = cv2.VideoWriter(str(p), cv2.VideoWriter_fourcc(*fourcc), fps, size)
        if w.isOpened():
            return w, p
        w.release()
    raise RuntimeError(f"OpenCV cannot write video here (tried {', '.join(c for _, c in CODECS)})")


def frame_rate(t: np.ndarray) -> float:
    """Frames per second of the canvases (median spacing), 30 when it cannot be told."""
    if len(t) < 2:
        return 30.0
    dt = float(np.median(np.diff(np.sort(t))))
    return float(np.clip(1.0 / dt, 1.0, 240.0)) if dt > 0 else 30.0


def write_overlay_video(log: RunLog, path: Path, progress: Callable[[int], None] | None = None) -> tuple[Path, int]:
    """Write the overlay video next to ``path`` (suffix from the codec); (file written, frames).

    ``progress(n)`` is called after each frame. Raises ``ValueError`` when the log holds no
    canvas.
    """
    canvases = sorted(log["/canvas"], key=lambda m: m.t)
    if not canvases:
        raise ValueError("the log holds no /canvas images")
    tracks = sorted(log["/tracks"], key=lambda m: m.t)
    track_t = np.array([m.t for m in tracks])
    evts = events(log)
    ev_t = np.array([e.t for e in evts])
    t = np.array([m.t for m in canvases])
    writer = None
    out_path = path
    size = None
    n = 0
    try:
        for m in canvases:
            try:
                img = decode_image(m.data)
            except ValueError:
                continue
            k = np.searchsorted(track_t, m.t + 1e-9, side="right") - 1
            trk = tracks[k].data if k >= 0 else {}
            e = np.searchsorted(ev_t, m.t + 1e-9, side="right") - 1
            state = evts[e].label if e >= 0 else None
            frame = draw_overlay(img, _tracks_of(trk), template=int(trk.get("size", DEFAULT_TEMPLATE)),
                                 time_s=m.t, state=state, label_names=True)
            if writer is None:
                size = (frame.shape[1], frame.shape[0])
                writer, out_path = _open_writer(path, frame_rate(t), size)
            elif (frame.shape[1], frame.shape[0]) != size:
                frame = cv2.resize(frame, size)
            writer.write(frame)
            n += 1
            if progress is not None:
                progress(1)
    finally:
        if writer is not None:
            writer.release()
    if n == 0:
        raise ValueError("no /canvas image of the log could be decoded")
    return out_path, n
