"""The project code a case can reach: the static import closure of its function's module.

A cached result is only as good as its key: it must change whenever any code the case runs
changes. Listing modules by hand misses some (a lazily imported helper, a module two imports
away), and a change there would silently reuse wrong results. :func:`module_closure` finds them
instead, without importing or running anything: starting from the given modules (a case
function's ``__module__``), it parses each source file (:mod:`ast`) and follows

- ``import x.y`` and ``from x import y`` (``y`` a submodule or a name in ``x``), absolute and
  relative, at module level and inside functions, ``if`` blocks and ``try`` blocks alike (this
  code base imports optional dependencies lazily); every parent package of a module found (its
  ``__init__`` runs on import: its source is hashed, but its own imports are followed only where
  a module imports the package itself, so that an eager package face, which imports all of its
  package, does not put every module of the package into every case's key);
- string constants that name a module, as lazy tables and registries write them
  (``"riders.lqr"``, Gymnasium's ``"bikegym.envs.treadmill:TreadmillEnv"``) and, in a module
  that calls ``importlib.import_module``, names relative to its package (``"fir"`` in
  ``riders.identification``'s table);

restricted to the project's packages (:data:`PACKAGES`, plus the top-level package of each
root, so that a case in another package, e.g. a test's, is covered too). Third-party code is not
followed: the key records the project version and the physics' numbers, not the versions of
NumPy or SciPy (see :mod:`.cache`).

Data: the non-Python files of every package in the closure that are not in a subpackage (e.g.
``bikegym/data/riderid/run105.csv`` once ``bikegym.data`` is reached, ``riders/ppo/pretrained/*``
for any ``riders`` case) are hashed with the source, Markdown files excepted. Files outside the
packages that a case reads (a rider file given on the command line) belong in its ``inputs``.

An explicitly given package root (``"bikegym.envs"``) stands for all of its modules, as the
hand-written lists of the first cache version meant it. Over-inclusion costs only a recompute;
a dynamic import the rules above cannot see (a module name built at run time from data) would
be missed: give such modules as extra roots (``modules=`` of :func:`riders.experiments.run_cases`).
"""

from __future__ import annotations

import ast
import hashlib
import importlib.util
import sys
from collections.abc import Iterable
from functools import lru_cache
from pathlib import Path

__all__ = ["PACKAGES", "module_closure", "closure_files", "closure_digest", "clear_cache"]

#: The project's top-level packages: the only ones whose imports are followed.
PACKAGES = ("bikegym", "riders")


# ---------------------------------------------------------------------------- finding modules
@lru_cache(maxsize=None)
def _top_locations(top: str) -> tuple[Path, ...] | None:
    """The folders of top-level package ``top`` (a module file's own path for a plain module)."""
    mod = sys.modules.get(top)
    spec = getattr(mod, "__spec__", None) if mod is not None else None
    if spec is None and mod is None:
        try:
            spec = importlib.util.find_spec(top)  # a top-level name: imports nothing
        except (ImportError, ValueError):
            return None
    if spec is None:
        file = getattr(mod, "__file__", None)  # e.g. the __main__ of a script run by its path
        return (Path(file).resolve(),) if file else None
    if spec.submodule_search_locations:
        return tuple(Path(p).resolve() for p in spec.submodule_search_locations)
    if spec.origin and spec.origin not in ("built-in", "frozen"):
        return (Path(spec.origin).resolve(),)
    return None


def _file_of(name: str) -> tuple[Path, bool] | None:
    """``(source file, is_package)`` of module ``name``, found on disk without importing it."""
    top, *rest = name.split(".")
    locations = _top_locations(top)
    if not locations:
        return None
    if not rest:
        if locations[0].suffix == ".py":
            return locations[0], False
        init = locations[0] / "__init__.py"
        return (init, True) if init.is_file() else None
    for loc in locations:
        if loc.suffix == ".py":
            return None
        base = loc.joinpath(*rest)
        if (base / "__init__.py").is_file():
            return base / "__init__.py", True
        if base.with_suffix(".py").is_file():
            return base.with_suffix(".py"), False
    return None


def _resolve_relative(module: str, is_package: bool, level: int, target: str | None) -> str | None:
    package = module if is_package else module.rpartition(".")[0]
    parts = package.split(".") if package else []
    if level - 1 > len(parts) or not parts:
        return None
    base = parts[: len(parts) - (level - 1)]
    return ".".join(base + ([target] if target else []))


def _uses_import_module(tree: ast.AST) -> bool:
    for node in ast.walk(tree):
        if isinstance(node, ast.Call):
            f = node.func
            name = f.attr if isinstance(f, ast.Attribute) else f.id if isinstance(f, ast.Name) else ""
            if name in ("import_module", "__import__"):
                return True
    return False


@lru_cache(maxsize=None)
def _imports(name: str, path: Path, is_package: bool) -> frozenset[str]:
    """Every module name ``name``'s source mentions (imports, and module-like strings)."""
    try:
        tree = ast.parse(path.read_bytes(), filename=str(path))
    except (SyntaxError, ValueError):  # unparsable source: its bytes are still hashed
        return frozenset()
    found: set[str] = set()
    dynamic = _uses_import_module(tree)
    package = name if is_package else name.rpartition(".")[0]
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = _resolve_relative(name, is_package, node.level, node.module) if node.level else node.module
            if base is None:
                continue
            subs = [f"{base}.{a.name}" for a in node.names if a.name != "*"]
            found.update(subs)
            # the package itself only where a name is not a submodule (``from riders import paper``
            # reaches riders.paper alone; ``from riders import rollout`` reaches the face)
            if len(subs) < len(node.names) or any(_file_of(m) is None for m in subs):
                found.add(base)
        elif isinstance(node, ast.Constant) and isinstance(node.value, str):
            text = node.value.split(":", 1)[0].strip()
            # a bare package name ("riders") in a string is prose, not a reference to its face
            if text and len(text) < 200 and all(p.isidentifier() for p in text.split(".")):
                if "." in text:
                    found.add(text)
                if dynamic and package:
                    found.add(f"{package}.{text}")
    return frozenset(found)


