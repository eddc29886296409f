"""The user error: bad input that the person running stereohead must fix, told apart from bugs.

An argument, a setting, a config, rig or calibration file, a dataset or model
folder that cannot be used as given raises :class:`UserError` (or a subclass),
with a message that names the input and the problem. The command line prints
such an error as one line and exits with status 2; any other exception is a
fault of the code and shows its traceback.

:class:`UserError` is a :class:`ValueError`, so code that catches ``ValueError``
around a validator keeps working; :class:`InputNotFoundError` is also a
:class:`FileNotFoundError`, for the same reason. Imports nothing.
"""

from __future__ import annotations

__all__ = ["UserError", "InputNotFoundError"]


class UserError(ValueError):
    """Bad input (an argument, a setting, a file, a folder); the message names it and what is wrong."""


class InputNotFoundError(UserError, FileNotFoundError):
    """A file or folder the user named, or one an install needs, does not exist."""
