"""Faults the virtual board can inject (python -m sim.board --fault KIND --fault-at S).

Each fault acts on channel 0 from S seconds of plant time on; they stand in for what goes
wrong on a real rig.  The firmware is not told: it has to notice.
"""

import random

KINDS = {
    "sensor-open": "the sensor wire breaks: the ADC reads 0",
    "sensor-short": "the sensor output shorts to supply: the ADC reads full scale",
    "sensor-stuck": "the reading freezes at its last value",
    "sensor-noisy": "the reading turns noisy (+-3 % of full scale)",
    "i2c-nak": "the I2C sensor stops acknowledging",
    "i2c-diag": "the I2C sensor reports a diagnostic status",
    "supply-lost": "the pump and receiver lose pressure (the receiver vents)",
    "leak": "the actuator leaks to atmosphere",
    "valve-stuck-open": "the charge valve sticks open whatever its pin says",
    "loop-stall": "the firmware's loop stalls for 500 ms while the plant goes on",
    "power-loss": "the board loses power (valves close) and boots again 200 ms later",
}
STALL_US = 500000
POWER_OFF_US = 200000


class Fault:
    def __init__(self, kind, at_s):
        if kind not in KINDS:
            raise ValueError(f"unknown fault {kind!r} (choose {', '.join(KINDS)})")
        self.kind, self.at_us = kind, int(at_s * 1e6)
        self.active = False
        self.done = False  # one-shot faults (stall, power loss) have happened
        self.frozen = None
        self.rng = random.Random(5)

    def arm(self, plant_t):
        if not self.active and plant_t >= self.at_us:
            self.active = True
            return True
        return False

    def valves(self, charge, discharge):
        if self.active and self.kind == "valve-stuck-open":
            return True, discharge
        return charge, discharge

    def plant_step(self, plant, dt_s):
        """Physical faults applied to the built-in plant after each step (sim-internal)."""
        if not self.active:
            return
        if self.kind == "leak" and hasattr(plant, "m"):
            plant.m -= dt_s * 2e-6 * max(0.0, plant.p - plant.patm) / 1e4  # a small hole
        if self.kind == "supply-lost" and hasattr(plant, "supply_set"):
            plant.supply_set = plant.patm
            plant.ps += (plant.patm - plant.ps) * min(1.0, dt_s * 5.0)

    def reading(self, word, full, nak):
        """A sensor word as the faulty sensor reports it."""
        if not self.active:
            return word
        k = self.kind
        if k == "sensor-open":
            return 0
        if k == "sensor-short":
            return full
        if k == "sensor-stuck":
            self.frozen = word if self.frozen is None else self.frozen
            return self.frozen
        if k == "sensor-noisy":
            return max(0, min(full, word + int(self.rng.uniform(-0.03, 0.03) * full)))
        if k == "i2c-nak":
            return nak
        if k == "i2c-diag":
            return (3 << 14) | (word & 0x3FFF)
        return word
