"""Opening a user's input file: one helper for every reader.

Every reader of a file the user names (a parameter TOML, a road CSV, a design JSON, a
sweep spec, a telemetry log) opens it here, so each refuses the same things the same
way before reading a byte: a path that does not exist, cannot be read, is too long for
the file system (``ENAMETOOLONG``), holds a NUL byte, or names a directory or any
other non-regular file. The type is checked before opening because opening a FIFO
for reading blocks until a writer appears.

The caller turns the one reason these functions give into its own one-line error
(:class:`~halfcar_mj.errors.InputError` naming its parameter, or the telemetry
reader's ``LogFileError``), so each message keeps the words its reader always used.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path
from typing import BinaryIO, Callable

__all__ = ["open_regular", "read_regular"]


def open_regular(path: str | os.PathLike, fail: Callable[[str], Exception]) -> BinaryIO:
    """Open ``path`` for reading bytes if it is a readable regular file.

    Parameters
    ----------
    path : str or os.PathLike
    fail : callable
        ``fail(reason)`` builds the exception raised; ``reason`` is one short phrase:
        the operating system's (``No such file or directory``, ``File name too
        long``, ``Permission denied``, ...), ``a valid path`` (a NUL byte or an
        unencodable character), ``it is a directory`` or ``it is not a regular file``.

    Returns
    -------
    BinaryIO
        The open file; the caller closes it.
    """
    try:
        mode = os.stat(path).st_mode
        if stat.S_ISREG(mode):
            return Path(path).open("rb")
    except OSError as exc:
        raise fail(exc.strerror or type(exc).__name__) from None
    except ValueError:  # a NUL byte or an unencodable character in the path
        raise fail("a valid path") from None
    raise fail("it is a directory" if stat.S_ISDIR(mode) else "it is not a regular file")


def read_regular(path: str | os.PathLike, max_bytes: int, fail: Callable[[str], Exception]) -> bytes:
    """The bytes of the regular file ``path``, at most ``max_bytes`` of them.

    At most ``max_bytes + 1`` bytes are read, so a huge file (or one that grows while
    it is read) is refused, with the reason ``it is larger``, without being read.
    Other reasons as :func:`open_regular`.
    """
    with open_regular(path, fail) as fh:
        try:
            data = fh.read(max_bytes + 1)
        except OSError as exc:  # EIO, or a file system that refuses reads (EISDIR on some)
            raise fail(exc.strerror or type(exc).__name__) from None
    if len(data) > max_bytes:
        raise fail("it is larger")
    return data
