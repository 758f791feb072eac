"""Exceptions raised at the edges (files, fields, rows), each naming the offending item."""

from __future__ import annotations

import contextlib
import sys
import warnings
from collections.abc import Iterator


class EasyPolyError(Exception):
    """Base class of easypoly's user-facing errors (the CLI prints them without a traceback)."""


class InputError(EasyPolyError, ValueError):
    """A file, field or row of user input is invalid; the message names where."""


class InputWarning(UserWarning):
    """Input that is used, but perhaps not as meant (e.g. split samples without detections);
    the message names the file and how many items. The CLI prints it as a warning line."""


class MissingExtraError(EasyPolyError, ImportError):
    """An optional dependency group is needed but not installed; the message says how."""

    def __init__(self, extra: str, purpose: str) -> None:
        super().__init__(
            f"{purpose} needs the optional '{extra}' dependencies: pip install 'easypoly[{extra}]'"
        )


@contextlib.contextmanager
def printed_warnings(prefix: str) -> Iterator[None]:
    """Within: every :class:`InputWarning` prints as one line ``PREFIX: warning: message`` on
    stderr (other warnings as Python prints them)."""
    with warnings.catch_warnings():
        warnings.simplefilter("always", InputWarning)
        default = warnings.showwarning

        def show(message, category, filename, lineno, file=None, line=None):
            if issubclass(category, InputWarning):
                print(f"{prefix}: warning: {message}", file=sys.stderr)
            else:
                default(message, category, filename, lineno, file, line)

        warnings.showwarning = show
        yield
