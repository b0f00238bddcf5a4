"""Plant plug-ins: ``--orifice D`` or ``--plant path/file.py:Class | pkg.module:Class``.

A plant needs only ``reset(p0_kpa)`` and ``step(dt_s, charge, discharge) -> sensed kPa``; it may
expose ``true_kpa`` and ``sensed_supply_kpa``.  Every tool that takes a plant adds these options
with ``add_plant_options`` and builds it with ``plant_from_args``, so a bad spec or bad arguments
give the same one-line error and exit status 2 everywhere.
"""

import importlib
import importlib.util
import json
import sys
from pathlib import Path

from sim.params import ParamError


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


def make_plant(orifice_mm=None, plant_spec=None, plant_args=None):
    """Build the built-in plant for an orifice, or a plug-in; errors are PlantSpecError."""
    args = parse_plant_args(plant_args) if isinstance(plant_args, (str, type(None))) else dict(plant_args)
    try:
        if plant_spec:
            cls = load_plant_class(plant_spec)
            try:
                return cls(**args)
            except TypeError as e:
                raise PlantSpecError(f"--plant-args for {plant_spec}: {e}") from None
        from sim.plant import Plant

        args.setdefault("orifice_mm", 0.9 if orifice_mm is None else orifice_mm)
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
    group.add_argument("--plant", metavar="SPEC", help="plug-in plant, path/file.py:Class or pkg.module:Class")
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
