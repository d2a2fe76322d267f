"""Outputs that appear whole or not at all: the one atomic writer of the project.

Every file and directory the project writes (run directories, study directories,
design files, sweep reports, videos, logs) is first written under a temporary name in
the same directory and then renamed into place, so a reader sees either the old
output or the new one, never a mix, and a killed write leaves only a temporary entry.
Temporary names start with a dot and carry the writer's process id
(``.NAME.partial-PID-XXXX``, ``.NAME.old-PID-XXXX``): :func:`remove_leftovers`, which
every writer calls first, deletes the entries of writers that no longer run.

A directory is replaced whole (:func:`staged_dir`): the new tree is built in a
temporary sibling and exchanged with the old one in one atomic step (Linux
``renameat2(RENAME_EXCHANGE)``), then the old tree is deleted; so the name always holds
the old output or the new one. Where the exchange is not available the old directory
is renamed aside and the new one renamed into place: between the two renames the name
is briefly absent, never half-written.
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import os
import re
import shutil
import tempfile
from pathlib import Path
from typing import Callable, Iterable, Iterator

from halfcar_mj.errors import InputError, show_path
from halfcar_mj.userfile import check_name_lengths

__all__ = ["write_bytes", "write_text", "staged_file", "staged_dir", "remove_leftovers", "check_output_dir",
           "check_output_file"]

_LEFTOVER = re.compile(r"^\.(?P<name>.+)\.(?:partial|old)-(?P<pid>\d+)-[^/]*$")


def _pid_alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's live process
        return True
    return True


def remove_leftovers(path: str | Path) -> list[Path]:
    """Delete temporary siblings of ``path`` left by writers that were killed.

    Only entries named like this module's temporary names for ``path`` whose process
    no longer exists are removed; returns what was removed.
    """
    p = Path(path)
    parent = p.parent if str(p.parent) else Path(".")
    removed: list[Path] = []
    if not parent.is_dir():
        return removed
    for entry in parent.iterdir():
        m = _LEFTOVER.match(entry.name)
        if m is None or m.group("name") != p.name or _pid_alive(int(m.group("pid"))):
            continue
        if entry.is_dir() and not entry.is_symlink():
            shutil.rmtree(entry, ignore_errors=True)
        else:
            entry.unlink(missing_ok=True)
        removed.append(entry)
    return removed


def _prefix(p: Path, kind: str) -> str:
    return f".{p.name}.{kind}-{os.getpid()}-"


@contextlib.contextmanager
def staged_file(path: str | Path, *, mode: int = 0o644) -> Iterator[Path]:
    """A temporary path beside ``path`` that replaces ``path`` when the block succeeds.

    For writers that need a file name (ffmpeg). On an exception the temporary file is
    removed and ``path`` is left as it was.
    """
    p = Path(path)
    parent = p.parent if str(p.parent) else Path(".")
    parent.mkdir(parents=True, exist_ok=True)
    remove_leftovers(p)
    fd, name = tempfile.mkstemp(prefix=_prefix(p, "partial"), suffix=p.suffix, dir=parent)
    os.close(fd)
    tmp = Path(name)
    try:
        yield tmp
        os.chmod(tmp, mode)  # mkstemp makes 0600; outputs are for everyone to read
        os.replace(tmp, p)
    finally:
        tmp.unlink(missing_ok=True)


def write_bytes(path: str | Path, data: bytes, *, mode: int = 0o644) -> Path:
    """Write ``data`` to ``path`` atomically (temporary sibling, then rename)."""
    with staged_file(path, mode=mode) as tmp:
        tmp.write_bytes(data)
    return Path(path)


def write_text(path: str | Path, text: str) -> Path:
    """Write UTF-8 ``text`` to ``path`` atomically."""
    return write_bytes(path, text.encode("utf-8"))


def check_output_file(path: str | Path, *, parameter: str = "out", suffix: str | None = None) -> Path:
    """Check, before any work, that a file can be written at ``path``.

    Allowed: a path whose parent is (or can be made) a writable directory, that is not
    itself a directory, ending in ``suffix`` when given.

    Raises
    ------
    InputError
        Naming ``parameter``.
    """
    text = os.fspath(path)
    p = Path(text)
    if not text.strip() or p.name in ("", ".", ".."):
        raise InputError(parameter, text, "a file path")
    check_name_lengths(text, lambda reason: InputError(parameter, show_path(text), f"a file path ({reason})"))
    if suffix is not None and p.suffix.lower() != suffix:
        raise InputError(parameter, text, f"a path ending in {suffix}")
    if p.is_dir():
        raise InputError(parameter, text, "a file path, not an existing directory")
    _check_parent(p, parameter, "a file path")
    return p


def check_output_dir(path: str | Path, *, expected: Iterable[str] | Callable[[str], bool],
                     parameter: str = "out") -> Path:
    """Check, before any work, that ``path`` can become an output directory.

    Allowed: a new path under a writable directory, an empty directory, or a directory
    holding only names in ``expected`` (names, or a test of a name: a previous output of
    the same command, which the new one replaces whole). Anything else, such as ``/``, a home directory or a
    file, is refused so that nothing of the user's is ever replaced.

    Raises
    ------
    InputError
        Naming ``parameter``.
    """
    text = os.fspath(path)
    p = Path(text)
    allowed = "a new directory, an empty one, or a previous output of this command"
    check_name_lengths(text, lambda reason: InputError(parameter, show_path(text), f"{allowed} ({reason})"))
    if not text.strip() or p.name in ("", ".", "..") or p.resolve() == Path(p.resolve().anchor):
        raise InputError(parameter, text, allowed)
    if p.exists() or p.is_symlink():
        if p.is_symlink() or not p.is_dir():
            raise InputError(parameter, text, f"{allowed} (it is a file)")
        names = {e.name for e in p.iterdir()}
        ok = expected if callable(expected) else set(expected).__contains__
        stray = sorted(n for n in names if not ok(n))
        if stray:
            raise InputError(parameter, text, f"{allowed} (it holds {stray[0]!r})")
        if not os.access(p, os.W_OK | os.X_OK):
            raise InputError(parameter, text, f"{allowed} (not writable)")
    _check_parent(p, parameter, allowed)
    return p


def _check_parent(p: Path, parameter: str, allowed: str) -> None:
    parent = p.parent if str(p.parent) else Path(".")
    probe = parent
    while not probe.exists():
        if probe.is_symlink() or probe.parent == probe:
            break
        probe = probe.parent
    if not probe.is_dir():
        raise InputError(parameter, os.fspath(p), f"{allowed} under a directory ({probe} is a file)")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise InputError(parameter, os.fspath(p), f"{allowed} under a writable directory ({probe} is not)")
    # /proc, /sys and friends pass os.access for root but refuse writes: try one.
    try:
        fd, name = tempfile.mkstemp(prefix=f".{p.name}.probe-{os.getpid()}-", dir=probe)
    except OSError as exc:
        raise InputError(parameter, os.fspath(p), f"{allowed} under a writable directory "
                                                  f"({probe}: {exc.strerror})") from None
    os.close(fd)
    os.unlink(name)


_RENAME_EXCHANGE = 2  # <linux/fs.h>
_AT_FDCWD = -100


def _exchange(a: Path, b: Path) -> bool:
    """Swap two directory entries in one atomic step (Linux renameat2); False where unsupported."""
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        renameat2 = libc.renameat2
    except (OSError, AttributeError):
        return False
    renameat2.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    ok = renameat2(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) == 0
    return ok


@contextlib.contextmanager
def staged_dir(path: str | Path) -> Iterator[Path]:
    """A temporary directory beside ``path`` that replaces ``path`` whole on success.

    Yields the temporary directory to fill. On success an existing ``path`` is renamed
    aside, the new directory renamed into place and the old one deleted; on an
    exception the temporary directory is deleted and ``path`` is left as it was. The
    caller checks ``path`` first (:func:`check_output_dir`).
    """
    p = Path(path)
    parent = p.parent if str(p.parent) else Path(".")
    parent.mkdir(parents=True, exist_ok=True)
    remove_leftovers(p)
    tmp = Path(tempfile.mkdtemp(prefix=_prefix(p, "partial"), dir=parent))
    try:
        yield tmp
        os.chmod(tmp, 0o755)  # mkdtemp makes 0700
        if p.exists() or p.is_symlink():
            if _exchange(tmp, p):
                # One atomic step: the name holds the old tree or the new one, never neither.
                shutil.rmtree(tmp, ignore_errors=True)  # now the old tree
            else:
                old = Path(tempfile.mkdtemp(prefix=_prefix(p, "old"), dir=parent))
                os.rmdir(old)
                os.rename(p, old)
                os.rename(tmp, p)
                shutil.rmtree(old, ignore_errors=True)
        else:
            os.rename(tmp, p)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)
