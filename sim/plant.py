"""Lumped model of the paper's pneumatic rig (Fig. 1, Sec. IV).

Pump -> 2 L receiver -> charge valve + orifice -> tubing + actuator -> discharge valve + orifice
-> atmosphere.  The actuator is a piston with a dead volume on a mass-spring-damper; its wall
is stiff near 0 kPa, compliant in mid range and strain-limited at the top, which is what lets a
20 ms pulse be both the large Table I change at the ends of the range and a small settled change
in the middle.  Flow follows ISO 6358 (sonic conductance, critical ratio, laminar end), in the
direction of the pressure drop only.  The actuator gas is polytropic, the receiver isothermal.

The sensor is a Honeywell SSCDANV015PGAA5 (0-15 psi gauge, 10-90 % ratiometric) read by an ADC
with quantisation and seeded Gaussian noise.  ``step`` returns what that sensor reports.

``Plant`` is itself a plug-in (see ``sim.plugin``): ``reset(p0_kpa)`` and
``step(dt_s, charge, discharge) -> sensed kPa``, plus ``true_kpa`` and ``sensed_supply_kpa``.
"""

import math
import random
from pathlib import Path

from sim.params import load_params

PLANT_DIR = Path(__file__).resolve().parent / "plants"

R_AIR = 287.05  # J/(kg K)
GAMMA = 1.4
RHO0 = 1.185  # ISO 6358 reference density, kg/m^3 (ANR)
T0 = 293.15  # ISO 6358 reference temperature, K

# Choked isentropic mass flux factor: mdot = Cd A P sqrt(gamma/(R T)) (2/(gamma+1))^((g+1)/(2(g-1))).
_CHOKE = math.sqrt(GAMMA) * (2.0 / (GAMMA + 1.0)) ** ((GAMMA + 1.0) / (2.0 * (GAMMA - 1.0)))


def available_orifices(family="paper"):
    """Orifice diameters (mm) that a family has a parameter file for, as strings like '0.9'."""
    return sorted((p.stem[len(family) + 1:] for p in PLANT_DIR.glob(f"{family}-*.toml")), key=float)


def plant_file(orifice_mm, family="paper"):
    """The TOML file of a built-in plant family at an orifice; ValueError if there is none."""
    names = {float(o): o for o in available_orifices(family)}
    try:
        key = names[float(orifice_mm)]
    except (KeyError, ValueError):
        raise ValueError(
            f"orifice_mm={orifice_mm!r} has no {family} plant file; choose one of {', '.join(names.values())}"
        ) from None
    return PLANT_DIR / f"{family}-{key}.toml"


def sonic_conductance(diameter_mm, cd, temperature_k=T0):
    """ISO 6358 sonic conductance C (m^3/(s Pa)) of an orifice, from the isentropic nozzle."""
    area = math.pi * (diameter_mm * 1e-3) ** 2 / 4.0
    return cd * area * _CHOKE / math.sqrt(R_AIR * temperature_k) / RHO0


