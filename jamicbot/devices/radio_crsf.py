"""The ``radio-crsf`` actuator: RC_CHANNELS_PACKED frames to an ExpressLRS / Crossfire TX module.

A sender thread sends one frame every ``1 / packet_rate`` s with the newest channel values
(a write only replaces them, it never queues). Channels without a joint or aux value are at
centre (992 = 1500 us). ``set_torque(False)`` sends every joint at its centre pulse.
Sending starts at enable and stops at disable (after one neutral frame); the module's
receiver then goes to its own failsafe.
"""

from __future__ import annotations

import threading
import time

import serial

from ..clock import Clock
from .bridge_link import serial_open_error
from .crsf import ADDR_TX_MODULE, N_CHANNELS, rc_channels_frame, us_to_value
from .errors import DeviceError, DeviceNotFound
from .jointmap import JointMap
from .radio import RadioActuator


class CrsfActuator(RadioActuator):
    backend = "radio-crsf"

    def __init__(self, name: str, jmap: JointMap, port: str, baud: int = 400_000, packet_rate: float = 150.0,
                 address: int = ADDR_TX_MODULE, clock: Clock | None = None,
                 serial_factory=serial.serial_for_url) -> None:
        super().__init__(name, jmap, N_CHANNELS, {}, clock)
        self.port, self.baud, self.packet_rate, self.address = port, baud, packet_rate, address
        self._serial_factory = serial_factory
        self._ser = None
        self._frame = rc_channels_frame(self._values(), address)
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._error: DeviceError | None = None
        self.frames_sent = 0

    @classmethod
    def from_config(cls, cfg, ctx, name: str) -> "CrsfActuator":
        dev = cls(name, JointMap.from_rig(cfg, ctx.rig.arm), cfg.port, cfg.baud, cfg.packet_rate, cfg.address,
                  ctx.clock)
        ctx.shared["actuator"] = dev
        return dev

    def _values(self) -> list[int]:
        return [us_to_value(u) for u in self.channel_values(N_CHANNELS)]

    def _open(self) -> None:
        try:
            self._ser = self._serial_factory(self.port, baudrate=self.baud, timeout=0.02, write_timeout=0.5)
        except (serial.SerialException, ValueError) as e:
            raise serial_open_error(e, self.port, "CRSF module") from None
        self._error = None

    def _enable(self) -> None:
        self._stop.clear()
        self._thread = threading.Thread(target=self._send_loop, name=f"crsf {self.port}", daemon=True)
        self._thread.start()

    def _disable(self) -> None:
        self.torque_on = False
        try:
            self._output(self.channel_values())
            self._stop.set()
            if self._thread is not None:
                self._thread.join(1.0)
            self._send_now()
        finally:
            self.torque_on = True
            self._thread = None

    def _close(self) -> None:
        self._stop.set()
        if self._ser is not None:
            try:
                self._ser.close()
            finally:
                self._ser = None

    def _output(self, us: list[int]) -> None:
        if self._error is not None:
            raise self._error
        f = rc_channels_frame(self._values(), self.address)
        with self._lock:
            self._frame = f

    def _send_now(self) -> None:
        with self._lock:
            f = self._frame
        try:
            self._ser.write(f)
            self.frames_sent += 1
        except (serial.SerialException, OSError) as e:
            self._error = DeviceNotFound(f"CRSF port failed: {e}; check the cable", self.port)
            raise self._error from None

    def _send_loop(self) -> None:
        period = 1.0 / self.packet_rate
        t = time.monotonic()
        while not self._stop.is_set():
            try:
                self._send_now()
            except DeviceError:
                return
            t += period
            now = time.monotonic()
            if t < now - period:  # fell behind (a stall): restart the schedule instead of bursting
                t = now
            self._stop.wait(max(0.0, t - now))

    def describe(self) -> str:
        return f"CRSF to 0x{self.address:02X} on {self.port} at {self.baud} baud, {self.packet_rate:g} Hz"
