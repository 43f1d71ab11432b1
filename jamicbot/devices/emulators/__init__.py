"""Byte-level emulators of servo buses on a pseudo-terminal, for tests and for people.

    from jamicbot.devices.emulators import DynamixelBusEmulator, FeetechBusEmulator
    with DynamixelBusEmulator(ids=[1, 2, 3]) as emu:
        print(emu.path)                    # open it with dynamixel-sdk, Dynamixel Wizard, jamicbot servos
        emu.inject(2, "silent", count=1)   # faults: silent, corrupt, late, wrong_model
        emu.packets(0x83)                  # the sync writes received

``tools/servo_emulator.py`` runs one from the command line.
"""

from .dynamixel import DynamixelBusEmulator, crc16, x_series
from .protocol1 import DynamixelP1BusEmulator, FeetechBusEmulator, mx28, scs0009, sts3215
from .servo_bus import FAULT_KINDS, BusEmulator, EmulatedServo, Item, Packet, ServoModel

__all__ = [
    "FAULT_KINDS", "BusEmulator", "DynamixelBusEmulator", "DynamixelP1BusEmulator", "EmulatedServo",
    "FeetechBusEmulator", "Item", "Packet", "ServoModel", "crc16", "mx28", "scs0009", "sts3215", "x_series",
]
