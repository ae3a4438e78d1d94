"""What every command line of the project shares: one ``error:`` line for a bad
option, one ``warning:`` line for a warning, SIGTERM stopping as cleanly as Ctrl-C."""

from __future__ import annotations

import argparse
import contextlib
import signal
import sys

from parameters import _shown


class ArgumentParser(argparse.ArgumentParser):
    """The project's command lines: a bad option is one ``error:`` line, exit code 2,
    with no usage dump."""

    def error(self, message):
        self.exit(2, f"error: {message}\n")


def show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    """``warnings.showwarning`` for the command lines: one ``warning: ...`` line on
    stderr, not Python's source path and code line."""
    print(f"warning: {_shown(message)}", file=sys.stderr)


@contextlib.contextmanager
def sigterm_as_interrupt():
    """Within the block, SIGTERM (``kill PID``) raises KeyboardInterrupt, so a command
    stops as cleanly as on Ctrl-C: no half-written output."""
    def interrupt(signum, frame):
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)
