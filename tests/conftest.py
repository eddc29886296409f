import pytest


@pytest.fixture(scope="session")
def mi():
    """Mitsuba with an automatically chosen variant, or a skip naming what is missing."""
    from stereohead.render.mitsuba_env import MitsubaUnavailableError, load_mitsuba

    try:
        return load_mitsuba()
    except MitsubaUnavailableError as exc:  # pragma: no cover - depends on the machine
        pytest.skip(str(exc))


@pytest.fixture(scope="session", autouse=True)
def _head_cache_in_tmp(tmp_path_factory):
    """Built heads (and anything else cached) go to a folder of this test session, never to the user's cache."""
    import os

    from stereohead.cache import CACHE_ENV
    from stereohead.heads.cache import OLD_CACHE_ENV

    before = {name: os.environ.pop(name, None) for name in (CACHE_ENV, OLD_CACHE_ENV)}
    os.environ[CACHE_ENV] = str(tmp_path_factory.mktemp("cache"))
    yield
    for name, value in before.items():
        if value is None:
            os.environ.pop(name, None)
        else:
            os.environ[name] = value


@pytest.fixture(scope="session")
def render_small(mi):
    """``render_small(out, **settings)``: render a tiny dataset (160x120, 4 spp, small heads) into ``out``."""
    from stereohead.render.config import load_config
    from stereohead.render.runner import render_dataset

    def render(out, **settings):
        defaults = {"resolution": "160x120", "spp": 4, "head_detail": "test", "sampler": "sequence"}
        render_dataset(load_config(None, **{**defaults, **settings}, out=str(out)), progress=False)
        return out

    return render


@pytest.fixture(scope="session")
def model_dir(tmp_path_factory):
    """A small perceptron trained on synthetic patterns of identities 0-7 (behaviour, not accuracy); not validated."""
    from stereohead.train.config import TrainConfig
    from stereohead.train.core import train_pose_model
    from stereohead.train.io import save_model
    from stereohead.train.synthetic import synthetic_patterns

    d = synthetic_patterns(400, kind="depth+gray", n_identities=8)
    model = train_pose_model(d["patterns"], d["pose"], d["identity"],
                             TrainConfig(inputs="depth+gray", hidden=8, epochs=2, val_identities=0.25))
    return save_model(model, tmp_path_factory.mktemp("model") / "m")
