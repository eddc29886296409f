"""The on-disk head cache: keyed by identity, detail and head-model version; it never changes the rendered bytes."""

import hashlib
import re
import warnings
from pathlib import Path

import numpy as np
import pytest

from stereohead.cache import CACHE_ENV
from stereohead.heads.assemble import build_head
from stereohead.heads.cache import OLD_CACHE_ENV, _warn_deprecated, cached_head, head_cache_dir, head_model_version
from stereohead.heads.identity import sample_identity


def _assert_same_head(a, b):
    assert a.identity == b.identity and a.detail == b.detail
    assert list(a.landmarks) == list(b.landmarks)
    for name in a.landmarks:
        np.testing.assert_array_equal(a.landmarks[name], b.landmarks[name])
    for pa, pb in zip(a.parts, b.parts, strict=True):
        for field in ("vertices", "faces", "uv", "albedo", "head_weight", "head_faces"):
            x, y = getattr(pa, field), getattr(pb, field)
            assert x.dtype == y.dtype and x.tobytes() == y.tobytes(), (pa.name, field)
        assert (pa.roughness, pa.specular, pa.flatness) == (pb.roughness, pb.specular, pb.flatness)


def test_cache_is_keyed_and_serves_identical_heads(tmp_path, monkeypatch):
    monkeypatch.setenv(CACHE_ENV, str(tmp_path))
    root = head_cache_dir()
    assert root == tmp_path / "heads" / head_model_version() and len(head_model_version()) == 16
    built = build_head(sample_identity(3), "test")
    cold = cached_head(3, "test")
    entry = root / "test" / "00000003.pkl"
    assert entry.is_file()
    written = entry.stat().st_mtime_ns
    warm = cached_head(3, "test")
    assert entry.stat().st_mtime_ns == written, "a cached head is read, not rebuilt"
    _assert_same_head(built, cold)
    _assert_same_head(built, warm)
    cached_head(4, "test")
    assert sorted(p.name for p in (root / "test").iterdir()) == ["00000003.pkl", "00000004.pkl"]
    entry.write_bytes(b"damaged")  # a damaged entry is rebuilt and rewritten
    _assert_same_head(built, cached_head(3, "test"))
    assert entry.stat().st_size > 1000


def test_cache_can_be_turned_off_and_default_is_the_user_cache(tmp_path, monkeypatch):
    monkeypatch.setenv(CACHE_ENV, "off")
    assert head_cache_dir() is None
    cached_head(5, "test")
    monkeypatch.delenv(CACHE_ENV)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert head_cache_dir() == tmp_path / "xdg" / "stereohead" / "heads" / head_model_version()


def test_the_former_head_cache_variable_still_decides_and_warns_once(tmp_path, monkeypatch):
    monkeypatch.setenv(CACHE_ENV, str(tmp_path / "new"))
    monkeypatch.setenv(OLD_CACHE_ENV, str(tmp_path / "old"))
    _warn_deprecated.cache_clear()
    with pytest.warns(FutureWarning, match=f"{OLD_CACHE_ENV} is deprecated: set {CACHE_ENV}"):
        assert head_cache_dir() == tmp_path / "old" / head_model_version()  # the heads' folder itself, as before
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a second look says nothing more
        monkeypatch.setenv(OLD_CACHE_ENV, "off")
        assert head_cache_dir() is None


def test_the_suite_shares_the_cache_folder_and_needs_one(tmp_path, monkeypatch):
    from stereohead.errors import UserError
    from stereohead.eval.suite import SUITE_VERSION, default_suite_dir

    monkeypatch.setenv(CACHE_ENV, str(tmp_path))
    assert default_suite_dir() == tmp_path / f"validation-suite-v{SUITE_VERSION}"
    assert head_cache_dir().parent.parent == default_suite_dir().parent  # one variable moves both
    monkeypatch.setenv(CACHE_ENV, "off")
    with pytest.raises(UserError, match="give --suite-dir"):
        default_suite_dir()


def _hashes(path: Path) -> dict:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted((path / "shards").glob("*.npz"))}


@pytest.mark.mitsuba
def test_rendered_bytes_do_not_depend_on_the_cache(tmp_path, monkeypatch, mi):
    from stereohead.render.config import load_config
    from stereohead.render.runner import render_dataset

    tiny = dict(n=4, resolution="64x48", spp=4, head_detail="test", shard_size=2, identities=(200, 204))
    monkeypatch.setenv(CACHE_ENV, "off")
    render_dataset(load_config(out=str(tmp_path / "off"), **tiny), progress=False)
    monkeypatch.setenv(CACHE_ENV, str(tmp_path / "cache"))
    render_dataset(load_config(out=str(tmp_path / "cold"), **tiny), progress=False)  # builds and stores
    assert any((tmp_path / "cache").rglob("*.pkl"))
    render_dataset(load_config(out=str(tmp_path / "warm"), **tiny), progress=False)  # reads them back
    assert _hashes(tmp_path / "off") == _hashes(tmp_path / "cold") == _hashes(tmp_path / "warm")


def test_unwritable_cache_warns_once_and_still_builds(tmp_path, monkeypatch):
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    monkeypatch.setenv(CACHE_ENV, str(blocker / "heads"))  # nothing can be made below a regular file
    root = head_cache_dir()
    with pytest.warns(UserWarning, match=rf"head cache {re.escape(str(root))} cannot be written.*renders still work, "
                                         r"but heads are rebuilt each run"):
        _assert_same_head(build_head(sample_identity(3), "test"), cached_head(3, "test"))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        cached_head(4, "test")  # the second write that fails says nothing more
    assert not [w for w in caught if "head cache" in str(w.message)]
