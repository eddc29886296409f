"""The ``stereohead`` command line: a thin layer over the package's functions.

One module per command group (:mod:`~stereohead.cli.render`,
:mod:`~stereohead.cli.patterns`, :mod:`~stereohead.cli.train`,
:mod:`~stereohead.cli.estimate`, :mod:`~stereohead.cli.camera`,
:mod:`~stereohead.cli.experiments`); :func:`main`
imports only the group of the command it runs.
"""

from __future__ import annotations

import argparse
import importlib
import sys
import warnings

from stereohead.errors import UserError

#: Command -> the module of its group, which defines ``add_commands(subparsers)``.
COMMANDS = {
    "render": "render", "preview": "render", "bench": "render",
    "patterns": "patterns",
    "train": "train", "export": "train", "ensemble": "train", "evaluate": "train", "train-detector": "train",
    "estimate": "estimate", "validate": "estimate",
    "calibrate": "camera", "rectify": "camera", "rig": "camera", "resize": "camera",
    "sweep": "experiments", "protocol": "experiments",
}
_GROUPS = tuple(dict.fromkeys(COMMANDS.values()))


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The argument parser; with ``command`` only that command's group is imported and added."""
    parser = argparse.ArgumentParser(prog="stereohead", description="Synthetic stereo head-pose data and estimation.")
    sub = parser.add_subparsers(dest="command", required=True)
    groups = (COMMANDS[command],) if command in COMMANDS else _GROUPS
    for group in groups:
        importlib.import_module(f"stereohead.cli.{group}").add_commands(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run one ``stereohead`` command; returns its exit status.

    Bad input (a :class:`~stereohead.errors.UserError`: an argument, a setting, a
    file or folder that cannot be used) is one line on stderr and status 2, like
    argparse's own errors. Any other exception is a fault of the code and
    propagates with its traceback, so that a bug never looks like bad input.
    """
    argv = sys.argv[1:] if argv is None else list(argv)
    command = next((a for a in argv if not a.startswith("-")), None)
    args = build_parser(command).parse_args(argv)

    def one_line(message, category, *_args, **_kwargs) -> str:  # a warning is a line a user reads
        return f"stereohead {args.command}: warning: {message}\n"

    warnings.formatwarning = one_line
    try:
        return args.func(args)
    except UserError as exc:
        print(f"stereohead {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
