"""The plain file helpers of dataset and model folders."""

import hashlib
import os

import pytest

from stereohead.data import files, storage
from stereohead.data.errors import DatasetLockedError


def test_atomic_write_replaces_the_file_and_leaves_no_temporary(tmp_path):
    target = tmp_path / "doc.json"
    target.write_bytes(b"old")
    files.atomic_write(target, b"new contents", prefix=".doc.json.")
    assert target.read_bytes() == b"new contents"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["doc.json"]
    assert oct(target.stat().st_mode & 0o777) == oct(0o644)


def test_a_failed_write_keeps_the_old_file(tmp_path):
    target = tmp_path / "doc.json"
    target.write_bytes(b"old")
    with pytest.raises(TypeError):
        files.atomic_write(target, "not bytes", prefix=".doc.json.")  # type: ignore[arg-type]
    assert target.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["doc.json"]


def test_sha256_file_is_the_checksum_of_the_bytes(tmp_path):
    data = os.urandom(3 << 20)  # over the block size: several blocks
    (tmp_path / "blob").write_bytes(data)
    assert files.sha256_file(tmp_path / "blob") == hashlib.sha256(data).hexdigest()


def test_temporary_names_are_those_atomic_write_makes():
    assert files.is_temp_artefact(".manifest.json.abc123.tmp")
    assert not files.is_temp_artefact("manifest.json")
    assert not files.is_temp_artefact("shard.tmp")


@pytest.mark.skipif(os.name != "posix", reason="advisory locks are POSIX only")
def test_a_locked_folder_cannot_be_locked_again_until_released(tmp_path):
    fd = files.lock_folder(tmp_path)
    try:
        with pytest.raises(DatasetLockedError, match="another writer"):
            files.lock_folder(tmp_path)
    finally:
        os.close(fd)
    os.close(files.lock_folder(tmp_path))


def test_storage_still_offers_the_same_helpers():
    # the helpers storage held before files.py was split from it; later helpers live in files only
    for name in ("MANIFEST_NAME", "fsync_dir", "atomic_write", "sha256_file", "is_temp_artefact", "lock_folder"):
        assert getattr(storage, name) is getattr(files, name)
        assert name in storage.__all__


def test_relative_names_drop_the_folders_the_datasets_share(tmp_path, monkeypatch):
    root = tmp_path / "data"
    assert files.relative_names([root / "train-truth", root / "train-jitter"]) == ["train-truth", "train-jitter"]
    assert files.relative_names([root / "suite" / "a", root / "b"]) == ["suite/a", "b"]
    assert files.relative_names([root / "one"]) == ["one"]
    assert files.relative_names([]) == []
    monkeypatch.chdir(tmp_path)  # a relative path is taken from the current folder
    assert files.relative_names(["data/x", root / "y"]) == ["x", "y"]
    assert not any(os.path.isabs(n) for n in files.relative_names([root / "a", tmp_path / "elsewhere" / "b"]))
