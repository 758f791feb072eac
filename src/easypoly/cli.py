"""The ``easypoly`` command: a thin dispatcher over :mod:`easypoly.commands`.

Each sub-command lives in its own module with ``add_arguments(parser)`` and ``run(args) -> int``;
those modules import their heavy dependencies inside ``run`` so that ``easypoly --help`` is fast.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from easypoly import __version__
from easypoly.errors import EasyPolyError, printed_warnings

#: sub-command -> (module, one-line help); ``kitti`` has sub-commands of its own.
COMMANDS: dict[str, tuple[str, str]] = {
    "simulate": ("easypoly.commands.simulate", "write a synthetic nuScenes-format world"),
    "track": ("easypoly.commands.track", "track a nuScenes-format detection file"),
    "eval": ("easypoly.commands.evaluate", "nuScenes tracking metrics of a submission"),
    "demo": ("easypoly.commands.demo", "simulate, track and evaluate a small world"),
    "kitti": ("easypoly.commands.kitti", "KITTI tracking: track and evaluate"),
    "viz": ("easypoly.commands.viz", "pictures: bird's-eye views, errors, metric curves"),
}


def build_parser() -> argparse.ArgumentParser:
    """The full argument parser (imports only the light command modules)."""
    parser = argparse.ArgumentParser(
        prog="easypoly", description="Easy-Poly: real-time 3D multi-object tracking."
    )
    parser.add_argument("--version", action="version", version=f"easypoly {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name, (module_name, help_text) in COMMANDS.items():
        module = importlib.import_module(module_name)
        command_parser = sub.add_parser(name, help=help_text, description=help_text)
        module.add_arguments(command_parser)
        command_parser.set_defaults(_run=module.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the console script; returns the process exit status.

    Ctrl-C (130), SIGTERM (143) and SIGHUP (129) stop a command the same way: its temporary
    files are removed, its pool workers stopped, its previous outputs left as they were.
    """
    from easypoly.interrupts import Terminated, terminate_on_signals

    args = build_parser().parse_args(argv)
    try:
        with terminate_on_signals(), printed_warnings(f"easypoly {args.command}"):
            return int(args._run(args) or 0)
    except EasyPolyError as error:
        print(f"easypoly {args.command}: error: {error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except Terminated as signal:
        print(signal, file=sys.stderr)
        return 128 + signal.signum


if __name__ == "__main__":
    sys.exit(main())
