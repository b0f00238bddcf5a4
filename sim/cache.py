"""Results that cost minutes, kept under results/cache and keyed by all they depend on: their
arguments and the bytes of the code and plant files that made them, so that a changed plan,
inversion, search or plant never reuses an old result."""

import ast
import hashlib
import json
import os
from pathlib import Path

CACHE = Path("results") / "cache"
ROOT = Path(__file__).resolve().parent.parent


def plant_files(spec=None):
    """The files a plant's behaviour comes from: the built-in model and its parameter files (and
    the zoo's draws), or a plug-in's own file when its spec names one (a module spec names none)."""
    from sim.plugin import family

    if family(spec) != "plugin":
        return ["sim/plant.py", "sim/params.py", "sim/plant_zoo.py"] + sorted(
            str(p.relative_to(ROOT)) for p in (ROOT / "sim/plants").glob("*.toml"))
    path = Path(spec.rsplit(":", 1)[0])
    return [str(path.resolve())] if path.suffix == ".py" and path.is_file() else []


def _module_file(name):
    # The repository file of a module name ("shared.lut"), or None (the standard library, numpy).
    path = ROOT.joinpath(*name.split("."))
    for f in (path.with_suffix(".py"), path / "__init__.py"):
        if f.is_file():
            return str(f.relative_to(ROOT))
    return None


def imports(path):
    """The repository files that path imports, at any depth of its code (a function's imports
    count: they run when it does)."""
    found = set()
    for node in ast.walk(ast.parse((ROOT / path).read_text(), path)):
        names = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
            names = [node.module] + [f"{node.module}.{a.name}" for a in node.names]  # a name may be a submodule
        found.update(f for f in map(_module_file, names) if f)
    found.discard(path)
    return found


def reach(root, skip=()):
    """Every repository file root reaches by import, itself included, without entering skip."""
    seen, todo = set(), [root]
    while todo:
        f = todo.pop()
        if f not in seen and f not in skip:
            seen.add(f)
            todo.extend(imports(f))
    return seen


def cached(name, ext, files, args, compute):
    """compute()'s bytes, from results/cache/{name}-{key}.{ext} when an earlier run made them."""
    h = hashlib.sha1(json.dumps(args).encode())
    for f in files:
        h.update((ROOT / f).read_bytes())
    path = CACHE / f"{name}-{h.hexdigest()[:12]}.{ext}"
    if path.exists():
        return path.read_bytes()
    data = compute()
    CACHE.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f"{path.name}.{os.getpid()}.tmp")
    tmp.write_bytes(data)
    tmp.replace(path)  # two workers may make the same result; neither sees half of it
    return data
