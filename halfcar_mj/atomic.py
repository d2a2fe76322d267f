"""Outputs that appear whole or not at all: the one atomic writer of the project.

Every file and directory the project writes is written under a temporary name in the same
directory and renamed into place, so a reader sees the old output or the new, never a mix.
A staging entry, ``.NAME.partial-PID-XXXXXXXX``, holds a marker file (:data:`MARKER`) and
the new output; :func:`remove_leftovers`, which every writer calls, deletes only marked
entries (or empty directories) of dead writers, never a user's file named like one.

Every writer checks its target with the command line's rules (:func:`check_output_dir`,
:func:`check_output_file`), so nothing of the user's is replaced, and writes a directory
under an exclusive lock (:func:`locked`). A directory is replaced whole (:func:`staged_dir`),
exchanged in one step (Linux ``renameat2(RENAME_EXCHANGE)``), else by two renames, between
which the name is briefly absent but never half-written.
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import errno
import fcntl
import os
import re
import shutil
import tempfile
import threading
from pathlib import Path
from typing import Callable, Iterable, Iterator

from halfcar_mj.errors import InputError, show_path

__all__ = ["write_bytes", "write_text", "staged_file", "staged_dir", "remove_leftovers", "check_output_dir",
           "check_output_file", "locked", "MARKER", "STAGING_OVERHEAD"]

#: The file inside every staging entry that says this program made it.
MARKER = ".halfcar-mj-staging"
_LEFTOVER = re.compile(r"^\.(?P<name>.+)\.(?:partial|old)-(?P<pid>\d+)-[^/]*$")
#: Bytes a staging name adds to the output's name: ``.`` + ``.partial-`` + a pid of up to
#: 7 digits (Linux's largest pid_max is 4194304) + ``-`` + 8 random characters.
STAGING_OVERHEAD = 1 + len(".partial-") + 7 + 1 + 8
_NAME_MAX_DEFAULT = 255
_PATH_MAX_DEFAULT = 4096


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


def _parent(p: Path) -> Path:
    return p.parent if str(p.parent) else Path(".")


# ------------------------------------------------------------------ staging entries
def _is_ours(entry: Path) -> bool:
    """Whether ``entry`` is a staging entry this program made: a real directory holding
    :data:`MARKER`, or an empty directory (a writer killed between making it and marking
    it; removing it loses nothing)."""
    try:
        if entry.is_symlink() or not entry.is_dir():
            return False
        if os.path.lexists(entry / MARKER):
            return True
        with os.scandir(entry) as it:
            return next(it, None) is None
    except OSError:
        return False


def _is_staging_of(entry: Path, names: Callable[[str], bool]) -> bool:
    """Whether ``entry`` is one of this program's staging entries for an output named as ``names`` allows."""
    m = _LEFTOVER.match(entry.name)
    return m is not None and names(m.group("name")) and _is_ours(entry)


def _staging_prefix(p: Path) -> str:
    """The name a staging entry (or a writability probe) of ``p`` starts with."""
    return f".{p.name}.partial-{os.getpid()}-"


def _new_staging(p: Path) -> Path:
    """Make and mark a staging entry beside ``p``."""
    entry = Path(tempfile.mkdtemp(prefix=_staging_prefix(p), dir=_parent(p)))
    # Killed between the two calls, the entry is an empty directory: still removable.
    fd = os.open(entry / MARKER, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_CLOEXEC, 0o644)
    try:
        os.write(fd, f"halfcar-mj staging entry of {p.name!r}, process {os.getpid()}\n".encode("utf-8", "replace"))
    finally:
        os.close(fd)
    return entry


def _discard(entry: Path) -> None:
    """Delete a staging entry, its marker last, so an interrupted deletion stays marked."""
    with contextlib.suppress(FileNotFoundError), os.scandir(entry) as children:
        for child in list(children):
            if child.name == MARKER:
                continue
            if child.is_dir(follow_symlinks=False):
                shutil.rmtree(child.path, ignore_errors=True)
            else:
                with contextlib.suppress(OSError):
                    os.unlink(child.path)
    with contextlib.suppress(OSError):
        os.unlink(entry / MARKER)
    with contextlib.suppress(OSError):
        os.rmdir(entry)


