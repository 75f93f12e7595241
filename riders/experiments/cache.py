"""A result cache for cases: JSON files named by a content hash of everything a result depends on.

A case's key is the SHA-256 of a canonical JSON of its inputs (the case, rider, seed, settings:
whatever the caller passes), the project version, and a fingerprint of the code and physics it
runs on (:func:`code_fingerprint`: the source of every project module the case's function can
reach, found by :mod:`.closure`, and the canonical matrices of the paper's bicycle). Change any of them and the case is computed again;
change nothing and it is read back. Entries are JSON (numbers written with ``repr``, so floats
come back bit for bit; arrays and complex numbers tagged, see :func:`encode`), never pickle, and
are written atomically (:mod:`bikegym.files`). An entry that cannot be read (truncated, edited,
from another key) is recomputed with a warning.

Layout: ``DIR/<namespace>/<key[:2]>/<key>.json``. The folder is safe to delete at any time.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import warnings
from collections.abc import Iterable, Mapping
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from bikegym.files import write_text_atomic

from .closure import closure_digest

__all__ = [
    "CacheError",
    "CacheWarning",
    "ResultCache",
    "code_fingerprint",
    "encode",
    "decode",
    "canonical_json",
    "default_cache_dir",
    "file_digest",
]

FORMAT = 1


class CacheError(ValueError):
    """A cache folder that cannot be created or written."""


class CacheWarning(UserWarning):
    """A cache entry that could not be read (it is recomputed)."""


def default_cache_dir() -> Path:
    """``$BIKEGYM_CACHE`` if set, else ``$XDG_CACHE_HOME/bikegym`` (``~/.cache/bikegym``)."""
    env = os.environ.get("BIKEGYM_CACHE")
    if env:
        return Path(env).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "bikegym"


# ------------------------------------------------------------------------------------ encoding
def encode(obj: Any) -> Any:
    """``obj`` as plain JSON: dicts (string keys), lists, str, bool, None, finite or tagged floats.

    NumPy arrays become ``{"__ndarray__": dtype, "shape", "data"}`` (complex data as
    ``[re, im]`` pairs), complex numbers ``{"__complex__": [re, im]}``, NaN/inf
    ``{"__float__": "nan"}``; NumPy scalars become Python ones; tuples become lists.
    """
    if isinstance(obj, bool) or obj is None or isinstance(obj, str):
        return obj
    if isinstance(obj, int | np.integer):
        return int(obj)
    if isinstance(obj, float | np.floating):
        x = float(obj)
        return x if math.isfinite(x) else {"__float__": repr(x)}
    if isinstance(obj, complex | np.complexfloating):
        return {"__complex__": [encode(obj.real), encode(obj.imag)]}
    if isinstance(obj, np.bool_):
        return bool(obj)
    if isinstance(obj, np.ndarray):
        if obj.dtype.kind not in "biufc":
            raise TypeError(f"cannot cache an array of dtype {obj.dtype}")
        flat = obj.ravel().tolist()
        if obj.dtype.kind == "c":
            flat = [[encode(z.real), encode(z.imag)] for z in flat]
        else:
            flat = [encode(x) for x in flat]
        return {"__ndarray__": obj.dtype.str, "shape": list(obj.shape), "data": flat}
    if isinstance(obj, Mapping):
        out = {}
        for k, v in obj.items():
            if not isinstance(k, str):
                raise TypeError(f"cache keys of mappings must be strings, got {k!r}")
            out[k] = encode(v)
        return out
    if isinstance(obj, list | tuple):
        return [encode(v) for v in obj]
    raise TypeError(f"cannot cache a {type(obj).__name__} (results must be JSON-like or NumPy arrays)")


def decode(obj: Any) -> Any:
    """The inverse of :func:`encode` (tuples come back as lists)."""
    if isinstance(obj, list):
        return [decode(v) for v in obj]
    if not isinstance(obj, dict):
        return obj
    if "__float__" in obj and len(obj) == 1:
        return float(obj["__float__"])
    if "__complex__" in obj and len(obj) == 1:
        re, im = obj["__complex__"]
        return complex(decode(re), decode(im))
    if "__ndarray__" in obj:
        dtype = np.dtype(obj["__ndarray__"])
        data = obj["data"]
        if dtype.kind == "c":
            data = [complex(decode(re), decode(im)) for re, im in data]
        else:
            data = [decode(x) for x in data]
        return np.array(data, dtype=dtype).reshape(obj["shape"])
    return {k: decode(v) for k, v in obj.items()}


def canonical_json(obj: Any) -> str:
    """Sorted-key, compact JSON of :func:`encode` (obj): the text a key is hashed from."""
    return json.dumps(encode(obj), sort_keys=True, separators=(",", ":"), allow_nan=False)


def roundtrip(obj: Any) -> Any:
    """``decode(encode(obj))`` through JSON text: what a cached copy of ``obj`` reads back as."""
    return decode(json.loads(json.dumps(encode(obj), allow_nan=False)))


# --------------------------------------------------------------------------------- fingerprints
def file_digest(path: str | os.PathLike) -> str:
    """SHA-256 of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


