"""Test-suite set-up: one BLAS thread per process (see :mod:`bikegym.threads`)."""

from bikegym.threads import single_threaded_blas

single_threaded_blas()


import os  # noqa: E402

import pytest  # noqa: E402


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