class Valve:
    """A 2/2 solenoid valve: delays, finite stroke, minimum effective on-time = open delay.

    The armature holds for the close delay after the command drops, but a coil switched off
    sooner than ``release_build_s`` after pull-in has stored less flux and lets go in
    proportion; so a pulse just past the open delay lifts the armature partly, and the
    smallest charge shrinks continuously to nothing (0 keeps the full delay for every pulse).
    """

    def __init__(self, open_delay_s, close_delay_s, stroke_s, release_build_s=0.0):
        self.open_delay_s = open_delay_s
        self.close_delay_s = close_delay_s
        self.release_build_s = release_build_s
        self.rate = 1.0 / stroke_s
        self.reset()

    def reset(self):
        self.cmd = False
        self.since_edge_s = 1e9  # time since the last command edge
        self.hold_s = 0.0  # how long the armature stays energized after the last off edge
        self.opening = 0.0  # 0 closed .. 1 fully open

    def advance(self, h, cmd):
        """Step h seconds with the coil commanded cmd; returns the mean opening over the step.

        The armature's pull-in and release fall where they fall inside the step, not on its
        edges: a pulse's gas varies continuously with its length, as a real valve's does (on
        the step's edges, every pulse ended on the tick after its close delay, and its change
        went up in treads of a whole tick's flow)."""
        if cmd != self.cmd:
            if not cmd:
                held = self.since_edge_s - self.open_delay_s  # energized time past pull-in
                if held < 0.0:
                    self.hold_s = -1.0  # never pulled in
                elif self.release_build_s > 0.0 and held < self.release_build_s:
                    self.hold_s = self.close_delay_s * held / self.release_build_s
                else:
                    self.hold_s = self.close_delay_s
            self.cmd = cmd
            # Switched on again while the armature still holds (within its release): the coil's
            # flux never fell to drop-out, so it stays pulled in, with no new pull-in delay.
            self.since_edge_s = self.open_delay_s if cmd and self.since_edge_s < self.hold_s else 0.0
        t0 = self.since_edge_s
        self.since_edge_s = t1 = t0 + h
        if cmd:  # energized from the pull-in on: the step's last part
            if t0 >= self.open_delay_s and self.opening >= 1.0:
                return 1.0  # held open
            on = min(h, max(0.0, t1 - max(t0, self.open_delay_s)))
            return (self._ramp(h - on, -1.0) + self._ramp(on, 1.0)) / h
        if t0 >= self.hold_s and self.opening <= 0.0:
            return 0.0  # closed
        on = min(h, max(0.0, min(t1, self.hold_s) - t0))  # energized until the release: the first part
        return (self._ramp(on, 1.0) + self._ramp(h - on, -1.0)) / h

    def _ramp(self, tau, way):
        # The opening's integral over tau seconds of travel one way (clamped at 0 and 1).
        o0 = self.opening
        if tau <= 0.0:
            return 0.0
        t_end = min(tau, ((1.0 - o0) if way > 0 else o0) / self.rate)  # it stops at the end of its travel
        o1 = min(1.0, max(0.0, o0 + way * self.rate * t_end))
        self.opening = o1
        return 0.5 * (o0 + o1) * t_end + o1 * (tau - t_end)


