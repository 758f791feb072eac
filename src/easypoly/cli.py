"""The ``easypoly`` command: a thin dispatcher over :mod:`easypoly.commands`.

Each sub-command lives in its own module with ``add_arguments(parser)`` and ``run(args) -> int``;
those modules import their heavy dependencies inside ``run`` so that ``easypoly --help`` is fast.

Global options: ``-v`` / ``--verbose`` logs what the command does (``-v``: steps and timings,
``-vv``: diagnostics such as which JSON reader read a file and why) through :mod:`logging` on
stderr; ``-q`` / ``--quiet`` turns the progress bars off (they are drawn only when stderr is a
terminal; ``EASYPOLY_PROGRESS=1`` / ``0`` forces them on / off, see :mod:`easypoly.progress`).
"""

from __future__ import annotations

import argparse
import importlib
import logging
import os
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
    parser.add_argument(
        "-v",
        "--verbose",
        dest="verbose_global",
        action="count",
        default=0,
        help="log the steps and their timings on stderr (-vv: also diagnostics)",
    )
    parser.add_argument(
        "-q",
        "--quiet",
        dest="quiet_global",
        action="store_true",
        help="no progress bars (drawn only when stderr is a terminal; EASYPOLY_PROGRESS=1 or 0 "
        "forces them on or off)",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name, (module_name, help_text) in COMMANDS.items():
        module = importlib.import_module(module_name)
        command_parser = sub.add_parser(name, help=help_text, description=help_text)
        module.add_arguments(command_parser)
        command_parser.add_argument(  # also after the command: easypoly track ... -v
            "-v",
            "--verbose",
            dest="verbose_global",
            action="count",
            default=argparse.SUPPRESS,
            help="log the steps and their timings on stderr (-vv: also diagnostics)",
        )
        command_parser.set_defaults(_run=module.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the console script; returns the process exit status.

    Ctrl-C (130), SIGTERM (143) and SIGHUP (129) stop a command the same way: its temporary
    files are removed, its pool workers stopped, its previous outputs left as they were.
    """
    from easypoly import progress
    from easypoly.interrupts import Terminated, terminate_on_signals

    args = build_parser().parse_args(argv)
    # a command's own --quiet (track: print nothing on success) turns the bars off too
    quiet = args.quiet_global or getattr(args, "quiet", False)
    try:
        with (
            terminate_on_signals(),
            printed_warnings(f"easypoly {args.command}"),
            progress.switched(progress.wanted(quiet)),
            logged(f"easypoly {args.command}", args.verbose_global),
        ):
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


class _Handler(logging.Handler):
    """Log records as ``PREFIX: level: message`` lines on stderr, above any progress bar."""

    def __init__(self, prefix: str) -> None:
        super().__init__()
        self.prefix = prefix

    def emit(self, record: logging.LogRecord) -> None:
        from easypoly import progress

        try:
            progress.write(f"{self.prefix}: {record.levelname.lower()}: {record.getMessage()}")
        except Exception:  # pragma: no cover - as logging.Handler does
            self.handleError(record)


class logged:
    """Within: the ``easypoly`` loggers print on stderr from level WARNING (``verbose`` 0),
    INFO (1) or DEBUG (2 and more); the previous setting comes back afterwards."""

    def __init__(self, prefix: str, verbose: int) -> None:
        self.handler = _Handler(prefix)
        self.level = [logging.WARNING, logging.INFO][verbose] if verbose < 2 else logging.DEBUG
        self.logger = logging.getLogger("easypoly")

    def __enter__(self) -> logged:
        self.saved = (self.logger.level, self.logger.propagate)
        self.logger.addHandler(self.handler)
        self.logger.setLevel(self.level)
        self.logger.propagate = False
        return self

    def __exit__(self, *exc: object) -> None:
        self.logger.removeHandler(self.handler)
        self.logger.setLevel(self.saved[0])
        self.logger.propagate = self.saved[1]


def console() -> None:
    """The ``easypoly`` console script (and ``python -m easypoly.cli``): :func:`main`, then
    exit without the interpreter's teardown, which only frees memory here and takes about
    0.2 s once numba's kernels are loaded (unloading them). Outputs are complete and closed
    by then; a process that started Ray exits normally, so that Ray's exit hook stops the
    local cluster it started."""
    code = main()
    if "ray" in sys.modules:
        sys.exit(code)
    logging.shutdown()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):  # a closed pipe (easypoly ... | head) or stream
            pass
    os._exit(code)


if __name__ == "__main__":
    console()
