"""`jamicbot ports` and `jamicbot cameras`: what is plugged in."""

from __future__ import annotations

import argparse

from ..devices.discovery import serial_ports, video_devices
from .table import table


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("ports", help="list serial ports (servo adapters, the bridge, trigger boxes)")
    p.set_defaults(func=run_ports)
    p = sub.add_parser("cameras", help="list V4L2 cameras and the formats they offer")
    p.set_defaults(func=run_cameras)


def run_ports(args: argparse.Namespace) -> int:
    ports = serial_ports()
    if not ports:
        print("no serial ports found (is the adapter plugged in? on Linux, is brltty holding a CH340?)")
        return 0
    print(table(["port", "vid:pid", "description", "serial"],
                [(p.device, p.vid_pid, p.description, p.serial_number) for p in ports]))
    return 0


def run_cameras(args: argparse.Namespace) -> int:
    devs = video_devices()
    if not devs:
        print("no V4L2 capture devices found (/dev/video*); check the cable, and that you are in the 'video' group")
        return 0
    rows = []
    for d in devs:
        fmts = "; ".join(f"{k} {' '.join(v[:6])}{' ...' if len(v) > 6 else ''}" for k, v in d.formats.items())
        rows.append((d.path, d.card, d.bus, fmts or "(no formats reported)"))
    print(table(["device", "card", "bus", "formats and sizes"], rows))
    return 0
