"""Choosing and importing a Mitsuba variant.

Mitsuba is imported only through :func:`load_mitsuba`, so that the rest of the
package (dataset reader, robot-side code) works without it. Dr.Jit's CPU
backend needs a libLLVM newer than 15 (drjit 1.5 emits ``llvm.minimum``, which
LLVM 15's x86 back end cannot select); it reads ``DRJIT_LIBLLVM_PATH`` once, when
mitsuba is first imported, so the library is located before that import.
"""

from __future__ import annotations

import glob
import os
import re
import shutil
import subprocess

from stereohead.errors import UserError

MIN_LLVM_MAJOR = 16
INSTALL_HINT = (
    "install a libLLVM newer than 15, e.g. on Debian/Ubuntu `apt-get install -y libllvm19`, "
    "or set DRJIT_LIBLLVM_PATH to such a libLLVM-*.so"
)
_LLVM_GLOBS = (
    "/usr/lib/x86_64-linux-gnu/libLLVM*.so*",
    "/usr/lib/aarch64-linux-gnu/libLLVM*.so*",
    "/usr/lib/llvm-*/lib/libLLVM*.so*",
    "/usr/lib64/libLLVM*.so*",
    "/usr/local/lib/libLLVM*.so*",
    "/opt/homebrew/opt/llvm/lib/libLLVM.dylib",
)


class MitsubaUnavailableError(UserError, RuntimeError):
    """No usable Mitsuba variant on this machine; the message says what to install (a user error: one line)."""


def _llvm_major(path: str) -> int | None:
    m = re.search(r"libLLVM[-.]?(\d+)", os.path.basename(path))
    return int(m.group(1)) if m else None


def find_libllvm() -> str | None:
    """Path of the newest libLLVM (major >= 16) on this machine, or None."""
    candidates = []
    for pattern in _LLVM_GLOBS:
        for path in glob.glob(pattern):
            major = _llvm_major(path)
            if major is not None and major >= MIN_LLVM_MAJOR and os.path.isfile(path):
                candidates.append((major, len(path), path))
    if not candidates:
        return None
    # Newest major wins; among its files prefer the shortest (unversioned) name.
    best_major = max(c[0] for c in candidates)
    return min((c for c in candidates if c[0] == best_major), key=lambda c: c[1])[2]


def cuda_available() -> bool:
    """Whether an NVIDIA driver answers (checked without importing mitsuba)."""
    if shutil.which("nvidia-smi") is None:
        return False
    try:
        out = subprocess.run(["nvidia-smi", "-L"], capture_output=True, timeout=10, text=True)
    except (OSError, subprocess.TimeoutExpired):
        return False
    return out.returncode == 0 and "GPU" in out.stdout


def choose_variant(requested: str | None = None, spectral: bool = False) -> str:
    """Name of the Mitsuba variant to use: ``requested`` if given, else CUDA where a GPU works, else LLVM.

    Sets ``DRJIT_LIBLLVM_PATH`` for LLVM variants when it is not already set.
    Raises :class:`MitsubaUnavailableError` when no variant can work.
    """
    colour = "spectral" if spectral else "rgb"
    if requested:
        variant = requested
    elif cuda_available():
        variant = f"cuda_ad_{colour}"
    else:
        variant = f"llvm_ad_{colour}"
    if variant.startswith("llvm"):
        configured = os.environ.get("DRJIT_LIBLLVM_PATH")
        if configured:
            if not os.path.isfile(configured):
                raise MitsubaUnavailableError(f"DRJIT_LIBLLVM_PATH={configured} does not exist; {INSTALL_HINT}")
        else:
            path = find_libllvm()
            if path is None:
                raise MitsubaUnavailableError(
                    f"Mitsuba variant {variant} needs a libLLVM >= {MIN_LLVM_MAJOR} and none was found; {INSTALL_HINT}"
                )
            os.environ["DRJIT_LIBLLVM_PATH"] = path
    return variant


def load_mitsuba(variant: str | None = None, spectral: bool = False):
    """Import mitsuba with a working variant set, and return the module.

    Parameters
    ----------
    variant : str, optional
        Force a variant (e.g. ``"scalar_rgb"``, ``"llvm_ad_spectral"``); default: automatic.
    spectral : bool
        Choose a spectral rather than an rgb variant when choosing automatically.
    """
    name = choose_variant(variant, spectral)
    try:
        import mitsuba as mi
    except ImportError as exc:  # pragma: no cover - depends on the installation
        raise MitsubaUnavailableError(f"mitsuba is not installed ({exc}); `pip install mitsuba`") from exc
    if name not in mi.variants():
        raise MitsubaUnavailableError(f"Mitsuba variant {name!r} is not available; choose one of {mi.variants()}")
    try:
        mi.set_variant(name)
    except Exception as exc:  # drjit raises plain RuntimeError/ImportError for a backend it cannot start
        raise MitsubaUnavailableError(f"cannot start Mitsuba variant {name!r}: {exc}; {INSTALL_HINT}") from exc
    return mi
