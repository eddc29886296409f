"""The user error and the errors that are one: bad input told apart from faults, old ``except`` clauses kept."""

import pytest

from stereohead.data.errors import CorruptShardError, DatasetLockedError, DatasetMismatchError, NotADatasetError
from stereohead.errors import InputNotFoundError, UserError
from stereohead.model.folder import ModelFormatError
from stereohead.model.validation import NotValidatedError


@pytest.mark.parametrize("cls, old_base", [
    (InputNotFoundError, FileNotFoundError), (NotADatasetError, ValueError), (DatasetMismatchError, ValueError),
    (CorruptShardError, OSError), (DatasetLockedError, RuntimeError), (ModelFormatError, ValueError),
    (NotValidatedError, ValueError),
])
def test_input_errors_are_user_errors_and_keep_their_old_base(cls, old_base):
    assert issubclass(cls, UserError) and issubclass(cls, ValueError) and issubclass(cls, old_base)


def test_the_renderers_absence_is_a_user_error_and_still_a_runtime_error():
    from stereohead.render.mitsuba_env import MitsubaUnavailableError

    assert issubclass(MitsubaUnavailableError, UserError) and issubclass(MitsubaUnavailableError, RuntimeError)


def test_validators_of_user_input_raise_user_errors(tmp_path):
    from stereohead.camera.rigfile import load_rig
    from stereohead.distance import check_distance
    from stereohead.render.config import load_config

    with pytest.raises(UserError, match="distance band"):
        check_distance((2.0, 1.0))
    with pytest.raises(InputNotFoundError, match="rig file .* does not exist"):
        load_rig(tmp_path / "none.json")
    (tmp_path / "bad.toml").write_text('lux = "bright"\n')
    with pytest.raises(UserError, match="lux"):
        load_config(tmp_path / "bad.toml")
