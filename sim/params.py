"""Plant parameter files: the schema, the loader and its one-line errors.

Every key of ``sim/plants/*.toml`` is listed in ``SCHEMA`` with its section, the range it must
lie in and its unit.  ``load_params`` reads a file, applies keyword overrides and checks both,
raising ``ParamError`` with a message that names the key (and the file).
"""

import tomllib

# key: (section, rule, unit and meaning)
#   rule "pos": > 0, "nonneg": >= 0, "ratio": strictly between 0 and 1, "unit": 0 <= x < 1,
#   "int": whole number >= 0
SCHEMA = {
    "supply_kpa": ("supply", "pos", "receiver set point, kPa gauge"),
    "receiver_volume_l": ("supply", "pos", "air receiver volume, L"),
    "pump_flow_lpm": ("supply", "nonneg", "pump free-air flow at full drive, L/min (ANR)"),
    "pump_band_kpa": ("supply", "pos", "pump drive falls to zero over this band below the set point, kPa"),
    "valve_bore_mm": ("valve", "pos", "valve seat bore in series with the orifice, mm"),
    "valve_cd": ("valve", "pos", "discharge coefficient of the valve seat"),
    "open_delay_ms": ("valve", "nonneg", "command on to armature motion; the minimum effective on-time, ms"),
    "close_delay_ms": ("valve", "nonneg", "command off to armature return, ms"),
    "stroke_ms": ("valve", "pos", "armature travel time, ms"),
    "release_build_ms": ("valve", "nonneg", "energized time past pull-in before the full close delay holds, ms"),
    "orifice_mm": ("orifice", "pos", "restrictor diameter, mm"),
    "orifice_cd": ("orifice", "pos", "discharge coefficient of the restrictor"),
    "orifice_area_scale": ("orifice", "pos", "effective-area factor (0.75 = partly clogged)"),
    "exhaust_area_scale": ("orifice", "pos", "effective-area factor of the discharge path alone (exhaust port, silencer)"),
    "critical_ratio": ("orifice", "ratio", "ISO 6358 critical pressure ratio b"),
    "laminar_ratio": ("orifice", "ratio", "pressure ratio above which flow is taken as linear"),
    "tube_id_mm": ("tubing", "pos", "tubing inner diameter, mm"),
    "tube_length_m": ("tubing", "nonneg", "tubing length, m"),
    "dead_volume_ml": ("actuator", "pos", "actuator volume at rest, mL"),
    "piston_area_cm2": ("actuator", "pos", "equivalent piston area, cm^2"),
    "piston_mass_g": ("actuator", "pos", "moving mass of the wall, g"),
    "damping_ns_per_m": ("actuator", "pos", "viscous wall damping, N s/m"),
    "spring_k0_n_per_mm": ("actuator", "pos", "wall stiffness at rest, N/mm"),
    "spring_k_mid_n_per_mm": ("actuator", "pos", "wall stiffness in mid range, N/mm"),
    "spring_x1_mm": ("actuator", "pos", "displacement over which the initial stiffness fades, mm"),
    "strain_limit_mm": ("actuator", "pos", "displacement where strain limiting engages, mm"),
    "strain_k_n_per_mm2": ("actuator", "nonneg", "quadratic hardening beyond the strain limit, N/mm^2"),
    "creep_fraction": ("actuator", "unit", "share of the mid-range wall compliance that creeps, 0 <= f < 1"),
    "creep_tau_s": ("actuator", "pos", "time constant of the creeping share, s"),
    "wall_stiffness_scale": ("actuator", "pos", "multiplies the spring force (1.3 = 30 % stiffer)"),
    "polytropic_n": ("gas", "pos", "polytropic exponent in the actuator"),
    "temperature_k": ("gas", "pos", "supply and ambient temperature, K"),
    "atmosphere_kpa": ("gas", "pos", "ambient absolute pressure, kPa"),
    "sensor_range_kpa": ("sensor", "pos", "sensor full scale, kPa gauge"),
    "adc_bits": ("sensor", "int", "ADC resolution, bits"),
    "noise_counts": ("sensor", "nonneg", "noise standard deviation, ADC counts"),
    "seed": ("sensor", "int", "noise seed"),
    "max_substep_ms": ("integration", "pos", "longest internal integration step, ms"),
}


class ParamError(ValueError):
    """A plant parameter problem; str() is the one-line message for the user."""


def _check(key, value, where):
    if key not in SCHEMA:
        raise ParamError(f"{where}: unknown key '{key}'")
    rule = SCHEMA[key][1]
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParamError(f"{where}: key '{key}' must be a number, got {value!r}")
    value = float(value)
    if value != value or value in (float("inf"), float("-inf")):
        raise ParamError(f"{where}: key '{key}' must be finite, got {value}")
    if rule == "pos" and value <= 0:
        raise ParamError(f"{where}: key '{key}' must be > 0, got {value:g}")
    if rule in ("nonneg", "int") and value < 0:
        raise ParamError(f"{where}: key '{key}' must be >= 0, got {value:g}")
    if rule == "ratio" and not 0 < value < 1:
        raise ParamError(f"{where}: key '{key}' must lie strictly between 0 and 1, got {value:g}")
    if rule == "unit" and not 0 <= value < 1:
        raise ParamError(f"{where}: key '{key}' must be >= 0 and < 1, got {value:g}")
    if rule == "int" and value != int(value):
        raise ParamError(f"{where}: key '{key}' must be a whole number, got {value:g}")
    return value


def load_params(path, overrides=None):
    """Read a plant TOML file, apply overrides, and return a flat, checked {key: float}."""
    try:
        with open(path, "rb") as f:
            doc = tomllib.load(f)
    except OSError as e:
        raise ParamError(f"{path}: cannot read ({e.strerror})") from None
    except tomllib.TOMLDecodeError as e:
        raise ParamError(f"{path}: unparsable TOML ({e})") from None
    params = {}
    for section, table in doc.items():
        if not isinstance(table, dict):
            raise ParamError(f"{path}: key '{section}' must sit inside a [section]")
        for key, value in table.items():
            if key in SCHEMA and SCHEMA[key][0] != section:
                raise ParamError(f"{path}: key '{key}' belongs in [{SCHEMA[key][0]}], not [{section}]")
            params[key] = _check(key, value, str(path))
    missing = [k for k in SCHEMA if k not in params]
    if missing:
        raise ParamError(f"{path}: missing key '{missing[0]}' (in [{SCHEMA[missing[0]][0]}])")
    for key, value in (overrides or {}).items():
        params[key] = _check(key, value, "plant override")
    if params["laminar_ratio"] <= params["critical_ratio"]:
        raise ParamError(f"{path}: key 'laminar_ratio' must exceed 'critical_ratio'")
    return params