def remove_leftovers(path: str | Path) -> list[Path]:
    """Delete the staging entries of ``path`` left by writers that were killed.

    Only this module's staging names for ``path``, holding :data:`MARKER` (or empty), whose
    process is gone; anyone else's sibling of the same name stays. Returns what was removed.
    """
    p = Path(path)
    parent = _parent(p)
    removed: list[Path] = []
    if not parent.is_dir():
        return removed
    for entry in parent.iterdir():
        m = _LEFTOVER.match(entry.name)
        if m is None or m.group("name") != p.name or _pid_alive(int(m.group("pid"))) or not _is_ours(entry):
            continue
        _discard(entry)
        removed.append(entry)
    return removed


# --------------------------------------------------------------------------- rules
# One function per rule, combined by check_output_dir and check_output_file, which every
# writer calls: the command line and the API share every rule.
def _rule_a_name(text: str, p: Path, parameter: str, allowed: str) -> None:
    """A path with a name: not empty, not ``.`` or ``..``."""
    if not text.strip() or p.name in ("", ".", ".."):
        raise InputError(parameter, show_path(text), allowed)


def _limits(p: Path) -> tuple[int, int]:
    """The file system's longest name and path [bytes] where ``p`` would be made."""
    probe = _parent(p)
    for _ in range(len(probe.parts) + 1):
        try:
            if probe.is_dir():
                return os.pathconf(probe, "PC_NAME_MAX"), os.pathconf(probe, "PC_PATH_MAX")
        except (OSError, ValueError):
            break
        probe = _parent(probe)
    return _NAME_MAX_DEFAULT, _PATH_MAX_DEFAULT


def _rule_name_length(text: str, p: Path, parameter: str, allowed: str) -> None:
    """Every name of the path within the file system's limit, the output's own with room
    for its staging name (:data:`STAGING_OVERHEAD`); the whole path within its limit."""
    name_max, path_max = _limits(p)
    longest = max((len(os.fsencode(part)) for part in p.parts), default=0)
    own = len(os.fsencode(p.name))
    if own > name_max - STAGING_OVERHEAD or longest > name_max:
        raise InputError(parameter, show_path(text), f"{allowed}, its name at most {name_max - STAGING_OVERHEAD} "
                                                     f"bytes and every directory's {name_max} (got {max(own, longest)}; "
                                                     f"the file system allows {name_max}, less room for the staging name)")
    if len(os.fsencode(os.path.abspath(text))) >= path_max:
        raise InputError(parameter, show_path(text), f"{allowed} shorter than {path_max} bytes in all")


def _rule_not_root(text: str, p: Path, parameter: str, allowed: str) -> None:
    """Not a file system root (``/``), which no output may replace."""
    real = Path(os.path.realpath(text))  # not Path.resolve: it raises on a symlink loop
    if real == Path(real.anchor):
        raise InputError(parameter, show_path(text), allowed)


def _rule_a_directory(text: str, p: Path, parameter: str, allowed: str) -> None:
    """An existing target of a directory output is a real directory (not a file, not a link)."""
    if p.is_symlink():
        raise InputError(parameter, show_path(text), f"{allowed} (it is a symbolic link)")
    if p.exists() and not p.is_dir():
        raise InputError(parameter, show_path(text), f"{allowed} (it is a file)")


def _rule_only_previous_output(text: str, p: Path, parameter: str, allowed: str,
                               ok: Callable[[str], bool]) -> None:
    """An existing directory holds only a previous output of the same kind (names ``ok``
    allows, and this program's staging entries of those), so replacing it loses nothing."""
    if not p.is_dir():
        return
    stray = sorted(e.name for e in p.iterdir() if not ok(e.name) and not _is_staging_of(e, ok))
    if stray:
        raise InputError(parameter, show_path(text), f"{allowed} (it holds {stray[0]!r})")
    if not os.access(p, os.W_OK | os.X_OK):
        raise InputError(parameter, show_path(text), f"{allowed} (not writable)")


def _rule_not_a_directory(text: str, p: Path, parameter: str, allowed: str) -> None:
    """The target of a file output is not an existing directory (a rename onto one fails,
    and a directory is never replaced by a file)."""
    if p.is_dir():
        raise InputError(parameter, show_path(text), f"{allowed}, not an existing directory")


def _rule_suffix(text: str, p: Path, parameter: str, suffix: str | None) -> None:
    if suffix is not None and p.suffix.lower() != suffix:
        raise InputError(parameter, show_path(text), f"a path ending in {suffix}")


