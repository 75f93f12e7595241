"""The cache key covers every project module a case's code can reach (riders.experiments.closure)."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import pytest

from riders.experiments import Runner, apply
from riders.experiments.cache import ResultCache, code_fingerprint
from riders.experiments.closure import clear_cache, closure_files, module_closure
from tests.helpers import ROOT

#: The hand-written list the validation's key hashed before the closure (packages: their
#: __init__ and whatever the worker reaches in them), less riders.evaluation: no module the
#: validation runs imports the batch evaluator (the ride-time PPO rider does not, nor the
#: identified, scheduled and LQR riders).
OLD_VALIDATION_MODULES = (
    "bikegym.bicycle", "bikegym.linear", "bikegym.kinematics", "bikegym.logs", "bikegym.envs",
    "riders.base", "riders.controller", "riders.neuromuscular", "riders.loop",
    "riders.identified", "riders.schedule", "riders.lqr", "riders.paper", "riders.ppo",
    "riders.identification",
)  # fmt: skip


@pytest.fixture
def pkg(tmp_path, monkeypatch):
    """A package on sys.path: ``job.run`` imports ``helper`` lazily (relative, in the function)."""
    root = tmp_path / "closurepkg"
    (root / "sub").mkdir(parents=True)
    files = {
        "__init__.py": '"""A test package."""\n',
        "job.py": textwrap.dedent(
            """\
            def run(x):
                from .sub.helper import twice

                return twice(x)
            """
        ),
        "sub/__init__.py": "",
        "sub/helper.py": "def twice(x):\n    return 2 * x\n",
        "unrelated.py": "VALUE = 1\n",
        "table.csv": "a,b\n1,2\n",
    }
    for name, text in files.items():
        (root / name).write_text(text)
    monkeypatch.syspath_prepend(str(tmp_path))
    clear_cache()
    yield root
    clear_cache()
    for name in [m for m in sys.modules if m.startswith("closurepkg")]:
        del sys.modules[name]


def test_lazy_import_is_in_the_closure_and_its_change_changes_the_key(pkg):
    assert module_closure(["closurepkg.job"]) == [
        "closurepkg", "closurepkg.job", "closurepkg.sub", "closurepkg.sub.helper",
    ]  # fmt: skip
    labels = [label for label, _ in closure_files(["closurepkg.job"])]
    assert "closurepkg/table.csv" in labels  # the package's data files are hashed too
    before = ResultCache.key({"x": 1}, roots=["closurepkg.job"])
    assert ResultCache.key({"x": 1}, roots=["closurepkg.job"]) == before  # deterministic
    # an unrelated module of the same package: same key
    (pkg / "unrelated.py").write_text("VALUE = 22222\n")
    assert ResultCache.key({"x": 1}, roots=["closurepkg.job"]) == before
    # the lazily imported helper (no clear_cache: the per-process memo sees the file change)
    (pkg / "sub" / "helper.py").write_text("def twice(x):\n    return x + x  # same numbers, new code\n")
    after = ResultCache.key({"x": 1}, roots=["closurepkg.job"])
    assert after != before
    # the data file read at run time
    (pkg / "table.csv").write_text("a,b\n1,3\n")
    assert ResultCache.key({"x": 1}, roots=["closurepkg.job"]) not in (before, after)


def test_run_cases_keys_on_the_function_module(pkg, tmp_path):
    from closurepkg.job import run

    runner = Runner("local", workers=1, cache=tmp_path / "cache", progress=False)
    assert runner.run(run, [1, 2], inputs=[{"x": 1}, {"x": 2}]) == [2, 4]
    assert runner.computed == 2
    runner.run(run, [1, 2], inputs=[{"x": 1}, {"x": 2}])
    assert (runner.computed, runner.reused) == (2, 2)
    (pkg / "sub" / "helper.py").write_text("def twice(x):\n    return 2 * x  # edited\n")
    runner.run(run, [1, 2], inputs=[{"x": 1}, {"x": 2}])
    assert (runner.computed, runner.reused) == (4, 2)  # the helper changed: computed again


def test_validation_worker_closure_covers_the_old_hand_list():
    closure = set(module_closure(["riders.studies.validation"]))
    for name in ("bikegym.checks", "bikegym.envs.physics", "riders.identification.graybox",
                 "bikegym.nonlinear._generated", "riders.neuromuscular", "bikegym", "riders",
                 "riders.identification", "riders.experiments.closure"):  # fmt: skip
        assert name in closure, name
    assert set(OLD_VALIDATION_MODULES) <= closure
    assert not any(m.startswith("torch") or m.startswith("numpy") for m in closure)  # only ours
    # the hand lists of the report's sections and the comparison: covered by their job's closure
    lqr = set(module_closure(["riders.report.lqr_section"]))
    assert {"riders.lqr", "riders.controller", "riders.loop", "riders.neuromuscular"} <= lqr
    nonlinear = set(module_closure(["riders.report.nonlinear_section"]))
    assert {"riders.studies.mismatch", "bikegym.nonlinear.model", "bikegym.envs.physics"} <= nonlinear
    compare = set(module_closure(["riders.studies.comparison"]))
    # (the old list's riders.rl is not reached: the ride-time PPO rider does not import the training)
    assert {"riders.ppo", "riders.evaluation", "riders.identification.pipeline"} <= compare
    heldout = set(module_closure(["riders.studies.heldout"]))
    assert heldout >= {"riders.ppo", "riders.evaluation", "bikegym.envs.vector"}


def test_a_case_of_the_report_has_the_key_of_the_same_case_in_validate():
    from riders.experiments import code_roots
    from riders.studies.validation import run_case_job

    (roots,) = code_roots(apply, [(run_case_job, None)])
    assert set(roots) == {"riders.experiments", "riders.studies.validation"}
    # riders.experiments is in the validation's closure: the same files, the same code hash
    assert code_fingerprint(roots=roots) == code_fingerprint(roots=["riders.studies.validation"])


def test_explicit_extra_modules_must_exist_and_a_package_means_all_of_it():
    with pytest.raises(ValueError, match="no.such.module"):
        code_fingerprint(["no.such.module"])
    assert "bikegym.envs.pulse_fit" in module_closure([], ["bikegym.envs"])


def test_closure_hash_is_the_same_in_another_process():
    code = (
        "from riders.experiments.cache import code_fingerprint; "
        "print(code_fingerprint(roots=['riders.studies.validation']))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True, timeout=120
    )
    assert out.stdout.strip() == code_fingerprint(roots=["riders.studies.validation"])


def test_a_case_function_in_a_script_is_covered(tmp_path, monkeypatch):
    import types

    script = tmp_path / "myscript.py"
    script.write_text("def job(x):\n    from riders.identification import graybox\n\n    return x\n")
    main = types.ModuleType("__main__")
    main.__file__ = str(script)  # a script run by its path: no __spec__
    monkeypatch.setitem(sys.modules, "__main__", main)
    clear_cache()
    try:
        closure = module_closure(["__main__"])
        assert "__main__" in closure and "riders.identification.graybox" in closure
        before = code_fingerprint(roots=["__main__"])
        script.write_text(script.read_text() + "# edited\n")
        assert code_fingerprint(roots=["__main__"]) != before
    finally:
        clear_cache()
