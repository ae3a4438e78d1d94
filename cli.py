"""What every command line of the project shares: one ``error:`` line for a bad
option, one ``warning:`` line for a warning, SIGTERM stopping as cleanly as Ctrl-C."""

from __future__ import annotations

import argparse
import contextlib
import os
import signal
import sys

from parameters import ConfigError, _shown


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


@contextlib.contextmanager
def writing_stdout():
    """A block that prints on stdout, flushed at its end. A failed write (a full disk)
    is a ConfigError naming stdout; a closed pipe raises BrokenPipeError, for the
    caller to end quietly (see :func:`discard_stdout`)."""
    try:
        yield
        sys.stdout.flush()
    except BrokenPipeError:
        raise
    except OSError as exc:
        discard_stdout()
        raise ConfigError(f"stdout: cannot write: {exc.strerror or exc}") from None


def discard_stdout() -> None:
    """Point stdout at the null device, so what is still buffered (and the flush at
    exit) goes nowhere instead of failing again (the Python docs' note on SIGPIPE)."""
    try:
        fd = sys.stdout.fileno()
    except (AttributeError, ValueError, OSError):   # not a real file (a test's capture)
        return
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, fd)
    os.close(devnull)


def options_given(args, *names) -> dict:
    """``{name: args.<name>}`` for those of the options ``names`` that were given (not
    None), in that order: the config overrides a command line's options make."""
    return {name: getattr(args, name) for name in names if getattr(args, name) is not None}


def run_main(body, *args, sigterm: bool = False) -> int:
    """``body(*args)``'s exit code, with the command lines' errors turned into one
    ``error:`` line on stderr: a ConfigError (a SweepError too) exits 2, Ctrl-C 130
    (and SIGTERM, if ``sigterm``: see :func:`sigterm_as_interrupt`)."""
    try:
        with sigterm_as_interrupt() if sigterm else contextlib.nullcontext():
            return body(*args)
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("error: interrupted", file=sys.stderr)
        return 130