class Plant:
    """The built-in plant: ``Plant(orifice_mm=0.9, **overrides)``.

    Parameters come from ``sim/plants/paper-<orifice>.toml``, or from ``file`` (a TOML file of
    the same keys, for a rig of your own); any key can then be overridden by keyword (``supply_kpa``, ``orifice_area_scale``, ``wall_stiffness_scale``,
    ``seed``, ...).  Unknown keys and out-of-range values raise ``sim.params.ParamError``.
    """

    def __init__(self, orifice_mm=None, file=None, **overrides):
        if file and orifice_mm is not None:
            overrides["orifice_mm"] = orifice_mm  # a file's own orifice, overridden
        path = Path(file) if file else plant_file(0.9 if orifice_mm is None else orifice_mm)
        self.params = load_params(path, overrides)
        self.id = path.stem
        self._derive()
        self.reset(0.0)

    # -- setup -----------------------------------------------------------------------------
    def _derive(self):
        p = self.params
        self.patm = p["atmosphere_kpa"] * 1e3
        self.temp = p["temperature_k"]
        self.n = p["polytropic_n"]
        self.rho_atm = self.patm / (R_AIR * self.temp)
        c_orifice = sonic_conductance(p["orifice_mm"], p["orifice_cd"], T0) * p["orifice_area_scale"]
        c_valve = sonic_conductance(p["valve_bore_mm"], p["valve_cd"], T0)
        # Two restrictions in series: conductances add like resistances in quadrature.
        self.conductance = 1.0 / math.sqrt(1.0 / c_orifice**2 + 1.0 / c_valve**2)
        self.conductance_out = self.conductance * p["exhaust_area_scale"]
        self.b = p["critical_ratio"]
        self.r_lam = p["laminar_ratio"]
        self.phi_lam = math.sqrt(1.0 - ((self.r_lam - self.b) / (1.0 - self.b)) ** 2)
        tube = math.pi * (p["tube_id_mm"] * 1e-3) ** 2 / 4.0 * p["tube_length_m"]
        self.v0 = p["dead_volume_ml"] * 1e-6 + tube
        self.area = p["piston_area_cm2"] * 1e-4
        self.mass = p["piston_mass_g"] * 1e-3
        self.damping = p["damping_ns_per_m"]
        s = p["wall_stiffness_scale"]
        self.k0 = p["spring_k0_n_per_mm"] * 1e3 * s
        self.kmid = p["spring_k_mid_n_per_mm"] * 1e3 * s
        self.x1 = p["spring_x1_mm"] * 1e-3
        self.x2 = p["strain_limit_mm"] * 1e-3
        self.kh = p["strain_k_n_per_mm2"] * 1e6 * s
        # Creep: a share of the wall's mid-range compliance that follows the pressure only with a
        # lag (a viscoelastic layer), up to the pressure where strain limiting engages.
        f = p["creep_fraction"]
        self.creep_c = f / (1.0 - f) * self.area**2 / self.kmid  # m^3 per Pa
        self.creep_p_max = self.spring_force(self.x2) / self.area
        self.creep_tau = p["creep_tau_s"]
        self.vr = p["receiver_volume_l"] * 1e-3
        self.supply_set = self.patm + p["supply_kpa"] * 1e3
        self.pump_max = p["pump_flow_lpm"] / 60000.0 * RHO0
        self.pump_band = p["pump_band_kpa"] * 1e3
        timing = (p["open_delay_ms"] * 1e-3, p["close_delay_ms"] * 1e-3, p["stroke_ms"] * 1e-3,
                  p["release_build_ms"] * 1e-3)
        self.valve_c = Valve(*timing)
        self.valve_d = Valve(*timing)
        self.full_counts = (1 << int(p["adc_bits"])) - 1
        self.range_pa = p["sensor_range_kpa"] * 1e3
        self.noise = p["noise_counts"]
        self.h_max = p["max_substep_ms"] * 1e-3
        self.rng = random.Random(int(p["seed"]))
        self.rng_supply = random.Random(int(p["seed"]) + 7919)

    def spring_force(self, x):
        """Wall force (N) at displacement x (m): stiff start, soft middle, strain-limited end."""
        f = self.kmid * x + (self.k0 - self.kmid) * self.x1 * math.tanh(x / self.x1)
        if x > self.x2:
            f += self.kh * (x - self.x2) ** 2
        return f

    def static_x(self, p_gauge_pa):
        """Displacement where the wall balances a gauge pressure (bisection on the monotone spring)."""
        target = p_gauge_pa * self.area
        lo, hi = 0.0, self.x2
        while self.spring_force(hi) < target:
            hi *= 2.0
        for _ in range(80):
            mid = 0.5 * (lo + hi)
            if self.spring_force(mid) < target:
                lo = mid
            else:
                hi = mid
        return 0.5 * (lo + hi)

    def creep_static(self, p_gauge_pa):
        """Volume (m^3) the creeping layer reaches when held at a gauge pressure."""
        return self.creep_c * min(max(p_gauge_pa, 0.0), self.creep_p_max)

    def reset(self, p0_kpa):
        """Settle the actuator at p0_kpa gauge, the receiver at its set point, both valves closed."""
        p_abs = self.patm + max(0.0, p0_kpa) * 1e3
        self.x = self.static_x(p_abs - self.patm)
        self.v = 0.0
        self.vc = self.creep_static(p_abs - self.patm)
        rho = self.rho_atm * (p_abs / self.patm) ** (1.0 / self.n)
        self.m = rho * (self.v0 + self.area * self.x + self.vc)
        self.p = p_abs
        self.ps = self.supply_set
        self.valve_c.reset()
        self.valve_d.reset()
        self.t = 0.0
        self.flow_in = 0.0  # last mass flows, kg/s, for tests and traces
        self.flow_out = 0.0

    # -- physics ---------------------------------------------------------------------------
    def _flow(self, p_up, p_down, t_up, conductance):
        """ISO 6358 mass flow (kg/s) from p_up to p_down; zero unless p_up > p_down."""
        if p_up <= p_down:
            return 0.0
        r = p_down / p_up
        if r <= self.b:
            phi = 1.0
        elif r < self.r_lam:
            q = (r - self.b) / (1.0 - self.b)
            phi = math.sqrt(1.0 - q * q)
        else:
            phi = self.phi_lam * (1.0 - r) / (1.0 - self.r_lam)
        return conductance * RHO0 * p_up * math.sqrt(T0 / t_up) * phi

    def step(self, dt_s, charge, discharge):
        """Advance dt_s with the valves commanded as given; return the sensed gauge kPa."""
        n_sub = max(1, int(math.ceil(dt_s / self.h_max - 1e-9)))
        h = dt_s / n_sub
        for _ in range(n_sub):
            self._substep(h, bool(charge), bool(discharge))
        return self._sense(self.p, self.rng)

    def _substep(self, h, charge, discharge):
        patm, n = self.patm, self.n
        s_c = self.valve_c.advance(h, charge)
        s_d = self.valve_d.advance(h, discharge)
        vol = self.v0 + self.area * self.x + self.vc
        p = self.p
        t_act = p * vol / (self.m * R_AIR)
        q_in = s_c * self._flow(self.ps, p, self.temp, self.conductance) if s_c > 0.0 else 0.0
        q_out = s_d * self._flow(p, patm, t_act, self.conductance_out) if s_d > 0.0 else 0.0
        dm = h * (q_in - q_out)
        # Never let one step carry the actuator past the pressure that drives it.
        m_sup = self.rho_atm * (self.ps / patm) ** (1.0 / n) * vol
        m_atm = self.rho_atm * vol
        m_new = self.m + dm
        if q_in > 0.0 and m_new > m_sup:
            m_new = max(self.m, m_sup)
        if q_out > 0.0 and m_new < m_atm:
            m_new = min(self.m, m_atm)
        self.m = m_new
        # Receiver: isothermal, pump throttles linearly over its band below the set point.
        drive = (self.supply_set - self.ps) / self.pump_band
        pump = self.pump_max * (1.0 if drive >= 1.0 else (drive if drive > 0.0 else 0.0))
        self.ps += h * R_AIR * self.temp / self.vr * (pump - q_in)
        # Piston: semi-implicit so the heavy damping stays stable at millisecond steps.
        force = self.area * (p - patm) - self.spring_force(self.x)
        self.v = (self.v + h * force / self.mass) / (1.0 + h * self.damping / self.mass)
        self.x += h * self.v
        if self.x < 0.0:
            self.x, self.v = 0.0, 0.0
        if self.creep_c:
            self.vc += (self.creep_static(p - patm) - self.vc) * (1.0 - math.exp(-h / self.creep_tau))
        vol = self.v0 + self.area * self.x + self.vc
        self.p = patm * (self.m / (vol * self.rho_atm)) ** n
        self.flow_in, self.flow_out = q_in, q_out
        self.t += h

    def _sense(self, p_abs, rng):
        frac = 0.1 + 0.8 * (p_abs - self.patm) / self.range_pa
        counts = round(frac * self.full_counts + rng.gauss(0.0, self.noise))
        counts = min(self.full_counts, max(0, counts))
        return ((counts / self.full_counts) - 0.1) / 0.8 * self.range_pa * 1e-3

    # -- what a rig would let you observe ---------------------------------------------------
    @property
    def true_kpa(self):
        return (self.p - self.patm) * 1e-3

    @property
    def sensed_supply_kpa(self):
        return self._sense(self.ps, self.rng_supply)

    @property
    def valves_open(self):
        """Opening fraction of the charge and discharge valves (0..1)."""
        return self.valve_c.opening, self.valve_d.opening
