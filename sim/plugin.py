"""Naming a plant, one way everywhere: ``--orifice D`` or ``--plant NAME``.

NAME is a built-in plant, ``paper-D`` (the default plant for orifice D; ``--orifice D`` is its
short form) or ``slow-wall-D`` (the first plant, whose wall relaxes for about 3 s); a zoo member,
``zoo:N`` (``sim.plant_zoo``); or a plug-in, ``path/file.py:Class`` or ``pkg.module:Class``.
``--plant-args JSON`` overrides keys (of a built-in plant or zoo member) or gives the plug-in's
keyword arguments.

A plug-in needs only ``reset(p0_kpa)`` and ``step(dt_s, charge, discharge) -> sensed kPa``; it
may expose ``true_kpa`` and ``sensed_supply_kpa``.  Every tool that takes a plant adds these
options with ``add_plant_options`` and builds it with ``plant_from_args``, so a bad name or bad
arguments give the same one-line error and exit status 2 everywhere.
"""

import importlib
import importlib.util
import json
import re
import sys
from pathlib import Path

from sim.params import ParamError

FAMILIES = ("paper", "slow-wall")  # built-in plants with a TOML file per orifice in sim/plants/
_BUILTIN = re.compile(r"^(paper|slow-wall)-(\d+(?:\.\d+)?)$")
_ZOO = re.compile(r"^zoo:(\d+)$")


class PlantSpecError(ValueError):
    """A plant that cannot be built; str() is the one-line message for the user."""


def load_plant_class(spec):
    """Import ``path/file.py:Class`` or ``pkg.module:Class`` and check its interface."""
    where, sep, name = spec.rpartition(":")
    if not sep or not where or not name:
        raise PlantSpecError(f"--plant {spec!r}: expected path/file.py:Class or pkg.module:Class")
    try:
        if where.endswith(".py"):
            path = Path(where)
            if not path.is_file():
                raise PlantSpecError(f"--plant {spec!r}: no such file {where}")
            mod_spec = importlib.util.spec_from_file_location(f"_plant_{path.stem}", path)
            module = importlib.util.module_from_spec(mod_spec)
            mod_spec.loader.exec_module(module)
        else:
            module = importlib.import_module(where)
    except PlantSpecError:
        raise
    except Exception as e:  # the user's module may fail in any way; report it in one line
        raise PlantSpecError(f"--plant {spec!r}: cannot import {where} ({type(e).__name__}: {e})") from None
    cls = getattr(module, name, None)
    if cls is None:
        raise PlantSpecError(f"--plant {spec!r}: {where} has no attribute {name!r}")
    missing = [m for m in ("reset", "step") if not callable(getattr(cls, m, None))]
    if missing:
        raise PlantSpecError(f"--plant {spec!r}: {name} lacks {' and '.join(missing)}()")
    return cls


def parse_plant_args(text):
    """The ``--plant-args`` JSON object, as a dict."""
    if not text:
        return {}
    try:
        args = json.loads(text)
    except json.JSONDecodeError as e:
        raise PlantSpecError(f"--plant-args: unparsable JSON ({e.msg} at char {e.pos})") from None
    if not isinstance(args, dict):
        raise PlantSpecError("--plant-args: expected a JSON object like '{\"supply_kpa\": 70}'")
    return args


def builtin_names():
    """Every built-in plant name, as ``--plant`` takes it."""
    from sim.plant import available_orifices

    return [f"{fam}-{o}" for fam in FAMILIES for o in available_orifices(fam)]


def canonical(orifice_mm, plant_spec):
    """(orifice, spec) with ``paper-D`` folded into its short form, ``--orifice D``."""
    m = _BUILTIN.match(plant_spec or "")
    if m and m.group(1) == "paper":
        return float(m.group(2)), None
    return (0.9 if orifice_mm is None else orifice_mm), (plant_spec or None)


def plant_name(orifice_mm, plant_spec):
    """The plant's name as ``--plant`` takes it: ``paper-0.9``, ``slow-wall-0.6``, ``zoo:3``, a spec."""
    orifice_mm, plant_spec = canonical(orifice_mm, plant_spec)
    return plant_spec or f"paper-{orifice_mm:g}"


