"""Lazy re-exports: a package's public names, imported from their modules on first use.

``import stereohead`` stays light this way: the command line starts without torch,
OpenCV or Mitsuba, and a robot program that uses the estimator never loads the
rendering or training side it does not touch. The top package is the one that
re-exports; a subpackage's ``__init__`` is its docstring (and at most code of its
own, such as the command line's ``main``), and its names are imported from their
modules.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping


def lazy_exports(package: str, exports: Mapping[str, tuple[str, ...]]
                 ) -> tuple[Callable[[str], object], Callable[[], list[str]], list[str]]:
    """``__getattr__``, ``__dir__`` and ``__all__`` for ``package`` from ``{module: names}``.

    Parameters
    ----------
    package : str
        The package's ``__name__``.
    exports : mapping of str to tuple of str
        Absolute module name to the public names it defines.
    """
    module_of = {name: module for module, names in exports.items() for name in names}
    public = list(module_of)

    def __getattr__(name: str) -> object:
        if name not in module_of:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        return getattr(importlib.import_module(module_of[name]), name)

    def __dir__() -> list[str]:
        return sorted(set(public) | set(importlib.import_module(package).__dict__))

    return __getattr__, __dir__, public
