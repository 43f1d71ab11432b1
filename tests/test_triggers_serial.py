"""Serial triggers: modem-status lines through loop:// (CTS follows RTS, DSR follows DTR),
byte and line patterns through loop:// and a pty."""

from __future__ import annotations

import os
import threading
import time
import tty

import pytest
import serial

from jamicbot.devices import BuildContext, build
from jamicbot.devices.errors import DeviceNotFound
from jamicbot.devices.serial_trigger import SerialTrigger, parse_byte
from jamicbot.errors import UsageError
from jamicbot.rig.devices import SerialTriggerCfg


@pytest.fixture
def loop():
    ser = serial.serial_for_url("loop://", timeout=0.02)
    ser.rts = False
    ser.dtr = False
    yield ser


def _on(ser):
    return lambda *a, **k: ser


@pytest.mark.parametrize("line,drive", [("CTS", "rts"), ("DSR", "dtr")])
def test_modem_line_goes_active(loop, line, drive):
    trig = SerialTrigger("drop_start", "loop://", mode="modem", modem_line=line, debounce=0.005,
                         serial_factory=_on(loop))
    with trig:
        trig.enable()
        time.sleep(0.01)
        assert trig.poll() is None
        t_set = time.monotonic()
        setattr(loop, drive, True)
        ev = trig.wait(1.0)
        assert ev is not None and f"{line} active" in ev.detail
        assert ev.t == pytest.approx(t_set, abs=0.02)  # sampled every 1 ms, stamped halfway; slack for a loaded machine
        assert 0 <= ev.latency < 0.1
        # bounce within the debounce, then a real second edge 30 ms later: ignored by the base (first edge only)
        setattr(loop, drive, False)
        time.sleep(0.002)
        setattr(loop, drive, True)
        time.sleep(0.03)
        setattr(loop, drive, False)
        time.sleep(0.01)
        setattr(loop, drive, True)
        time.sleep(0.01)
        trig.poll()
        assert trig.ignored == 1 and trig.bounces >= 1


def test_modem_line_already_active_at_enable_does_not_fire(loop):
    loop.rts = True
    trig = SerialTrigger("t", "loop://", mode="modem", modem_line="CTS", serial_factory=_on(loop))
    with trig:
        trig.enable()
        assert trig.wait(0.05) is None  # only inactive -> active counts
        loop.rts = False
        time.sleep(0.01)
        loop.rts = True
        assert trig.wait(1.0) is not None


def test_byte_pattern_through_loop(loop):
    trig = SerialTrigger("t", "loop://", mode="byte", pattern="0x53", debounce=0.0, serial_factory=_on(loop))
    with trig:
        trig.enable()
        loop.write(b"xyz")
        assert trig.wait(0.05) is None
        t0 = time.monotonic()
        loop.write(b"abSc")
        ev = trig.wait(1.0)
        assert ev is not None and ev.detail == "byte 0x53"
        assert ev.t == pytest.approx(t0, abs=0.03)


def test_line_pattern_through_a_pty():
    master, slave = os.openpty()
    tty.setraw(slave)
    try:
        cfg = SerialTriggerCfg(type="serial", port=os.ttyname(slave), baud=9600, mode="line",
                               pattern=r"^DROP\s+(\d+)$")
        trig = build("trigger", cfg, BuildContext(rig=None), "drop_start")
        with trig:
            trig.enable()
            os.write(master, b"HELLO 1\r\nDROP x\r\nDR")
            assert trig.wait(0.05) is None
            threading.Timer(0.02, os.write, (master, b"OP 42\r\n")).start()
            ev = trig.wait(1.0)
            assert ev is not None and "DROP 42" in ev.detail
            assert 0 <= ev.latency < 0.1
    finally:
        os.close(master)
        os.close(slave)


def test_pattern_parsing_and_errors():
    assert parse_byte("A") == 0x41 and parse_byte("0x1b") == 0x1B and parse_byte("0X00") == 0
    with pytest.raises(UsageError, match="0xNN"):
        parse_byte("AB")
    with pytest.raises(UsageError, match="regular expression"):
        SerialTrigger("t", "loop://", mode="line", pattern="(")
    with pytest.raises(ValueError, match="modem_line"):
        SerialTriggerCfg(type="serial", port="loop://", mode="modem")
    with pytest.raises(DeviceNotFound, match="jamicbot ports"):
        SerialTrigger("t", "/dev/ttyNOPE9", mode="byte", pattern="S").open()
