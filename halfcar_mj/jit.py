"""One numerical step, compiled by Numba where it can be, else run as the Python it is.

The closed loop and the Python objects both call :func:`compiled` of each step, so their
numbers agree by construction. Numba is imported on first use (the command line does not
pay for it); without it, broken, or with ``NUMBA_DISABLE_JIT``, the steps run as Python,
and one ``RuntimeWarning`` line says so.
"""

from __future__ import annotations

import sys
import threading
import warnings
from typing import Callable

from halfcar_mj.errors import oneline

__all__ = ["compiled", "fast", "available", "announce_compiling"]

_NUMBA: list = []  # [numba module or None], on first use
_COMPILED: dict[Callable, Callable] = {}


def _numba():
    if not _NUMBA:
        try:
            import numba
        except Exception as exc:  # noqa: BLE001 - ImportError, or a broken install raising anything
            _NUMBA.append(None)
            unavailable(f"Numba cannot be imported: {oneline(str(exc)) or type(exc).__name__}")
        else:
            if numba.config.DISABLE_JIT:
                _NUMBA.append(None)
                unavailable("NUMBA_DISABLE_JIT is set")
            else:
                _NUMBA.append(numba)
    return _NUMBA[0]


def unavailable(why: str) -> None:
    """Say once, as one RuntimeWarning line, why runs take the Python loop: a missing or
    broken Numba must not slow every run silently (the CLI prints it as one note)."""
    warnings.warn(f"halfcar_mj: the compiled loop is unavailable ({why}); runs take the Python loop "
                  "(same numbers, slower)", RuntimeWarning, stacklevel=3)


def available() -> bool:
    """True when Numba compiles (the steps and the closed loop run as machine code)."""
    return _numba() is not None


def compiled(fn: Callable) -> Callable:
    """``fn`` compiled by Numba (nopython, cached on disk; one dispatcher per function for
    the process), or ``fn`` itself without Numba."""
    got = _COMPILED.get(fn)
    if got is None:
        nb = _numba()
        got = fn if nb is None else nb.njit(cache=True)(fn)
        _COMPILED[fn] = got
    return got


def _is_terminal(stream) -> bool:
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):  # no isatty, or closed
        return False


def fast(fn: Callable) -> Callable:
    """``fn`` compiled once this process has Numba loaded, else ``fn`` itself: for the steps
    whose Python and compiled runs give the same bits (no transcendental function)."""
    if _NUMBA or "numba" in sys.modules:
        return compiled(fn)
    return fn


class announce_compiling:
    """A context that prints one line to a terminal's stderr if what it wraps takes longer
    than ``after_s`` (Numba compiling the loop on the first run after an install), so a
    long first wait is never silent; not to a pipe, where an error stays the only line."""

    def __init__(self, what: str, *, after_s: float = 1.0) -> None:
        self.what, self.after_s, self._timer = what, after_s, None

    @staticmethod
    def _say(what: str) -> None:
        print(f"halfcar_mj: compiling {what} for this machine (once; cached for later runs) ...",
              file=sys.stderr, flush=True)

    def __enter__(self) -> "announce_compiling":
        if _is_terminal(sys.stderr):  # (a thread only where it may speak: an environment resets often)
            self._timer = threading.Timer(self.after_s, self._say, args=(self.what,))
            self._timer.daemon = True
            self._timer.start()
        return self

    def __exit__(self, *exc: object) -> None:
        if self._timer is not None:
            self._timer.cancel()
