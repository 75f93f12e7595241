"""bikegym.files: atomic writes leave the usual permissions and nothing half-written."""

import os

import pytest

from bikegym.files import make_temp_dir, write_text_atomic


@pytest.fixture
def umask():
    mask = os.umask(0o022)
    yield 0o022
    os.umask(mask)


def test_temp_dir_and_files_get_the_usual_permissions(tmp_path, umask):
    d = make_temp_dir(tmp_path, prefix=".x.partial-")
    assert d.parent == tmp_path and d.name.startswith(".x.partial-") and not any(d.iterdir())
    assert d.stat().st_mode & 0o777 == 0o755
    write_text_atomic(d / "sub" / "a.txt", "hi")
    assert (d / "sub" / "a.txt").stat().st_mode & 0o777 == 0o644
    assert [p.name for p in (d / "sub").iterdir()] == ["a.txt"]


def test_failed_write_leaves_nothing(tmp_path, umask):
    class Boom(Exception):
        pass

    from bikegym.files import atomic_path

    with pytest.raises(Boom):
        with atomic_path(tmp_path / "a.txt") as tmp:
            tmp.write_text("half")
            raise Boom
    assert list(tmp_path.iterdir()) == []
