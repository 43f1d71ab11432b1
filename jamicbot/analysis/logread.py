"""Reading a run log back, including one cut short by a crash.

    from jamicbot.analysis.logread import read_log
    log = read_log("logs/jamicbot-mock-20261213T101500Z.mcap")
    for m in log["/joints/command"]:
        m.t, m.data["positions"]          # run-clock seconds, the decoded JSON message
    log.summary, log.rig_text, log.complete, log.truncation

The file is read as a stream of records, not through its summary section, so a file without
footer (a run killed by SIGKILL or a power cut) reads up to its last complete chunk and the
reader stops cleanly at the truncation (``complete`` is False, ``truncation`` says why).
"""

from __future__ import annotations

import base64
import json
import os
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
from mcap.records import Attachment, Channel, Footer, Message, Metadata, Schema
from mcap.stream_reader import StreamReader

from ..errors import UsageError

MCAP_MAGIC = b"\x89MCAP0\r\n"


@dataclass(frozen=True)
class LogMessage:
    """One message: ``t`` on the run clock (s), the raw ``log_time_ns`` and the decoded ``data``."""

    t: float
    log_time_ns: int
    data: dict


@dataclass
class RunLog:
    """A run log read into memory: messages per topic in file order, attachments, metadata.

    ``complete`` is True when the file ends with its footer and closing magic (a finished
    run); ``truncation`` tells where reading stopped otherwise.
    """

    path: Path
    messages: dict[str, list[LogMessage]] = field(default_factory=dict)
    schemas: dict[str, str] = field(default_factory=dict)
    attachments: dict[str, bytes] = field(default_factory=dict)
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    complete: bool = False
    truncation: str | None = None
    clock_origin_ns: int = 0

    def __getitem__(self, topic: str) -> list[LogMessage]:
        return self.messages.get(topic, [])

    @property
    def topics(self) -> list[str]:
        return sorted(self.messages)

    @property
    def pose_methods(self) -> list[str]:
        """Methods with a ``/pose/<method>`` channel, in the order they first appear."""
        return [t.split("/")[2] for t in self.schemas if t.startswith("/pose/") and t.count("/") == 2]

    @property
    def summary(self) -> dict | None:
        s = self["/summary"]
        return s[-1].data if s else None

    @property
    def rig_name(self) -> str:
        return self.metadata.get("jamicbot", {}).get("rig", self.path.stem)

    @property
    def rig_text(self) -> str | None:
        a = self.attachments.get("rig.yaml")
        return a.decode() if a is not None else None

    @property
    def calibration_text(self) -> str | None:
        a = self.attachments.get("calibration.yaml")
        return a.decode() if a is not None else None

    @property
    def duration(self) -> float:
        ts = [m.t for msgs in self.messages.values() for m in (msgs[0], msgs[-1]) if msgs]
        return max(ts) - min(ts) if ts else 0.0


def decode_image(message: dict) -> np.ndarray:
    """The image of a ``foxglove.CompressedImage`` message (BGR or grey uint8, as encoded)."""
    buf = np.frombuffer(base64.b64decode(message["data"]), dtype=np.uint8)
    img = cv2.imdecode(buf, cv2.IMREAD_UNCHANGED)
    if img is None:
        raise ValueError(f"cannot decode a {message.get('format', '?')} image")
    return img


def check_mcap(path: str | os.PathLike) -> Path:
    """The path when it names a readable MCAP file; ``UsageError`` (one line) otherwise."""
    p = Path(path)
    if not p.exists():
        raise UsageError(f"{p}: file not found; give the path of a run log (.mcap)")
    if p.is_dir():
        raise UsageError(f"{p}: is a directory; give one run log (.mcap) in it")
    try:
        with open(p, "rb") as f:
            head = f.read(len(MCAP_MAGIC))
    except OSError as e:
        raise UsageError(f"{p}: cannot read: {e.strerror or e}") from None
    if head != MCAP_MAGIC:
        raise UsageError(f"{p}: not an MCAP file (bad magic); give a jamicbot run log")
    return p


def read_log(path: str | os.PathLike, topics: Iterable[str] | None = None) -> RunLog:
    """Read a run log; ``topics`` limits which topics' messages are decoded (all by default).

    Tolerates a missing summary section and footer: reading stops at the first record that is
    cut short or fails its CRC. ``UsageError`` when the path is not an MCAP file.
    """
    p = check_mcap(path)
    wanted = set(topics) if topics is not None else None
    out = RunLog(path=p)
    schema_names: dict[int, str] = {}
    channels: dict[int, str] = {}
    raw: list[tuple[str, int, bytes]] = []
    with open(p, "rb") as f:
        reader = StreamReader(f, validate_crcs=True)
        try:
            for rec in reader.records:
                if isinstance(rec, Message):
                    topic = channels.get(rec.channel_id)
                    if topic is not None and (wanted is None or topic in wanted):
                        raw.append((topic, rec.log_time, rec.data))
                elif isinstance(rec, Schema):
                    schema_names[rec.id] = rec.name
                elif isinstance(rec, Channel):
                    channels[rec.id] = rec.topic
                    out.schemas[rec.topic] = schema_names.get(rec.schema_id, "")
                elif isinstance(rec, Attachment):
                    out.attachments[rec.name] = bytes(rec.data)
                elif isinstance(rec, Metadata):
                    out.metadata[rec.name] = dict(rec.metadata)
                elif isinstance(rec, Footer):
                    out.complete = True
        except Exception as e:  # a torn tail: short read, bad CRC, corrupt compression
            out.truncation = f"{type(e).__name__}: {e}" if str(e) else type(e).__name__
            out.complete = False
    origin = out.metadata.get("jamicbot", {}).get("clock_origin_ns")
    if origin is not None:
        out.clock_origin_ns = int(origin)
    elif raw:
        out.clock_origin_ns = min(ns for _, ns, _ in raw)
    for topic, ns, data in raw:
        try:
            msg = json.loads(data)
        except (UnicodeDecodeError, json.JSONDecodeError):
            continue
        out.messages.setdefault(topic, []).append(LogMessage((ns - out.clock_origin_ns) / 1e9, ns, msg))
    return out
