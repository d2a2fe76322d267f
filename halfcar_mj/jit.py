"""One numerical step, compiled by Numba where it can be, else run as the Python it is.

The closed loop and the Python objects both call :func:`compiled` of each step, so their
numbers agree by construction. Numba is imported on first use (the command line does not
pay for it); without it, broken, or with ``NUMBA_DISABLE_JIT``, the steps run as Python,
and one ``RuntimeWarning`` line says so.
"""

from __future__ import annotations

import contextlib
import sys
import warnings
from typing import Callable

from halfcar_mj.errors import oneline

__all__ = ["compiled", "fast", "available", "announce_compiling", "first_call"]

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


def fast(fn: Callable) -> Callable:
    """``fn`` compiled once this process has Numba loaded, else ``fn`` itself: for the steps
    whose Python and compiled runs give the same bits (no transcendental function)."""
    if _NUMBA or "numba" in sys.modules:
        return compiled(fn)
    return fn


class announce_compiling:
    """A context in which Numba compiling, not loading from its cache (the first run after
    an install or a change of the source), prints one line to stderr as it starts, once a
    process for each ``what``: a wait of tens of seconds is never silent, and a cached run
    says nothing. The line is a note; an error's line still comes last."""

    _said: set[str] = set()

    def __init__(self, what: str) -> None:
        self.what, self._listener = what, None

    def __enter__(self) -> "announce_compiling":
        if _NUMBA and _NUMBA[0] is not None and self.what not in announce_compiling._said:
            from numba.core import event  # Numba's documented event API: "numba:compile" fires on a cache miss

            what = self.what

            class _Say(event.Listener):
                def on_start(self, ev: event.Event) -> None:
                    if what not in announce_compiling._said:
                        announce_compiling._said.add(what)
                        try:  # (inside Numba's compile: a closed stderr must not fail it)
                            print(f"halfcar_mj: compiling {what} for this machine (once; cached for later runs) ...",
                                  file=sys.stderr, flush=True)
                        except (OSError, ValueError):
                            pass

                def on_end(self, ev: event.Event) -> None:
                    pass

            self._listener = _Say()
            event.register("numba:compile", self._listener)
        return self

    def __exit__(self, *exc: object) -> None:
        if self._listener is not None:
            from numba.core import event

            event.unregister("numba:compile", self._listener)
            self._listener = None


def first_call(what: str, dispatcher: Callable) -> "announce_compiling | contextlib.nullcontext":
    """:class:`announce_compiling` around a call of ``dispatcher`` this process has not yet
    made (no signature compiled or loaded), else nothing: the steps a loop takes many times
    pay for the listener once."""
    if getattr(dispatcher, "signatures", None) == []:
        return announce_compiling(what)
    return contextlib.nullcontext()
