"""Test-suite set-up: one BLAS thread per process (see :mod:`bikegym.threads`)."""

from bikegym.threads import single_threaded_blas

single_threaded_blas()


import os  # noqa: E402
from pathlib import Path  # noqa: E402

import pytest  # noqa: E402

# Subprocesses (commands run by path, fresh interpreters) import the tree under test first, not
# whichever checkout the environment's editable install points at.
ROOT = str(Path(__file__).resolve().parents[1])
os.environ["PYTHONPATH"] = os.pathsep.join([ROOT, *filter(None, [os.environ.get("PYTHONPATH")])])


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


def pytest_collection_modifyitems(config, items):
    """Tests that share a module- or session-scoped fixture of their own module run on one xdist worker.

    ``pytest -n 2`` spreads tests over two processes; a shared fixture (the 15 Table 3 riders
    identified, the quick report, ...) is built in every process that runs one of its tests, so an
    expensive one split across both is built twice. Each such test is put in the xdist group of its
    module (one group a module: such fixtures may build on each other), and ``--dist loadgroup``
    (pyproject.toml) keeps a group in one process; the module's other tests are spread as before.
    """
    for item in items:
        info = getattr(item, "_fixtureinfo", None)
        if info is None:
            continue
        shared = any(
            d.scope in ("module", "session") and d.baseid and d.baseid != "tests"  # not conftest's, plugins'
            for name in item.fixturenames
            for d in info.name2fixturedefs.get(name, ())
        )
        if shared:
            item.add_marker(pytest.mark.xdist_group(item.module.__name__))
