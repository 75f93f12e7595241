"""The architecture (docs/architecture.md) holds: import-linter's contracts in pyproject.toml.

The layers only import downwards, ``bikegym`` never imports ``riders`` and no package has an
import cycle; every package face imports eagerly and every name of every ``__all__`` imports.
"""

import ast
import importlib
import subprocess
import sys

import pytest

from tests.helpers import PYPROJECT, ROOT


def test_import_contracts_are_kept():
    from importlinter.cli import lint_imports

    assert lint_imports(config_filename=str(PYPROJECT), no_cache=True) == 0


def _modules() -> list[str]:
    names = []
    for top in ("bikegym", "riders"):
        for path in sorted((ROOT / top).rglob("*.py")):
            parts = path.relative_to(ROOT).with_suffix("").parts
            names.append(".".join(parts[:-1] if parts[-1] == "__init__" else parts))
    return names


@pytest.mark.parametrize(
    "package", [m for m in _modules() if (ROOT / m.replace(".", "/") / "__init__.py").exists()]
)
def test_package_faces_have_no_lazy_loader(package):
    tree = ast.parse((ROOT / package.replace(".", "/") / "__init__.py").read_text())
    assert not [n.name for n in tree.body if isinstance(n, ast.FunctionDef) and n.name == "__getattr__"]


def test_every_name_in_every_all_imports_in_a_fresh_interpreter():
    # a fresh interpreter, so that no earlier test has imported a module a face forgot
    code = (
        "import importlib, sys\n"
        f"mods = {[m for m in _modules() if not m.rsplit('.', 1)[-1].startswith('_')]!r}\n"
        "missing = []\n"
        "for m in mods:\n"
        "    try:\n"
        "        mod = importlib.import_module(m)\n"
        "    except ImportError as e:  # an optional dependency (torch, SB3, optuna) that is absent\n"
        "        if e.name and e.name.split('.')[0] in ('bikegym', 'riders'):\n"
        "            missing.append(f'{m}: {e}')\n"
        "        continue\n"
        "    for name in getattr(mod, '__all__', ()):\n"
        "        if not hasattr(mod, name):\n"
        "            missing.append(f'{m}.{name}')\n"
        "print('\\n'.join(missing))\n"
        "sys.exit(1 if missing else 0)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stdout + out.stderr


def test_riders_face_is_typed_as_its_classes():
    import riders
    from riders.identified import IdentifiedRider

    assert riders.IdentifiedRider is IdentifiedRider
    assert importlib.import_module("riders").rollout.__module__ == "riders.base"
