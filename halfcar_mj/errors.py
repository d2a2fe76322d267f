"""The project's two failure types.

Every error a user can cause by what they pass in (a parameter file, a road spec, a
command-line option) is an :class:`InputError`. Its message is one line naming the
parameter, the value found and what is allowed, so the CLI can print it as is and exit 2.

A run that fails (a MuJoCo warning, a non-finite state or command, a command that is
not a real number, a state beyond the divergence bound
:data:`halfcar_mj.limits.DIVERGENCE_BOUND_M` or a MuJoCo wheel beyond
:data:`halfcar_mj.limits.WHEEL_TRAVEL_BOUND_M`, a metric that is not finite) raises
:class:`SimulationError` on either engine; the CLI prints it on one line and exits 3.
"""

from __future__ import annotations

import numbers
from typing import Any

__all__ = ["InputError", "SimulationError", "check_range", "show", "show_path", "path_name", "oneline"]


class InputError(ValueError):
    """Bad user input: names the parameter, the value and what is allowed.

    Parameters
    ----------
    parameter : str
        Name of the offending parameter, as the user wrote it.
    value : Any
        The value found.
    allowed : str
        What would have been accepted.
    """

    def __init__(self, parameter: str, value: Any, allowed: str) -> None:
        self.parameter = parameter
        self.value = value
        self.allowed = allowed
        super().__init__(f"{parameter}: got {value!r}; allowed: {allowed}")


class SimulationError(RuntimeError):
    """The run went wrong: a MuJoCo warning, a non-finite value (a NaN command included),
    or a state beyond the divergence bound. (A command that is not a real number breaks
    the controller protocol: an :class:`InputError`, :func:`halfcar_mj.loop.command_value`.)

    The message is one line naming what went wrong, the step or tick and the time; the
    same failure gives the same message on the linear and the MuJoCo engine. The study
    records a run that raised it as failed (``ok: false``), diverged runs included.
    """


def check_range(
    parameter: str,
    value: Any,
    low: float,
    high: float,
    *,
    low_inclusive: bool = True,
    high_inclusive: bool = True,
    unit: str = "",
) -> float:
    """Return ``float(value)`` if it is a finite real number (Python or NumPy scalar, not a
    bool) inside the interval [``low``, ``high``] (each end allowed per ``low_inclusive``,
    ``high_inclusive``; ``±inf`` allowed), else raise an InputError naming ``parameter``,
    the allowed range with ``unit``.
    """
    lo = "[" if low_inclusive else "("
    hi = "]" if high_inclusive else ")"
    allowed = f"a finite number in {lo}{low:g}, {high:g}{hi}" + (f" {unit}" if unit else "")
    # numbers.Real: a NumPy integer or floating scalar is a number as much as a Python
    # one (np.int64(2) was refused with "allowed: a finite number", which it is).
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise InputError(parameter, show(value), allowed)
    try:
        v = float(value)
    except (OverflowError, ValueError, TypeError):  # an int beyond the float range, an odd Real
        raise InputError(parameter, show(value), allowed) from None
    if v != v or v in (float("inf"), float("-inf")):
        raise InputError(parameter, value, allowed)
    below = v < low or (v == low and not low_inclusive)
    above = v > high or (v == high and not high_inclusive)
    if below or above:
        raise InputError(parameter, value, allowed)
    return v


# ------------------------------------------------------------ showing user values
#: Longest rendering of a user's value in a message [characters], so it stays one line.
SHOW_MAX = 60


class _Shown(str):
    """A clipped rendering of a value; its repr is itself, so InputError prints it as is."""

    __slots__ = ()

    def __repr__(self) -> str:
        return str(self)


def oneline(text: str, limit: int = SHOW_MAX) -> str:
    """``text`` with non-printable characters escaped, clipped to ``limit`` characters.

    For user text inside a parameter name (a key, a path): a newline there would
    break the one-line message.
    """
    out = "".join(c if c.isprintable() else ascii(c)[1:-1] for c in text[: 4 * limit])
    return out if len(out) <= limit else out[: limit - 3] + "..."


def path_name(path: str) -> str:
    """A path as shown in a parameter name: escaped, long ones clipped at the front.

    The end of a path (the file name) tells the user most, so that part is kept.
    """
    out = "".join(c if c.isprintable() else ascii(c)[1:-1] for c in path[-400:])
    return out if len(out) <= 100 else "..." + out[-97:]


def show_path(path: str) -> Any:
    """A path as the value of an InputError: itself if short, else clipped keeping its end."""
    text = repr(path)
    if len(text) <= 100 and text.isprintable():
        return path
    return _Shown("'..." + path_name(path)[-90:] + "'")


def show(value: Any) -> Any:
    """The value as an InputError should print it: itself if its repr is short, else clipped.

    An int beyond Python's 4300-digit conversion limit, or a very deep list, cannot even
    be printed.
    """
    try:
        text = repr(value)
    except (ValueError, RecursionError):
        text = f"<{type(value).__name__} too large to print>"
    if len(text) <= SHOW_MAX and text.isprintable():
        return value
    return _Shown(oneline(text))
