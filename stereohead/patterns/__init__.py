"""Pattern datasets built from rendered datasets (the data side: renders in, training inputs out).

:func:`~stereohead.patterns.build.build_patterns` runs the front end over a rendered
dataset; :func:`~stereohead.patterns.preview.pattern_sheet` draws a contact sheet;
:mod:`~stereohead.patterns.box_errors` holds the detector's measured box errors, which
``crop="jitter"`` patterns of head windows are cut with.
The format they write is :mod:`stereohead.data.patterns`.
"""
