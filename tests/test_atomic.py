"""Atomic writes: all or nothing, and ordinary permissions."""

import os

import pytest

from strandcap.core.errors import FormatError
from strandcap.io.atomic import atomic_path, write_text_atomic


def test_written_files_get_the_umask_permissions_not_mkstemps(tmp_path):
    old = os.umask(0o022)
    try:
        write_text_atomic(tmp_path / "a.json", "{}")
    finally:
        os.umask(old)
    assert (tmp_path / "a.json").stat().st_mode & 0o777 == 0o644
    assert (tmp_path / "a.json").read_text() == "{}"


def test_a_failed_write_leaves_neither_target_nor_temp_file(tmp_path):
    with pytest.raises(RuntimeError), atomic_path(tmp_path / "b.usdc") as tmp:
        tmp.write_text("half")
        raise RuntimeError("killed halfway")
    assert os.listdir(tmp_path) == []


def test_a_missing_folder_is_one_clear_error(tmp_path):
    with pytest.raises(FormatError, match="folder does not exist"):
        write_text_atomic(tmp_path / "nope" / "c.txt", "x")
