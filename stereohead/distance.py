"""The camera-to-head distance band a user gives (``--distance LO:HI``), one rule for every command.

``stereohead render --distance`` (the ``distance`` render setting) and
``stereohead estimate --distance`` both read their band with :func:`check_distance`,
so a band one command takes the other takes too, and a bad one gets the same message.
This module is on the robot side and imports nothing, so the estimator's command
checks its band without loading the renderer's scene code.
"""

from __future__ import annotations

import math

from stereohead.errors import UserError

__all__ = ["DISTANCE_LIMITS", "check_distance"]

#: Bounds of a distance band a user may ask for, m.
DISTANCE_LIMITS = (0.3, 20.0)


def check_distance(band) -> tuple[float, float]:
    """A camera-to-head distance band as ``(lo, hi)`` floats in metres.

    Parameters
    ----------
    band : str or pair of numbers
        ``"LO:HI"`` as typed on a command line (``"0.5:0.7"``), or ``(lo, hi)`` as a
        config file or a dataset's manifest holds it.

    Returns
    -------
    tuple of float
        ``(lo, hi)`` with ``DISTANCE_LIMITS[0] <= lo < hi <= DISTANCE_LIMITS[1]``.

    Raises
    ------
    ValueError
        One line, the same for every way the band can be wrong (not two numbers, not
        increasing, outside the limits): it shows the band as given and the rule.
    """
    try:
        lo, hi = (float(p) for p in (band.split(":") if isinstance(band, str) else band))
    except (TypeError, ValueError):
        lo = hi = None
    a, b = DISTANCE_LIMITS
    if lo is None or not (math.isfinite(lo) and math.isfinite(hi) and a <= lo < hi <= b):
        shown = band if isinstance(band, str) or lo is None else f"{lo}:{hi}"
        raise UserError(f"distance band {shown}: need lo:hi in metres with {a} <= lo < hi <= {b}, e.g. 0.5:0.7")
    return lo, hi
