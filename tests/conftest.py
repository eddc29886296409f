import pytest


@pytest.fixture(scope="session")
def mi():
    """mitsuba with an automatically chosen variant, or a skip naming what is missing."""
    from stereohead.render.mitsuba_env import MitsubaUnavailableError, load_mitsuba

    try:
        return load_mitsuba()
    except MitsubaUnavailableError as exc:  # pragma: no cover - depends on the machine
        pytest.skip(str(exc))


@pytest.fixture(scope="session", autouse=True)
def _head_cache_in_tmp(tmp_path_factory):
    """Built heads are cached in a folder of this test session, never in the user's cache."""
    import os

    from stereohead.heads.cache import CACHE_ENV

    before = os.environ.get(CACHE_ENV)
    os.environ[CACHE_ENV] = str(tmp_path_factory.mktemp("head-cache"))
    yield
    if before is None:
        os.environ.pop(CACHE_ENV, None)
    else:
        os.environ[CACHE_ENV] = before
