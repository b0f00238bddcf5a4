# The board's JSON config: loading and checking, with one clear message per problem.
# Documented (every key, with an example) in docs/firmware.md.

import json

from shared.inverse_plus import parse_opts
from shared.protocol import CONTROLLERS

SENSOR_TYPES = ("analog", "i2c")
REFERENCE_SOURCES = ("serial", "analog", "sequence", "buttons")


class ConfigError(ValueError):
    pass


def _get(d, key, where, kind, default=None, required=True):
    if key not in d:
        if required:
            raise ConfigError("%s: missing key '%s'" % (where, key))
        return default
    v = d[key]
    ok = isinstance(v, kind) and not (kind in (int, (int, float)) and isinstance(v, bool))
    if not ok:
        names = {int: "an integer", str: "a string", dict: "an object", list: "a list", bool: "true or false",
                 (int, float): "a number"}
        raise ConfigError("%s.%s: must be %s, got %r" % (where, key, names.get(kind, str(kind)), v))
    return v


def _num(d, key, where, lo, hi, default=None, required=True):
    v = _get(d, key, where, (int, float), default, required)
    if v is not None and not lo <= v <= hi:
        raise ConfigError("%s.%s: must lie in %s..%s, got %s" % (where, key, lo, hi, v))
    return v


def _pin(d, key, where, board, used, required=True):
    p = _get(d, key, where, int, None, required)
    if p is None:
        return None
    if p not in board.PINS:
        raise ConfigError("%s.%s: pin %d does not exist on %s" % (where, key, p, board.NAME))
    if p in used:
        raise ConfigError("%s.%s: pin %d is already used by %s" % (where, key, p, used[p]))
    used[p] = where + "." + key
    return p


def _sensor(d, where, board, used, adcs):
    kind = _get(d, "type", where, str)
    if kind not in SENSOR_TYPES:
        raise ConfigError("%s.type: must be one of %s, got %r" % (where, "|".join(SENSOR_TYPES), kind))
    out = {"type": kind, "range_pa": int(_num(d, "range_kpa", where, 1, 1000, 103.421, False) * 1000)}
    if kind == "analog":
        adc = _get(d, "adc", where, int)
        if adc not in board.ADC_PINS:
            raise ConfigError("%s.adc: %s has ADC inputs %s, not %d" % (where, board.NAME, sorted(board.ADC_PINS), adc))
        if adc in adcs:
            raise ConfigError("%s.adc: ADC %d is already used by %s" % (where, adc, adcs[adc]))
        adcs[adc] = where
        gpio = board.ADC_PINS[adc]
        if gpio in used:
            raise ConfigError("%s.adc: ADC %d's pin %d is already used by %s" % (where, adc, gpio, used[gpio]))
        used[gpio] = where + ".adc"
        out["adc"] = adc
        out["divider"] = _num(d, "divider", where, 0.5, 1.0, 1.0, False)
    else:
        bus = _get(d, "bus", where, int, 0, False)
        if bus not in board.I2C_BUSES:
            raise ConfigError("%s.bus: %s has I2C buses %s, not %d" % (where, board.NAME, sorted(board.I2C_BUSES), bus))
        out["bus"] = bus
        out["address"] = _get(d, "address", where, int, 0x28, False)
        for gpio in board.I2C_BUSES[bus]:
            owner = used.get(gpio)
            if owner is not None and not owner.startswith("i2c%d" % bus):
                raise ConfigError("%s.bus: I2C %d's pin %d is already used by %s" % (where, bus, gpio, owner))
            used[gpio] = "i2c%d" % bus
    return out


