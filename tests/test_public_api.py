"""Every name in ``riders.__all__`` and ``bikegym.__all__`` is the kind of object the docs promise.

Each check runs in a fresh interpreter (a subprocess), because the bug it guards against depended
on import order: ``riders``' lazy loader returned a submodule whose name matched, and importing a
submodule rebinds the package attribute of that name.
"""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from tests.helpers import ROOT

# the kind each public name is documented as (README's package table, docs/riders.md)
RIDERS = {
    "Rider": "class",
    "LinearRider": "class",
    "rollout": "function",
    "EvalResult": "class",
    "evaluate_rider": "function",
    "evaluate_episodes": "function",
    "GAIN_NAMES": "tuple",
    "rider_state_space": "function",
    "neuromuscular_state_space": "function",
    "closed_loop": "function",
    "closed_loop_eigenvalues": "function",
    "IdentifiedRider": "class",
    "ScheduledRider": "class",
    "LQRRider": "class",
    "lqr_gains": "function",
    "inverse_lqr": "function",
    "PPORider": "class",
    "paper": "module",
    "identification": "module",
}
BIKEGYM = {
    "Bicycle": "class",
    "BicycleParameters": "class",
    "canonical_matrices": "function",
    "augmented_state_space": "function",
    "heading_coefficient": "function",
    "zoh": "function",
    "RunLog": "class",
    "MODE_NAMES": "tuple",
    "STATE_NAMES": "tuple",
}

PROBE = r"""
import importlib, inspect, json, pkgutil, sys, types
package, mode = sys.argv[1], sys.argv[2]
pkg = importlib.import_module(package)
if mode == "after-submodules":  # import every submodule first: none may rebind a public name
    for info in pkgutil.iter_modules(pkg.__path__):
        if info.name not in ("__main__",):
            importlib.import_module(f"{package}.{info.name}")
def kind(obj):
    if isinstance(obj, types.ModuleType):
        return "module"
    if inspect.isclass(obj):
        return "class"
    if inspect.isfunction(obj):
        return "function"
    return type(obj).__name__
out = {"__all__": sorted(pkg.__all__)}
for name in pkg.__all__:
    ns = {}
    exec(f"from {package} import {name} as value", ns)  # the README's spelling
    out[name] = kind(ns["value"])
print(json.dumps(out))
"""


def _probe(package: str, mode: str) -> dict:
    done = subprocess.run(
        [sys.executable, "-c", PROBE, package, mode], cwd=ROOT, capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout)


@pytest.mark.parametrize("mode", ["fresh", "after-submodules"])
@pytest.mark.parametrize("package, expected", [("riders", RIDERS), ("bikegym", BIKEGYM)])
def test_every_public_name_is_the_documented_kind(package, expected, mode):
    found = _probe(package, mode)
    assert found.pop("__all__") == sorted(expected)
    assert found == expected


def test_closed_loop_from_riders_is_callable_as_the_readme_shows():
    code = (
        "from riders import closed_loop, paper\n"
        "import riders.loop\n"
        "from bikegym import Bicycle\n"
        "sys = closed_loop(Bicycle.schwab2013(), 4.25, paper.table3_gains(252))\n"
        "print(type(sys).__name__, sys.ninputs, sys.noutputs)\n"
    )
    done = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ["StateSpace", "2", "3"]
