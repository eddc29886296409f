import pytest


@pytest.fixture(scope="session")
def mi():
    """mitsuba with an automatically chosen variant, or a skip naming what is missing."""
    from stereohead.render.mitsuba_env import MitsubaUnavailableError, load_mitsuba

    try:
        return load_mitsuba()
    except MitsubaUnavailableError as exc:  # pragma: no cover - depends on the machine
        pytest.skip(str(exc))