def _expand_package(name: str, path: Path) -> list[str]:
    """Every module of package ``name`` (whose ``__init__`` is ``path``)."""
    out = []
    for p in sorted(path.parent.rglob("*.py")):
        if "__pycache__" in p.parts:
            continue
        rel = p.relative_to(path.parent).with_suffix("")
        parts = list(rel.parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out.append(".".join([name, *parts]))
    return out


@lru_cache(maxsize=64)
def _closure(roots: tuple[str, ...], extra: tuple[str, ...]) -> tuple[tuple[str, str, bool], ...]:
    allowed = set(PACKAGES) | {r.split(".")[0] for r in roots}
    seen: dict[str, tuple[Path, bool]] = {}
    followed: set[str] = set()
    # (module, follow its imports?): a package reached only as the parent of a module is hashed
    # (its ``__init__`` runs on import) but what it imports is followed only where a module
    # imports the package itself (``import riders``, ``from riders import rollout``)
    todo: list[tuple[str, bool]] = [(r, True) for r in roots]
    for name in extra:  # explicit extra roots: a package stands for all of its modules
        found = _file_of(name)
        if found is None:
            raise ValueError(f"cannot fingerprint module {name!r}: not found")
        todo += [(m, True) for m in (_expand_package(name, found[0]) if found[1] else [name])]
    while todo:
        name, follow = todo.pop()
        if name.split(".")[0] not in allowed or name in followed or (name in seen and not follow):
            continue
        found = seen.get(name) or _file_of(name)
        if found is None:  # a name in a module, not a submodule (from x import y), or not ours
            continue
        if name not in seen:
            seen[name] = found
            parts = name.split(".")
            todo += [(".".join(parts[:i]), False) for i in range(1, len(parts))]  # parents run first
        if follow:
            followed.add(name)
            todo += [(m, True) for m in sorted(_imports(name, *found))]
    return tuple(sorted((n, str(p), pkg) for n, (p, pkg) in seen.items()))


def module_closure(roots: Iterable[str], extra: Iterable[str] = ()) -> list[str]:
    """The sorted names of the project modules that ``roots`` reach (see the module docstring).

    ``roots``: module names (a root that cannot be found, e.g. a notebook's ``__main__``,
    contributes nothing); ``extra``: more roots, each of which must exist (a package: all of
    its modules). Computed once per process for each set of roots.
    """
    return [n for n, _, _ in _closure(tuple(sorted(set(roots))), tuple(sorted(set(extra))))]


def closure_files(roots: Iterable[str], extra: Iterable[str] = ()) -> list[tuple[str, Path]]:
    """``(label, path)`` of every file the key of ``roots`` hashes: module sources (labelled by
    module name) and package data files (labelled ``module/relative path``), sorted."""
    out: list[tuple[str, Path]] = []
    for name, path, is_package in _closure(tuple(sorted(set(roots))), tuple(sorted(set(extra)))):
        out.append((name, Path(path)))
        if is_package:
            out += [(f"{name}/{rel}", p) for rel, p in _data_files(Path(path).parent)]
    return sorted(out, key=lambda t: t[0])


def _data_files(folder: Path) -> list[tuple[str, Path]]:
    """Non-Python, non-Markdown files under ``folder`` that are not in a subpackage."""
    out = []
    stack = [folder]
    while stack:
        d = stack.pop()
        for p in sorted(d.iterdir()):
            if p.is_dir():
                if (
                    p.name != "__pycache__"
                    and not p.name.startswith(".")
                    and not (p / "__init__.py").exists()
                ):
                    stack.append(p)
            elif p.is_file() and p.suffix not in (".py", ".pyc", ".md") and not p.name.startswith("."):
                out.append((p.relative_to(folder).as_posix(), p))
    return out


def _signature(files: list[tuple[str, Path]]) -> tuple[tuple[int, int], ...] | None:
    try:
        return tuple((st.st_mtime_ns, st.st_size) for st in (p.stat() for _, p in files))
    except OSError:
        return None


_DIGESTS: dict[tuple[tuple[str, ...], tuple[str, ...]], tuple[list[tuple[str, Path]], object, str]] = {}


def closure_digest(roots: Iterable[str], extra: Iterable[str] = ()) -> str:
    """SHA-256 of every file of :func:`closure_files` (names and bytes; not their location on
    disk, so it is the same in every process and checkout).

    Computed once per process for each set of roots; a later call only checks that none of the
    files has changed on disk since (size and modification time: a file edited in a long
    session, e.g. a notebook's, is hashed again, and the closure found again)."""
    memo_key = (tuple(sorted(set(roots))), tuple(sorted(set(extra))))
    memo = _DIGESTS.get(memo_key)
    if memo is not None:
        files, signature, digest = memo
        if _signature(files) == signature:
            return digest
        clear_cache()
    files = closure_files(*memo_key)
    signature = _signature(files)
    h = hashlib.sha256()
    for label, path in files:
        h.update(label.encode() + b"\n")
        h.update(hashlib.sha256(path.read_bytes()).digest())
    digest = h.hexdigest()
    _DIGESTS[memo_key] = (files, signature, digest)
    return digest


def clear_cache() -> None:
    """Forget every closure and digest found in this process (they are found again when asked)."""
    _DIGESTS.clear()
    _closure.cache_clear()
    _imports.cache_clear()
    _top_locations.cache_clear()
