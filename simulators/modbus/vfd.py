"""An H100-style spindle VFD on Modbus RTU (pure model; served by :mod:`simulators.modbus.server`).

Map (grblHAL ``vfd/h100.c``): run forward = coil 0x49, reverse = coil 0x4A, stop = coil 0x4B
(FC05, value 0xFF00); set frequency = holding register 0x0201 in 0.1 Hz (FC06); output frequency
feedback = input register 0x0000 in 0.1 Hz (FC04); max / min frequency = holding registers 0x0005 /
0x000B (FC03). The output frequency ramps toward the set frequency at ``ramp`` Hz/s.
"""

from __future__ import annotations

from dataclasses import dataclass

COIL_FORWARD, COIL_REVERSE, COIL_STOP = 0x49, 0x4A, 0x4B
REG_SET_FREQ, REG_OUT_FREQ, REG_MAX_FREQ, REG_MIN_FREQ = 0x0201, 0x0000, 0x0005, 0x000B
REGISTER_COUNT = REG_SET_FREQ + 1
ILLEGAL_ADDRESS, ILLEGAL_VALUE = 2, 3


@dataclass
class VfdModel:
    """Spindle drive state. Frequencies in 0.1 Hz units, ``ramp`` in Hz/s, ``rpm_per_hz`` for S words."""

    max_freq: int = 4000          # 400.0 Hz (24,000 rpm on a 2-pole spindle)
    min_freq: int = 0
    ramp: float = 200.0           # Hz/s
    rpm_per_hz: float = 60.0
    direction: int = 0            # +1 forward, -1 reverse, 0 stopped
    set_freq: int = 0
    out_freq: float = 0.0         # 0.1 Hz units, always >= 0

    def run(self, direction: int) -> None:
        """+1 forward, -1 reverse, 0 stop."""
        self.direction = direction

    def set_rpm(self, rpm: float) -> None:
        """Set the frequency for a spindle speed in rpm (clamped to min/max)."""
        self.set_freq = int(round(min(max(rpm / self.rpm_per_hz * 10.0, self.min_freq), self.max_freq)))

    def drive_from_program(self, spindle: float, aux: int) -> None:
        """What a cutter's output block does: aux bit0 on, bit1 reverse, ``spindle`` rpm."""
        if aux & 1 and spindle > 0:
            self.set_rpm(spindle)
            self.run(-1 if aux & 2 else 1)
        else:
            self.run(0)

    def tick(self, dt: float) -> None:
        """Ramp the output frequency for ``dt`` s."""
        target = float(self.set_freq) if self.direction else 0.0
        step = self.ramp * 10.0 * dt
        if self.out_freq < target:
            self.out_freq = min(target, self.out_freq + step)
        else:
            self.out_freq = max(target, self.out_freq - step)

    @property
    def rpm(self) -> float:
        """Output speed in rpm (signed by direction)."""
        sign = -1.0 if self.direction < 0 else 1.0
        return sign * self.out_freq / 10.0 * self.rpm_per_hz

    def on_write(self, function_code: int, address: int, values: list) -> int | None:
        """Apply a master's write (FC05 coils, FC06/FC16 registers); a Modbus exception code or None."""
        if function_code in (5, 15):
            for k, on in enumerate(values):
                coil = address + k
                if coil not in (COIL_FORWARD, COIL_REVERSE, COIL_STOP):
                    return ILLEGAL_ADDRESS
                if on:
                    self.run({COIL_FORWARD: 1, COIL_REVERSE: -1, COIL_STOP: 0}[coil])
            return None
        for k, value in enumerate(values):
            reg = address + k
            if reg == REG_SET_FREQ:
                if not self.min_freq <= value <= self.max_freq:
                    return ILLEGAL_VALUE
                self.set_freq = int(value)
            elif reg == REG_MAX_FREQ:
                self.max_freq = int(value)
            elif reg == REG_MIN_FREQ:
                self.min_freq = int(value)
            else:
                return ILLEGAL_ADDRESS
        return None

    def publish(self, registers: list[int], start_address: int = 0) -> None:
        """Write feedback and coil states into a shared register list (coil N = bit N % 16 of register N)."""
        def put(addr: int, value: int) -> None:
            registers[addr - start_address] = value & 0xFFFF
        put(REG_OUT_FREQ, int(round(self.out_freq)))
        put(REG_MAX_FREQ, self.max_freq)
        put(REG_MIN_FREQ, self.min_freq)
        put(REG_SET_FREQ, self.set_freq)
        for coil, on in ((COIL_FORWARD, self.direction > 0), (COIL_REVERSE, self.direction < 0),
                         (COIL_STOP, self.direction == 0)):
            put(coil, (1 << (coil % 16)) if on else 0)
