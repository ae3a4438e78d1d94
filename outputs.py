"""Output files: checked before a run, written whole or not at all."""

from __future__ import annotations

import os

from parameters import ConfigError


def check_writable(path, what: str = "file", error=ConfigError) -> None:
    """Raise ``error`` naming ``path`` unless a file can be created there.

    Cheap; the command lines call it before simulating, so a typo in an output
    path costs nothing.
    """
    path = os.fspath(path)
    directory = os.path.dirname(os.path.abspath(path))
    if not os.path.exists(directory):
        raise error(f"{path}: cannot write the {what}: directory {directory} does not exist")
    if not os.path.isdir(directory):
        raise error(f"{path}: cannot write the {what}: {directory} is not a directory")
    if not os.access(directory, os.W_OK):
        raise error(f"{path}: cannot write the {what}: directory {directory} is not writable")
    if os.path.isdir(path):
        raise error(f"{path}: cannot write the {what}: it is a directory")


def check_png(path, what: str = "image", error=ConfigError) -> None:
    """Raise ``error`` naming ``path`` unless it ends in .png and can be created."""
    ext = os.path.splitext(os.fspath(path))[1].lower()
    if ext != ".png":
        shown = f"'{ext}'" if ext else "(no extension)"
        raise error(f"{path}: unsupported {what} format {shown}; the file name must end "
                    f"in .png")
    check_writable(path, what, error)


def atomic_write(path, write, what: str = "file", error=ConfigError) -> None:
    """Write through ``write(tmp_path)`` to a temporary name, then rename into place.

    A crash, Ctrl-C or error leaves no half-written file under ``path``. OS errors
    become ``error`` with a one-line message naming the path.
    """
    path = os.fspath(path)
    check_writable(path, what, error)
    directory = os.path.dirname(os.path.abspath(path))
    base, ext = os.path.splitext(os.path.basename(path))
    tmp = os.path.join(directory, f".{base}.partial-{os.getpid()}{ext}")
    try:
        write(tmp)
        os.replace(tmp, path)
    except OSError as exc:
        raise error(f"{path}: cannot write the {what}: {exc.strerror or exc}") from None
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)
