"""User-facing errors: each names the file (and line or message) and what was wrong.

Raise these for bad input; the CLI prints them as one line and exits 2 instead of
showing a traceback. Anything else escaping is a bug in grasp_eval.
"""
from __future__ import annotations

from pathlib import Path


class InputError(Exception):
    """Bad user input: a file, a row, a message or a configuration value."""

    def __init__(self, problem: str, *, source: str | Path | None = None,
                 line: int | None = None) -> None:
        self.problem = problem
        self.source = None if source is None else str(source)
        self.line = line
        where = self.source or ""
        if line is not None:
            where = f"{where}:{line}" if where else f"line {line}"
        super().__init__(f"{where}: {problem}" if where else problem)


def one_line_warnings(prog: str = "grasp-eval") -> None:
    """Print warnings as one line, ``PROG: warning: MESSAGE`` (each message names its object
    or file), not Python's ``file:line: Category`` and the source line that raised it."""
    import sys
    import warnings

    def show(message, category, filename, lineno, file=None, line=None):  # noqa: ANN001
        print(f"{prog}: warning: {message}", file=file or sys.stderr, flush=True)

    warnings.showwarning = show


def notice(text: str, prog: str = "grasp-eval") -> None:
    """A command-line tool's notice (what it does on the user's behalf): ``PROG: TEXT``, one
    line on stderr."""
    import sys

    print(f"{prog}: {text}", file=sys.stderr, flush=True)
