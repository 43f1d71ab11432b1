"""What is plugged in: serial ports (pyserial) and V4L2 capture devices (their formats).

V4L2 devices are enumerated with the kernel's own ioctls (VIDIOC_QUERYCAP, VIDIOC_ENUM_FMT,
VIDIOC_ENUM_FRAMESIZES), so no v4l-utils install is needed.
"""

from __future__ import annotations

import fcntl
import glob
import os
import struct
from dataclasses import dataclass, field

from serial.tools import list_ports


@dataclass(frozen=True)
class SerialPort:
    device: str
    vid_pid: str
    description: str
    serial_number: str


def serial_ports() -> list[SerialPort]:
    """Serial ports with USB VID:PID (blank for non-USB), description and serial number."""
    out = []
    for p in sorted(list_ports.comports(), key=lambda p: p.device):
        vp = f"{p.vid:04x}:{p.pid:04x}" if p.vid is not None and p.pid is not None else ""
        out.append(SerialPort(p.device, vp, p.description or "", p.serial_number or ""))
    return out


# ---------------------------------------------------------------------------------- V4L2

def _ioc(direction: int, nr: int, size: int) -> int:
    return (direction << 30) | (size << 16) | (ord("V") << 8) | nr


_CAP = struct.Struct("16s32s32sIII12x")  # struct v4l2_capability
_FMT = struct.Struct("III32sII12x")  # struct v4l2_fmtdesc
_FSZ = struct.Struct("IIIIIIIII8x")  # struct v4l2_frmsizeenum (discrete or stepwise union)
VIDIOC_QUERYCAP = _ioc(2, 0, _CAP.size)
VIDIOC_ENUM_FMT = _ioc(3, 2, _FMT.size)
VIDIOC_ENUM_FRAMESIZES = _ioc(3, 74, _FSZ.size)
V4L2_CAP_VIDEO_CAPTURE = 0x1
V4L2_CAP_DEVICE_CAPS = 0x80000000
V4L2_BUF_TYPE_VIDEO_CAPTURE = 1
V4L2_FRMSIZE_TYPE_DISCRETE = 1


def _ioctl(fd: int, request: int, buf: bytes) -> bytes | None:
    """One ioctl; None when the driver says no (end of an enumeration, or unsupported)."""
    b = bytearray(buf)
    try:
        fcntl.ioctl(fd, request, b, True)
    except OSError:
        return None
    return bytes(b)


@dataclass
class VideoDevice:
    path: str
    card: str
    driver: str
    bus: str
    formats: dict[str, list[str]] = field(default_factory=dict)  # fourcc -> ["640x480", ...]


def _fourcc(v: int) -> str:
    return "".join(chr((v >> (8 * i)) & 0xFF) for i in range(4))


def probe_video_device(path: str) -> VideoDevice | None:
    """Capabilities and formats of one /dev/videoN; None if it is not a capture device."""
    try:
        fd = os.open(path, os.O_RDWR | os.O_NONBLOCK)
    except OSError:
        return None
    try:
        cap = _ioctl(fd, VIDIOC_QUERYCAP, bytes(_CAP.size))
        if cap is None:
            return None
        driver, card, bus, _ver, caps, dev_caps = _CAP.unpack(cap)
        effective = dev_caps if caps & V4L2_CAP_DEVICE_CAPS else caps
        if not effective & V4L2_CAP_VIDEO_CAPTURE:
            return None
        dev = VideoDevice(path, card.rstrip(b"\0").decode(errors="replace"),
                          driver.rstrip(b"\0").decode(errors="replace"), bus.rstrip(b"\0").decode(errors="replace"))
        for i in range(64):
            r = _ioctl(fd, VIDIOC_ENUM_FMT, _FMT.pack(i, V4L2_BUF_TYPE_VIDEO_CAPTURE, 0, b"", 0, 0))
            if r is None:
                break
            pixfmt = _FMT.unpack(r)[4]
            sizes = []
            for j in range(64):
                s = _ioctl(fd, VIDIOC_ENUM_FRAMESIZES, _FSZ.pack(j, pixfmt, 0, 0, 0, 0, 0, 0, 0))
                if s is None:
                    break
                _, _, kind, w, h, *rest = _FSZ.unpack(s)
                if kind == V4L2_FRMSIZE_TYPE_DISCRETE:
                    sizes.append(f"{w}x{h}")
                else:  # stepwise/continuous: min and max
                    sizes.append(f"{w}x{rest[1]}..{h}x{rest[2]}")
                    break
            dev.formats[_fourcc(pixfmt)] = sizes
        return dev
    finally:
        os.close(fd)


def video_devices() -> list[VideoDevice]:
    """Every V4L2 capture device under /dev/video*."""
    paths = sorted(glob.glob("/dev/video*"), key=lambda p: (len(p), p))
    return [d for d in (probe_video_device(p) for p in paths) if d is not None]