def _rule_writable_parent(text: str, p: Path, parameter: str, allowed: str) -> None:
    """The nearest existing ancestor is a directory this process can make entries in."""
    probe = _parent(p)
    while not probe.exists():
        if probe.is_symlink() or probe.parent == probe:
            break
        probe = probe.parent
    if not probe.is_dir():
        what = "a link that leads to no directory" if probe.is_symlink() else "a file"
        raise InputError(parameter, show_path(text), f"{allowed} under a directory ({probe} is {what})")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise InputError(parameter, show_path(text), f"{allowed} under a writable directory ({probe} is not)")
    # /proc, /sys and friends pass os.access for root but refuse writes: try one, named
    # like a staging entry so a leftover probe is removed by the next writer.
    try:
        name = tempfile.mkdtemp(prefix=_staging_prefix(p), dir=probe)
    except OSError as exc:
        raise InputError(parameter, show_path(text), f"{allowed} under a writable directory "
                                                     f"({probe}: {exc.strerror})") from None
    os.rmdir(name)


def _checked(parameter: str, text: str, allowed: str, rules: Callable[[], None]) -> None:
    """Run ``rules``; an OS error while looking at the path (a name too long, a directory
    that cannot be read) is one line too, not a traceback."""
    try:
        rules()
    except InputError:
        raise
    except OSError as exc:
        raise InputError(parameter, show_path(text), f"{allowed} ({exc.strerror or exc})") from None


def check_output_file(path: str | Path, *, parameter: str = "out", suffix: str | None = None) -> Path:
    """Check, before any work, that a file can be written at ``path`` (else InputError
    naming ``parameter``): its parent is (or can be made) a writable directory, its name
    fits the file system with room for its staging name, it is not a directory, and it ends
    in ``suffix`` when given. Every file writer of this module calls it.
    """
    text = os.fspath(path)
    p = Path(text)
    allowed = "a file path"

    def rules() -> None:
        _rule_a_name(text, p, parameter, allowed)
        _rule_suffix(text, p, parameter, suffix)
        _rule_name_length(text, p, parameter, allowed)
        _rule_not_a_directory(text, p, parameter, allowed)
        _rule_writable_parent(text, p, parameter, allowed)

    _checked(parameter, text, allowed, rules)
    return p


def check_output_dir(path: str | Path, *, expected: Iterable[str] | Callable[[str], bool],
                     parameter: str = "out") -> Path:
    """Check, before any work, that ``path`` can become an output directory (else
    InputError naming ``parameter``).

    Allowed: a new path under a writable directory, an empty directory, or one holding only
    names in ``expected`` (names, or tests of a name: a previous output of the same command)
    and staging entries. Anything else (``/``, a home directory, a file, a link) is refused.
    """
    text = os.fspath(path)
    p = Path(text)
    allowed = "a new directory, an empty one, or a previous output of this command"
    ok = expected if callable(expected) else set(expected).__contains__

    def rules() -> None:
        _rule_a_name(text, p, parameter, allowed)
        _rule_name_length(text, p, parameter, allowed)
        _rule_not_root(text, p, parameter, allowed)
        _rule_a_directory(text, p, parameter, allowed)
        _rule_only_previous_output(text, p, parameter, allowed, ok)
        _rule_writable_parent(text, p, parameter, allowed)

    _checked(parameter, text, allowed, rules)
    return p


# --------------------------------------------------------------------------- lock
#: Locks this process holds: lock file → (holding thread, depth). The holding thread may
#: take it again (the CLI locks a study's directory before the study does); others are refused.
_HELD: dict[str, tuple[int, int]] = {}
_HELD_LOCK = threading.Lock()