def _reference(d, where, board, used, adcs):
    src = _get(d, "source", where, str, "serial", False)
    if src not in REFERENCE_SOURCES:
        raise ConfigError("%s.source: must be one of %s, got %r" % (where, "|".join(REFERENCE_SOURCES), src))
    out = {"source": src}
    if src == "serial":
        out["initial_pa"] = int(_num(d, "initial_kpa", where, -5, 200, 0, False) * 1000)
    elif src == "analog":
        adc = _get(d, "adc", where, int)
        if adc not in board.ADC_PINS or adc in adcs:
            raise ConfigError("%s.adc: ADC %d is missing on %s or already used" % (where, adc, board.NAME))
        adcs[adc] = where
        out["adc"] = adc
        out["max_pa"] = int(_num(d, "max_kpa", where, 1, 200) * 1000)
    elif src == "sequence":
        out["file"] = _get(d, "file", where, str)
        out["loop"] = _get(d, "loop", where, bool, False, False)
    else:
        out["grip_pin"] = _pin(d, "grip_pin", where, board, used)
        out["release_pin"] = _pin(d, "release_pin", where, board, used)
        out["grip_pa"] = int(_num(d, "grip_kpa", where, 0, 200) * 1000)
        out["release_pa"] = int(_num(d, "release_kpa", where, 0, 200, 0, False) * 1000)
    return out


def check(doc, boards):
    # doc: the parsed JSON; boards: {name: profile module}.  Returns a normalised dict.
    if not isinstance(doc, dict):
        raise ConfigError("config: must be a JSON object")
    name = _get(doc, "board", "config", str)
    if name not in boards:
        raise ConfigError("config.board: unknown board %r (choose %s)" % (name, "|".join(sorted(boards))))
    board = boards[name]
    limits = _get(doc, "limits", "config", dict)
    cfg = {
        "board": name,
        "max_pa": int(_num(limits, "max_kpa", "limits", 1, 200) * 1000),
        "min_pa": int(_num(limits, "min_kpa", "limits", -50, 50, -5, False) * 1000),
        "max_on_us": int(_num(limits, "max_on_ms", "limits", 1, 60000) * 1000),
        "supply_min_pa": int(_num(limits, "supply_min_kpa", "limits", 0, 200, 20, False) * 1000),
    }
    bands = _get(doc, "hysteresis_kpa", "config", list, [14.42, 6.56], False)
    if len(bands) != 2 or not all(isinstance(b, (int, float)) and b > 0 for b in bands):
        raise ConfigError("config.hysteresis_kpa: must be [inflation, deflation] in kPa, both > 0")
    cfg["band_infl_pa"], cfg["band_defl_pa"] = int(bands[0] * 1000), int(bands[1] * 1000)
    used, adcs = {}, {}
    chans = _get(doc, "channels", "config", list)
    if not chans:
        raise ConfigError("config.channels: needs at least one channel")
    out = []
    for k, ch in enumerate(chans):
        where = "channels[%d]" % k
        if not isinstance(ch, dict):
            raise ConfigError("%s: must be an object" % where)
        c = {
            "charge_pin": _pin(ch, "charge_pin", where, board, used),
            "discharge_pin": _pin(ch, "discharge_pin", where, board, used),
            "sensor": _sensor(_get(ch, "sensor", where, dict), where + ".sensor", board, used, adcs),
            "lut": _get(ch, "lut", where, str, "lut%d.bin" % k, False),
            "controller": _get(ch, "controller", where, str, "inverse", False),
        }
        if c["controller"] not in CONTROLLERS:
            raise ConfigError("%s.controller: must be one of %s" % (where, "|".join(CONTROLLERS)))
        try:
            c["plus_opts"] = parse_opts(_get(ch, "plus_opts", where, str, "default", False))
        except ValueError as e:
            raise ConfigError("%s.plus_opts: %s" % (where, e))
        c["reference"] = _reference(_get(ch, "reference", where, dict, {}, False), where + ".reference", board,
                                    used, adcs)
        out.append(c)
    cfg["channels"] = out
    sup = _get(doc, "supply_sensor", "config", dict, None, False)
    cfg["supply_sensor"] = _sensor(sup, "supply_sensor", board, used, adcs) if sup else None
    cfg["pump_pin"] = _pin(doc, "pump_pin", "config", board, used, False)
    cfg["tick_us"] = int(_num(doc, "tick_us", "config", 200, 10000, 1000, False))
    cfg["watchdog_ms"] = int(_num(doc, "watchdog_ms", "config", 0, 8000, 1000, False))
    return cfg


def load(text, boards):
    try:
        doc = json.loads(text)
    except ValueError as e:
        raise ConfigError("config: not valid JSON (%s)" % e)
    return check(doc, boards)
