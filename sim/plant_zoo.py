"""The plant zoo: a seeded family of plausible actuators around the default plant.

``member(n)`` is zoo member n, ``--plant zoo:N`` everywhere a plant is taken.  Each member is the
built-in model (``sim/plant.py``) with every physical key drawn from ``RANGES`` below by a
generator seeded with n, so ``zoo:17`` is the same actuator on every machine.  A draw must pass
``sanity``, the member's own short check; one that fails is drawn again (attempt 1, 2, ...), so
every member is sane by construction and the attempt is part of what the seed names.

The ranges are those of hobby and lab soft-robot rigs: the paper's orifices and beyond
(0.35-1.2 mm), small fingers to larger bellows, walls from stiff to soft, from no creep to the
slow wall's 3 s, valves from quick to sluggish, supplies from a weak pump to a regulated line.
"""

import math
import random
from functools import lru_cache

from sim.plant import Plant, plant_file

# key: (low, high, scale): "lin" draws uniformly, "log" uniformly in log space.
RANGES = {
    "orifice_mm": (0.35, 1.2, "log"),
    "orifice_cd": (0.6, 0.95, "lin"),
    "valve_bore_mm": (1.2, 2.4, "lin"),
    "open_delay_ms": (2.0, 8.0, "lin"),
    "close_delay_ms": (3.0, 10.0, "lin"),
    "stroke_ms": (1.0, 6.0, "lin"),
    "release_build_ms": (0.0, 6.0, "lin"),
    "supply_kpa": (70.0, 130.0, "lin"),
    "receiver_volume_l": (0.5, 4.0, "log"),
    "pump_flow_lpm": (4.0, 15.0, "lin"),
    "tube_length_m": (0.3, 2.0, "lin"),
    "dead_volume_ml": (6.0, 40.0, "log"),
    "piston_area_cm2": (2.5, 6.0, "lin"),
    "piston_mass_g": (20.0, 80.0, "lin"),
    "spring_k0_n_per_mm": (1.5, 6.0, "lin"),
    "spring_k_mid_n_per_mm": (0.2, 2.0, "log"),
    "spring_x1_mm": (0.5, 2.5, "lin"),
    "strain_k_n_per_mm2": (0.2, 3.0, "log"),
    "creep_tau_s": (0.05, 3.0, "log"),
    "polytropic_n": (1.0, 1.4, "lin"),
    "noise_counts": (0.3, 3.0, "log"),
    "exhaust_area_scale": (0.6, 1.0, "lin"),
}
# Drawn as other quantities, then turned into keys (see _draw):
WALL_TAU_S = (0.01, 0.15)  # wall damping over mid-range stiffness: how fast the elastic wall follows
STRAIN_AT_KPA = (35.0, 70.0)  # gauge pressure where the strain-limiting layer engages
CREEP_FRACTION = (0.0, 0.5)  # share of the mid-range compliance that creeps (a quarter of members: none)
MAX_ATTEMPTS = 50


def _uniform(rng, lo, hi, scale="lin"):
    if scale == "log":
        return math.exp(rng.uniform(math.log(lo), math.log(hi)))
    return rng.uniform(lo, hi)


def _draw(rng):
    p = {key: _uniform(rng, *spec) for key, spec in RANGES.items()}
    p["orifice_area_scale"] = 1.0
    p["wall_stiffness_scale"] = 1.0
    p["damping_ns_per_m"] = _uniform(rng, *WALL_TAU_S, "log") * p["spring_k_mid_n_per_mm"] * 1e3
    p["creep_fraction"] = 0.0 if rng.random() < 0.25 else rng.uniform(*CREEP_FRACTION)
    # The strain limit as a displacement: where the soft wall balances the drawn pressure.
    k0, kmid, x1 = p["spring_k0_n_per_mm"], p["spring_k_mid_n_per_mm"], p["spring_x1_mm"]
    force = _uniform(rng, *STRAIN_AT_KPA) * 1e3 * p["piston_area_cm2"] * 1e-4  # N
    lo, hi = 0.0, 1e4
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if kmid * mid + (k0 - kmid) * x1 * math.tanh(mid / x1) < force:
            lo = mid
        else:
            hi = mid
    p["strain_limit_mm"] = 0.5 * (lo + hi)
    return p


def sanity(plant):
    """The member's own check: a list of what is wrong (empty when sane).

    At rest the pressure holds; a 20 ms pulse of either valve from mid range changes the
    settled pressure in its own direction by less than the supply allows; the relaxation ends
    (the pressure stops moving); nothing is NaN.
    """
    problems = []
    supply = plant.params["supply_kpa"]
    settle_s = 1.0 + 6.0 * plant.params["creep_tau_s"] + 20.0 * plant.damping / plant.kmid
    for charge in (True, False):
        plant.reset(30.0)
        for _ in range(20):
            plant.step(1e-3, charge, not charge)
        tail = []
        for i in range(int(settle_s * 1000)):
            plant.step(1e-3, False, False)
            if i % 100 == 0:
                tail.append(plant.true_kpa)
        dp = plant.true_kpa - 30.0
        name = "charge" if charge else "discharge"
        if not all(math.isfinite(v) for v in tail):
            problems.append(f"{name}: pressure is not finite")
            continue
        if not (0.0 < (dp if charge else -dp) < (supply - 30.0 if charge else 30.0)):
            problems.append(f"{name}: 20 ms from 30 kPa settles {dp:+.2f} kPa")
        if abs(tail[-1] - tail[-6]) > 0.05:
            problems.append(f"{name}: still moving {tail[-1] - tail[-6]:+.3f} kPa in the last 0.5 s")
    plant.reset(30.0)
    for _ in range(2000):
        plant.step(1e-3, False, False)
    if abs(plant.true_kpa - 30.0) > 1e-6:
        problems.append(f"at rest the pressure drifts to {plant.true_kpa:.4f} kPa")
    return problems


@lru_cache(maxsize=None)
def member_params(n):
    """The drawn keys of member n (and the draw attempt that passed the sanity check)."""
    if n < 0:
        raise ValueError(f"zoo:{n}: a zoo member is a whole number >= 0")
    for attempt in range(MAX_ATTEMPTS):
        rng = random.Random(f"zoo:{n}:{attempt}")
        params = _draw(rng)
        params["seed"] = n
        if not sanity(Plant(file=plant_file(0.9), **params)):
            return params, attempt
    raise RuntimeError(f"zoo:{n}: no sane draw in {MAX_ATTEMPTS} attempts")  # never seen


def member(n, **overrides):
    """Zoo member n as a plant; ``overrides`` (``--plant-args``) replace drawn keys."""
    params, _ = member_params(n)
    plant = Plant(file=plant_file(0.9), **dict(params, **overrides))
    plant.id = f"zoo:{n}"
    return plant
