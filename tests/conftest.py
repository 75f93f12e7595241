"""Test-suite set-up: one BLAS thread per process (see :mod:`bikegym.threads`), the shared fixtures,
and the hooks behind the ``rl`` and ``xdist_group`` markers.

The constants the modules share (paths, tiny training budgets) are in ``tests/helpers.py``.

Markers (declared in ``pyproject.toml``):

* ``rl``: the test needs the ``[rl]`` extra (torch and Stable-Baselines3); it is skipped without
  it, by :func:`pytest_collection_modifyitems`, so the test itself does not check for it.
* ``slow``: the test, or a fixture it uses, takes more than about 5 s of one core; ``-m "not slow"``
  is the quick run.
* ``xdist_group``: ``--dist loadgroup`` runs the tests of one group on one worker, so that an
  expensive shared fixture is built once, not once per worker.
"""

from bikegym.threads import single_threaded_blas

single_threaded_blas()


import os  # noqa: E402

import pytest  # noqa: E402

from tests.helpers import HAS_RL, RL_EXTRA, ROOT  # noqa: E402

# Subprocesses (commands run by path, fresh interpreters) import the tree under test first, not
# whichever checkout the environment's editable install points at.
os.environ["PYTHONPATH"] = os.pathsep.join([str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])])


@pytest.fixture(autouse=True, scope="session")
def _result_cache_in_a_temporary_folder(tmp_path_factory):
    """Commands default to a result cache in ~/.cache/bikegym; the suite's goes to a temporary folder."""
    old = os.environ.get("BIKEGYM_CACHE")
    os.environ["BIKEGYM_CACHE"] = str(tmp_path_factory.mktemp("bikegym-cache"))
    yield
    if old is None:
        os.environ.pop("BIKEGYM_CACHE", None)
    else:
        os.environ["BIKEGYM_CACHE"] = old


# ------------------------------------------------------------------ the 15 identified Table 3 riders
@pytest.fixture(scope="session")
def record252():
    """Run 252, seed 0, simulated with the paper-like remnant and identified (``run_case``'s record:
    the one ``validate_runs`` makes of that case and seed). Part of ``table3_records``; about 5 s."""
    from riders.studies.validation import paper_cases, run_case

    return run_case(next(c for c in paper_cases() if c.name == "table3-252"), seed=0)


@pytest.fixture(scope="session")
def table3_records(record252):
    """The 15 Table 3 riders simulated with the paper-like remnant and identified, seed 0: the
    validation records by case name (``"table3-248"``, ...). Run 252 is ``record252``.

    The most expensive fixture of the suite (about 90 s on two processes), built once per worker
    that asks for it: every test that uses it (or ``record252``) carries
    ``@pytest.mark.xdist_group(TABLE3_VALIDATION_GROUP)`` (``tests.helpers``) and ``slow``.
    """
    from riders.studies.validation import paper_cases, validate_runs

    cases = [c for c in paper_cases() if c.kind == "table3" and not c.delay and c.name != "table3-252"]
    report = validate_runs(cases, seeds=(0,), processes=2, progress=False)
    assert not report.errors()
    return {r["case"]: r for r in report.records} | {"table3-252": record252}


# ----------------------------------------------------------------------------------------- hooks
def pytest_collection_modifyitems(config, items):
    """Skip the ``rl`` tests without the ``[rl]`` extra; put the tests that share a module's own
    module- or session-scoped fixture in one xdist group.

    ``pytest -n 2`` spreads tests over two processes; a shared fixture (the Table 3 riders
    identified, the quick report, ...) is built in every process that runs one of its tests, so an
    expensive one split across both is built twice. Each test that uses such a fixture of its own
    module (or of a folder's ``conftest.py`` below ``tests/``) is put in the xdist group of its
    module (one group a module: such fixtures may build on each other), and ``--dist loadgroup``
    (pyproject.toml) keeps a group in one process; the module's other tests are spread as before.
    A test that already names its group (``@pytest.mark.xdist_group``, as the users of the
    fixtures of this file do) keeps it.
    """
    skip_rl = pytest.mark.skip(reason=f"needs the [rl] extra ({', '.join(RL_EXTRA)})")
    for item in items:
        if not HAS_RL and item.get_closest_marker("rl") is not None:
            item.add_marker(skip_rl)
        if item.get_closest_marker("xdist_group") is not None:
            continue
        info = getattr(item, "_fixtureinfo", None)
        if info is None:
            continue
        shared = any(
            d.scope in ("module", "session") and d.baseid and d.baseid != "tests"  # not this file's, plugins'
            for name in item.fixturenames
            for d in info.name2fixturedefs.get(name, ())
        )
        if shared:
            item.add_marker(pytest.mark.xdist_group(item.module.__name__))
