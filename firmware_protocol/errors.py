"""The protocol's error: a ProtocolError (jamicbot's device error family) with a machine reason."""

from __future__ import annotations

from jamicbot.devices.errors import ProtocolError

REASONS = ("cobs", "crc", "length", "type", "range", "oversize")


class FrameError(ProtocolError):
    """A frame or message that cannot be decoded or encoded; ``reason`` is one of REASONS."""

    def __init__(self, message: str, reason: str) -> None:
        self.reason = reason
        super().__init__(message)
