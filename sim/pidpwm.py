"""The usual peer baseline: PID on the pressure error driving fixed-frequency valve PWM
(PneuSoRD drives its valves at 40 Hz).  Host-side (floats), same update() interface as the
shared/ controllers.  Gains come from sim/tuning.json (python -m sim.tune)."""

from shared.valves import CHARGE, CLOSED, DISCHARGE

PWM_HZ = 40


class PidPwm:
    def __init__(self, kp, ki, kd, hz=PWM_HZ):
        self.kp, self.ki, self.kd = kp, ki, kd  # per kPa of error, duty fraction
        self.period_us = int(1e6 / hz)
        self.reset()

    def reset(self):
        self.integral = 0.0
        self.prev = None
        self.period_start = None
        self.on_us = 0
        self.valve = CLOSED

    def update(self, now_us, p_pa, ref_pa):
        if self.period_start is None or now_us - self.period_start >= self.period_us:
            self.period_start = now_us if self.period_start is None else self.period_start + self.period_us
            e = (ref_pa - p_pa) / 1000.0
            dt = self.period_us / 1e6
            d = 0.0 if self.prev is None else (e - self.prev) / dt
            self.prev = e
            u = self.kp * e + self.ki * (self.integral + e * dt) + self.kd * d
            if -1.0 < u < 1.0:
                self.integral += e * dt  # integrate only when not saturated (anti-windup)
            u = max(-1.0, min(1.0, u))
            self.on_us = int(abs(u) * self.period_us)
            self.valve = CHARGE if u > 0 else DISCHARGE
        return self.valve if now_us - self.period_start < self.on_us else CLOSED
