"""Pattern datasets built from rendered datasets (the data side: renders in, training inputs out).

:func:`~stereohead.patterns.build.build_patterns` runs the front end over a rendered
dataset; :func:`~stereohead.patterns.preview.pattern_sheet` draws a contact sheet.
The format they write is :mod:`stereohead.data.patterns`.
"""

from stereohead._lazy import lazy_exports

__getattr__, __dir__, __all__ = lazy_exports(__name__, {
    "stereohead.patterns.build": ("build_patterns",),
    "stereohead.patterns.preview": ("pattern_sheet",),
})