@contextlib.contextmanager
def locked(path: str | Path, *, parameter: str = "out") -> Iterator[None]:
    """Hold an exclusive lock on the output ``path`` for the block, or refuse at once.

    ``fcntl.flock`` on ``.NAME.lock`` beside the target: the kernel releases it when its
    holder dies (no stale lock). The holder deletes the file before letting go, and a
    process that then finds another file (or none) tries again, so two never both hold it.
    Another holder: InputError naming ``parameter`` and its pid.
    """
    text = os.fspath(path)
    p = Path(text)
    lock = _parent(p) / f".{p.name}.lock"
    key = os.path.abspath(lock)
    me = threading.get_ident()
    with _HELD_LOCK:
        holder, depth = _HELD.get(key, (None, 0))
        if holder == me:
            _HELD[key] = (me, depth + 1)
    if holder == me:  # this thread holds it already
        try:
            yield
        finally:
            with _HELD_LOCK:
                _HELD[key] = (me, depth)
        return
    while True:
        try:
            _parent(p).mkdir(parents=True, exist_ok=True)
            fd = os.open(lock, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
        except OSError as exc:  # the caller checked the path; this is the file system's refusal
            raise InputError(parameter, show_path(text), f"a path whose lock file {lock.name} can be made "
                                                         f"({exc.strerror})") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            holder = os.pread(fd, 32, 0).decode("ascii", "replace").strip() if exc.errno in (
                errno.EWOULDBLOCK, errno.EAGAIN) else ""
            os.close(fd)
            if exc.errno not in (errno.EWOULDBLOCK, errno.EAGAIN):
                raise InputError(parameter, show_path(text), f"a path whose lock file {lock.name} can be locked "
                                                             f"({exc.strerror})") from None
            who = f"process {holder}" if holder.isdigit() else "another process"
            raise InputError(parameter, show_path(text),
                             f"an output no other process is writing ({who} is writing it now; wait for it or "
                             f"choose another path)") from None
        try:
            same = os.path.samestat(os.fstat(fd), os.stat(lock))
        except FileNotFoundError:
            same = False
        if same:
            break
        os.close(fd)  # the previous holder deleted that file: lock the one now named so
    with _HELD_LOCK:
        _HELD[key] = (me, 1)
    try:
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode("ascii"), 0)
        yield
    finally:
        with _HELD_LOCK:
            del _HELD[key]
        with contextlib.suppress(OSError):
            os.unlink(lock)
        os.close(fd)


# -------------------------------------------------------------------------- writers
@contextlib.contextmanager
def staged_file(path: str | Path, *, mode: int = 0o644, parameter: str = "out",
                suffix: str | None = None) -> Iterator[Path]:
    """A temporary path beside ``path`` that replaces ``path`` when the block succeeds.

    For writers that need a file name (ffmpeg, matplotlib). ``path`` is checked first
    (:func:`check_output_file`, naming ``parameter``); the temporary keeps its suffix and is
    removed on an exception, ``path`` left as it was.
    """
    p = check_output_file(path, parameter=parameter, suffix=suffix)
    _parent(p).mkdir(parents=True, exist_ok=True)
    remove_leftovers(p)
    entry = _new_staging(p)
    tmp = entry / f"new{p.suffix}"
    try:
        os.close(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_CLOEXEC, 0o600))
        yield tmp
        os.chmod(tmp, mode)  # made 0600 while being written; outputs are for everyone to read
        os.replace(tmp, p)
    finally:
        _discard(entry)


def write_bytes(path: str | Path, data: bytes, *, mode: int = 0o644, parameter: str = "out",
                suffix: str | None = None) -> Path:
    """Write ``data`` to ``path`` atomically (checked, a staging entry, then a rename)."""
    with staged_file(path, mode=mode, parameter=parameter, suffix=suffix) as tmp:
        tmp.write_bytes(data)
    return Path(path)


def write_text(path: str | Path, text: str, *, parameter: str = "out", suffix: str | None = None) -> Path:
    """Write UTF-8 ``text`` to ``path`` atomically (as :func:`write_bytes`)."""
    return write_bytes(path, text.encode("utf-8"), parameter=parameter, suffix=suffix)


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
def staged_dir(path: str | Path, *, expected: Iterable[str] | Callable[[str], bool],
               parameter: str = "out") -> Iterator[Path]:
    """A temporary directory beside ``path`` that replaces ``path`` whole on success.

    ``path`` is checked (:func:`check_output_dir` with ``expected``, naming ``parameter``),
    locked (:func:`locked`) and checked again under the lock; the temporary directory is
    yielded. On success it replaces ``path`` (an old one is exchanged and deleted); on an
    exception it is deleted and ``path`` left as it was. The lock is held until then.
    """
    p = check_output_dir(path, expected=expected, parameter=parameter)
    with locked(p, parameter=parameter):  # makes the parent, where the lock file lives
        # Again under the lock: what a writer that held it until now left is seen.
        check_output_dir(p, expected=expected, parameter=parameter)
        remove_leftovers(p)
        entry = _new_staging(p)
        tmp = entry / "new"
        try:
            os.mkdir(tmp)
            yield tmp
            os.chmod(tmp, 0o755)
            if p.exists() or p.is_symlink():
                if not _exchange(tmp, p):
                    # Aside into the marked entry (deleted below), then the new one into place.
                    os.rename(p, entry / "old")
                    os.rename(tmp, p)
                # else one atomic step: the name holds the old tree or the new one, never
                # neither; the old tree is now entry/new, deleted below.
            else:
                os.rename(tmp, p)
        finally:
            _discard(entry)