def family(plant_spec):
    """``"paper"``, ``"slow-wall"``, ``"zoo"`` or ``"plugin"``."""
    if not plant_spec:
        return "paper"
    m = _BUILTIN.match(plant_spec)
    if m:
        return m.group(1)
    return "zoo" if _ZOO.match(plant_spec) else "plugin"


def paper_orifice(orifice_mm, plant_spec):
    """The paper's orifice D for ``paper-D`` and ``slow-wall-D`` (both stand for the paper's rig, so
    its Table I bands and valve maxima apply), else None."""
    orifice_mm, plant_spec = canonical(orifice_mm, plant_spec)
    if not plant_spec:
        return orifice_mm
    m = _BUILTIN.match(plant_spec)
    return float(m.group(2)) if m else None


def nominal_orifice(orifice_mm, plant_spec):
    """The orifice in mm where the name tells it (built-in plants and zoo members), else None."""
    d = paper_orifice(orifice_mm, plant_spec)
    m = _ZOO.match(plant_spec or "")
    if d is None and m:
        from sim.plant_zoo import member_params

        d = member_params(int(m.group(1)))[0]["orifice_mm"]
    return d


def _unknown(plant_spec):
    return PlantSpecError(f"--plant {plant_spec!r}: unknown plant; built-in names are "
                          f"{', '.join(builtin_names())}, zoo:N, or a plug-in path/file.py:Class")


def make_plant(orifice_mm=None, plant_spec=None, plant_args=None):
    """Build the plant a name gives (see the module's doc); errors are PlantSpecError."""
    args = parse_plant_args(plant_args) if isinstance(plant_args, (str, type(None))) else dict(plant_args)
    if plant_spec and (_BUILTIN.match(plant_spec) and plant_spec not in builtin_names()
                       or plant_spec.startswith("zoo:") and not _ZOO.match(plant_spec)):
        raise _unknown(plant_spec)
    orifice_mm, plant_spec = canonical(orifice_mm, plant_spec)
    kind = family(plant_spec)
    try:
        if kind == "slow-wall":
            from sim.plant import Plant, plant_file

            return Plant(file=plant_file(_BUILTIN.match(plant_spec).group(2), kind), **args)
        if kind == "zoo":
            from sim.plant_zoo import member

            return member(int(_ZOO.match(plant_spec).group(1)), **args)
        if kind == "plugin":
            if ":" not in plant_spec:
                raise _unknown(plant_spec)
            cls = load_plant_class(plant_spec)
            try:
                return cls(**args)
            except TypeError as e:
                raise PlantSpecError(f"--plant-args for {plant_spec}: {e}") from None
        from sim.plant import Plant

        if "file" not in args:  # a file of the user's own names its orifice itself
            args.setdefault("orifice_mm", orifice_mm)
        return Plant(**args)
    except ParamError as e:
        raise PlantSpecError(str(e)) from None
    except ValueError as e:
        if isinstance(e, PlantSpecError):
            raise
        raise PlantSpecError(str(e)) from None


def add_plant_options(parser, default_orifice=0.9):
    group = parser.add_mutually_exclusive_group()
    group.add_argument("--orifice", type=float, default=default_orifice,
                       help=f"built-in plant: orifice diameter in mm (default {default_orifice})")
    group.add_argument("--plant", metavar="NAME", help="paper-D (the default plant; --orifice D for short), "
                       "slow-wall-D, zoo:N (a zoo member), or a plug-in path/file.py:Class | pkg.module:Class")
    parser.add_argument("--plant-args", metavar="JSON", default="",
                        help="keyword arguments for the plant, e.g. '{\"supply_kpa\": 70}'")


def plant_from_args(args):
    """Build the plant named by parsed options, or exit 2 with a one-line error."""
    try:
        return make_plant(args.orifice, args.plant, args.plant_args)
    except PlantSpecError as e:
        die(str(e))


def die(message, status=2):
    """The command-line failure: one line on stderr, no traceback, a non-zero exit."""
    print(f"error: {message}", file=sys.stderr)
    raise SystemExit(status)