@lru_cache(maxsize=1)
def _physics() -> bytes:
    import bikegym
    from bikegym import Bicycle

    h = hashlib.sha256()
    h.update(f"bikegym {bikegym.__version__}\n".encode())
    bike = Bicycle.schwab2013()  # the physics every case rides on, as numbers
    for m in (bike.M, bike.C1, bike.K0, bike.K2):
        h.update(np.ascontiguousarray(np.asarray(m, dtype=np.float64)).tobytes())
    return h.digest()


def code_fingerprint(modules: Iterable[str] = (), roots: Iterable[str] = ()) -> str:
    """SHA-256 of the project version, the source (and package data) of every project module
    that ``roots`` and ``modules`` reach (:func:`.closure.closure_digest`: a case function's
    module, as :func:`riders.experiments.run_cases` passes it, and extra modules or packages,
    which must exist), and the matrices of :meth:`bikegym.Bicycle.schwab2013`. Computed once
    per process for each set of modules (then only checked against the files' sizes and times)."""
    h = hashlib.sha256(_physics())
    h.update(closure_digest(roots, modules).encode())
    return h.hexdigest()


# ------------------------------------------------------------------------------------------ cache
class ResultCache:
    """Cached results under ``root/namespace``; :meth:`key` names an entry, :meth:`get` / :meth:`put`.

    The folder is created, and checked writable, at once (:class:`CacheError` naming it
    otherwise). ``hits`` / ``misses`` / ``corrupt`` count the lookups of this object.
    """

    def __init__(self, root: str | os.PathLike, namespace: str = "cases") -> None:
        self.root = Path(root).expanduser()
        self.namespace = namespace
        self.dir = self.root / namespace
        try:
            if self.root.exists() and not self.root.is_dir():
                raise CacheError(f"cache folder {str(self.root)!r} is a file, not a folder")
            self.dir.mkdir(parents=True, exist_ok=True)
            probe = self.dir / f".probe-{os.getpid()}"
            probe.write_bytes(b"")
            probe.unlink()
        except CacheError:
            raise
        except OSError as exc:
            raise CacheError(
                f"cache folder {str(self.root)!r} is not writable ({exc.strerror or exc}); give a "
                "writable --cache DIR, or --no-cache"
            ) from None
        self.hits = 0
        self.misses = 0
        self.corrupt = 0

    @staticmethod
    def key(inputs: Any, modules: Iterable[str] = (), roots: Iterable[str] = ()) -> str:
        """The content hash of ``inputs`` (JSON-like) and :func:`code_fingerprint` (modules, roots)."""
        return ResultCache.key_of_code(inputs, code_fingerprint(modules, roots))

    @staticmethod
    def key_of_code(inputs: Any, code: str) -> str:
        """The content hash of ``inputs`` and a :func:`code_fingerprint` computed before."""
        text = canonical_json({"format": FORMAT, "inputs": inputs, "code": code})
        return hashlib.sha256(text.encode()).hexdigest()

    def path(self, key: str) -> Path:
        """Where the entry of ``key`` lives."""
        return self.dir / key[:2] / f"{key}.json"

    def get(self, key: str) -> tuple[bool, Any]:
        """``(True, result)`` if ``key`` is cached and readable, else ``(False, None)``."""
        path = self.path(key)
        try:
            text = path.read_text(encoding="utf-8")
        except FileNotFoundError:
            self.misses += 1
            return False, None
        except OSError as exc:
            return self._bad(path, f"cannot be read ({exc})")
        try:
            entry = json.loads(text)
            if not (isinstance(entry, dict) and entry.get("key") == key and "result" in entry):
                return self._bad(path, "is not an entry of this key")
            result = decode(entry["result"])
        except (ValueError, TypeError, KeyError) as exc:
            return self._bad(path, f"is corrupt ({type(exc).__name__}: {exc})")
        self.hits += 1
        return True, result

    def _bad(self, path: Path, why: str) -> tuple[bool, None]:
        self.corrupt += 1
        self.misses += 1
        warnings.warn(f"cache entry {path} {why}: computing it again", CacheWarning, stacklevel=3)
        return False, None

    def put(self, key: str, result: Any, inputs: Any = None) -> None:
        """Store ``result`` (JSON-like or arrays) under ``key``, atomically."""
        entry = {"key": key, "format": FORMAT, "result": encode(result)}
        if inputs is not None:
            entry["inputs"] = encode(inputs)
        path = self.path(key)
        path.parent.mkdir(parents=True, exist_ok=True)
        write_text_atomic(path, json.dumps(entry, allow_nan=False))

    def stats(self) -> str:
        """``"H cached, M computed"`` (plus corrupt entries)."""
        extra = (
            f", {self.corrupt} corrupt entr{'y' if self.corrupt == 1 else 'ies'} recomputed"
            if self.corrupt
            else ""
        )
        return f"{self.hits} cached, {self.misses} computed{extra}"
