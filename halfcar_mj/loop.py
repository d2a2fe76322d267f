"""One controller tick, written once: the closed loop both engines and the batch share.

Each sensor period the plant gives the true state and measurements (``sample``, the
previous command still applied), the loop adds the tick's noise, ticks the controller,
checks the command (:func:`command_value`), splits and clips it per motor
(:func:`halfcar_mj.protocol.applied_force`) and hands it to the plant (``act``,
``advance``). The plant (:class:`Plant`) is the MuJoCo car, the Eq 2.9 linear plant or
a batch of cars (a leading axis B), so every engine fails and applies a command alike.
Ticks run in blocks of :data:`BLOCK_TICKS`: noise drawn per block (the same numbers as
one draw), ``on_block`` called after each, so memory does not grow with run length.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass
from typing import Any, Callable, Protocol

import numpy as np

from halfcar_mj.errors import InputError, SimulationError, show
from halfcar_mj.protocol import applied_force
from halfcar_mj.sensors import SensorNoise, quantise
from halfcar_mj.states import STATE_NAMES

__all__ = ["Plant", "NoiseStream", "TickReadings", "Stepped", "Block", "run_ticks", "BLOCK_TICKS", "bad_reading",
           "bad_command", "command_value", "controller_name", "diverged", "first_beyond", "check_mujoco_divergence",
           "WHEEL_BOUND_NAME", "COMMAND_ALLOWED"]

#: Ticks per block of a run (10 s at 10 ms): the unit in which noise is drawn and
#: logged data is handed on.
BLOCK_TICKS = 1000


class Plant(Protocol):
    """A plant as the closed loop sees it (one run, or B runs with a leading axis)."""

    def sample(self) -> tuple[np.ndarray, np.ndarray]:
        """True state x (8,) and true measurements y (3,) at the current tick."""

    def act(self, u_applied: float | np.ndarray | None) -> None:
        """Hold the applied total force [N] from this tick on (None: no motors) and log the tick."""

    def advance(self) -> None:
        """Integrate to the next tick."""


def bad_reading(k: int, t: float) -> SimulationError:
    """The error of a non-finite sensor reading at tick k, time t [s] (every loop's message)."""
    return SimulationError(f"non-finite sensor reading at tick {k}, t = {t:.4f} s")


def bad_command(u: float | None, k: int, t: float) -> SimulationError:
    """The error of a non-finite command ``u`` at tick k, time t [s] (None: one of a batch's)."""
    what = "a non-finite command" if u is None else u
    return SimulationError(f"controller returned {what} at tick {k}, t = {t:.4f} s")


#: What a controller's ``tick`` may return, as the error says it.
COMMAND_ALLOWED = ("a real number, the total rear force [N] (a float, an int, a NumPy real scalar or 0-d array; "
                   "not a bool, str, None, sequence, complex or array of another shape)")


def controller_name(controller: Any) -> str:
    """How an error names a controller: its ``name`` (a str), else its class name."""
    name = getattr(controller, "name", None)
    return name if isinstance(name, str) and name else type(controller).__name__


def command_value(u: Any, k: int, t: float, name: str | None) -> float:
    """Tick k's command ``u`` as the float the loop applies (finite or not: the caller's test);
    ``name`` names the controller in the error (:func:`controller_name`; None: not named).

    Every loop (Python and the compiled kernels' call-backs) takes a command through here.
    A real number (float, int, NumPy real scalar, 0-d real array) is converted as
    ``float()`` does; a bool, a string, None, a sequence, an array of another shape and
    a complex number are refused.

    Raises
    ------
    InputError
        The controller broke the protocol: at the tick the value appears, naming the
        controller, the tick and the value (nothing is written; exit 2). A non-finite
        float is the caller's to test (a SimulationError, exit 3).
    """
    if type(u) is float or type(u) is np.float64:  # what nearly every tick returns: no further test
        return float(u)
    real = (isinstance(u, numbers.Real) and not isinstance(u, bool)) or (
        isinstance(u, np.ndarray) and u.ndim == 0 and u.dtype.kind in "iuf")
    if real:
        try:
            return float(u)
        except OverflowError:  # an int beyond float's range
            pass
    who = "controller" if name is None else f"controller {name!r}"
    raise InputError(f"{who} output at tick {k}, t = {t:.4f} s", show(u), f"{COMMAND_ALLOWED} (got a {type(u).__name__})")


def first_beyond(x: np.ndarray, bound: float) -> tuple[int, int] | None:
    """The first row and, in it, the first column of ``x`` (n, m) whose magnitude exceeds
    ``bound``, or None (NaN is never beyond: a non-finite value has errors of its own)."""
    big = np.abs(x) > bound
    if not big.any():
        return None
    row = int(np.argmax(big.any(axis=1)))
    return row, int(np.argmax(big[row]))


def diverged(where: str, t: float, state: int, value: float, bound: float, *,
             bound_name: str = "the divergence bound") -> SimulationError:
    """The error of a run whose state passed the divergence bound
    (:data:`halfcar_mj.limits.DIVERGENCE_BOUND_M`; ``bound_name`` names another, e.g.
    MuJoCo's wheel-travel bound): ``where`` is ``tick k`` or ``step i``, ``state`` the
    index of the state (0 … 7) and ``value`` [m] its value there."""
    return SimulationError(f"state diverged at {where}, t = {t:.4f} s: {STATE_NAMES[state]} (x{state + 1}) = "
                           f"{value:.4g} m, beyond {bound_name} {bound:.4g} m")


#: How a MuJoCo run's wheel-travel failure names its bound.
WHEEL_BOUND_NAME = "the wheel-travel bound"


def check_mujoco_divergence(x: np.ndarray, t: np.ndarray, k0: int, strut_bound: float, wheel_bound: float) -> None:
    """Raise :func:`diverged` at the first row of a MuJoCo run's states ``x`` (n, 8), ticks
    k0 … at times ``t`` (n,) [s], with a strut x3, x4 beyond ``strut_bound`` or a wheel
    x1, x2 beyond ``wheel_bound`` [m]. In one row the struts are named first (as the
    study's runs have always reported)."""
    strut, wheel = first_beyond(x[:, 2:4], strut_bound), first_beyond(x[:, 0:2], wheel_bound)
    if strut is not None and (wheel is None or strut[0] <= wheel[0]):
        row, state, bound, name = strut[0], strut[1] + 2, strut_bound, "the divergence bound"
    elif wheel is not None:
        row, state, bound, name = wheel[0], wheel[1], wheel_bound, WHEEL_BOUND_NAME
    else:
        return
    raise diverged(f"tick {k0 + row}", float(t[row]), state, float(x[row, state]), bound, bound_name=name)


class NoiseStream:
    """The sensor noise of one run, or of B runs, drawn block by block.

    Parameters
    ----------
    rngs : numpy.random.Generator or list of them
        One: a single run, noise (n, 3); a list of B: a batch, noise (B, n, 3).
    noise : SensorNoise
    lsb : ndarray, shape (3,), keyword-only
        Quantisation step per channel (:func:`halfcar_mj.sensors.quantise`), or None.
    """

    def __init__(self, rngs: np.random.Generator | list[np.random.Generator], noise: SensorNoise, *,
                 lsb: np.ndarray | None = None) -> None:
        self.batched = isinstance(rngs, (list, tuple))
        self.rngs = list(rngs) if self.batched else [rngs]
        self.std = np.sqrt(noise.variances)
        self.lsb = lsb

    def draw(self, n: int) -> np.ndarray:
        """The noise of the next ``n`` ticks: (n, 3), or (B, n, 3) for a batch."""
        m = self.std.size  # 3 (Table 3.1) or 6 (ride-height preset)
        if not self.batched:
            return self.std * self.rngs[0].standard_normal((int(n), m))
        return np.stack([self.std * r.standard_normal((int(n), m)) for r in self.rngs])


class TickReadings:
    """The noisy readings of a run's ticks one at a time, as :func:`run_ticks` makes them
    (for :class:`halfcar_mj.sim.Stepper`, :class:`halfcar_mj.batch.BatchStepper`).

    Parameters
    ----------
    noise : NoiseStream
    n, period_s : int, float
        Ticks of the run; period [s], for the message of a non-finite reading.
    """

    def __init__(self, noise: NoiseStream, n: int, period_s: float) -> None:
        self.noise, self.n, self.period = noise, int(n), period_s
        self.eps: np.ndarray | None = None

    def at(self, k: int, y_true: np.ndarray) -> np.ndarray:
        """The reading of tick k (ticks read in order) from its true values (3,) or (B, 3)."""
        if k % BLOCK_TICKS == 0:
            self.eps = self.noise.draw(min(BLOCK_TICKS, self.n - k))
        j = k % BLOCK_TICKS
        e = self.eps[:, j] if self.noise.batched else self.eps[j]
        lsb = self.noise.lsb
        y = y_true + e if lsb is None else quantise(y_true + e, lsb)
        if not np.isfinite(y).all():
            raise bad_reading(k, k * self.period)
        return y


class Stepped:
    """Mixin of the plants advanced one tick per call: the current tick's reading.

    Subclasses set ``plant`` (a :class:`Plant`), ``readings`` (:class:`TickReadings`),
    ``k`` (the current tick) and ``period`` [s], and call :meth:`_sample` at each new tick.
    """

    plant: Plant
    readings: TickReadings
    k: int
    period: float

    @staticmethod
    def _check(car, n_ticks: int) -> None:
        """A stepped run needs the active car (the caller commands its motors) and >= 1 tick."""
        if not car.active:
            raise InputError("car", "passive", "a car built with the active rear damper (active=True)")
        if isinstance(n_ticks, bool) or not isinstance(n_ticks, (int, np.integer)) or n_ticks < 1:
            raise InputError("n_ticks", n_ticks, "an integer >= 1")

    def _sample(self) -> None:
        x, y_true = self.plant.sample()
        self.x, self.y_meas = x, self.readings.at(self.k, y_true)

    @property
    def t(self) -> float:
        """Time of the current tick [s]."""
        return self.k * self.period


@dataclass(frozen=True)
class Block:
    """What the loop saw and commanded over ticks [k0, k1).

    Attributes
    ----------
    k0, k1 : int
        First and one-past-last tick of the block.
    y_meas, u_cmd : ndarray, shapes (k1 − k0, 3), (k1 − k0,) (a leading B in a batch)
        The noisy readings the controller was given, its total commands [N] (0: passive).
    """

    k0: int
    k1: int
    y_meas: np.ndarray
    u_cmd: np.ndarray


def run_ticks(plant: Plant, controller, noise: NoiseStream, *, n: int, period_s: float,
              force_limit_per_motor: float, on_block: Callable[[Block], None],
              block_ticks: int = BLOCK_TICKS) -> None:
    """Run the closed loop over ``n`` ticks (t_0 … t_{n−1}).

    Parameters
    ----------
    plant : Plant
        At tick 0, in its initial state.
    controller : halfcar_mj.protocol.Controller
        Already reset. Ticked only if ``controller.active``.
    noise : NoiseStream
    n, block_ticks : int
        Ticks (>= 1), ticks per block.
    period_s, force_limit_per_motor : float
        Sensor and controller period [s], each motor's limit [N].
    on_block : callable(Block)
        Called after the last tick of every block, in order.

    Raises
    ------
    SimulationError
        A non-finite reading or command, or the plant's own failure (a MuJoCo warning,
        a state beyond the divergence bound), naming the tick or step and the time.
    InputError
        A command that is not a real number (:func:`command_value`).
    """
    batched = noise.batched
    active = bool(controller.active)
    tick = controller.tick
    name = controller_name(controller)  # for a bad command's error
    f = force_limit_per_motor
    B = len(noise.rngs)
    lsb = noise.lsb
    for k0 in range(0, n, block_ticks):
        nb = min(block_ticks, n - k0)
        eps = noise.draw(nb)
        y_log = np.empty(eps.shape)
        u_log = np.zeros(eps.shape[:-1])
        for j in range(nb):
            k = k0 + j
            t = k * period_s
            x, y_true = plant.sample()
            if batched:
                y = y_true + eps[:, j] if lsb is None else quantise(y_true + eps[:, j], lsb)
                if not np.isfinite(y).all():
                    raise bad_reading(k, t)
                y_log[:, j] = y
            else:
                y = y_true + eps[j] if lsb is None else quantise(y_true + eps[j], lsb)
                if not math.isfinite(y[0] + y[1] + y[2]) or (y.size > 3 and not np.isfinite(y).all()):
                    raise bad_reading(k, t)
                y_log[j] = y
            if active:
                if batched:
                    u = np.asarray(tick(t, y, x), dtype=float)
                    if u.shape != (B,) or not np.all(np.isfinite(u)):
                        raise bad_command(None, k, t)
                    u_log[:, j] = u
                else:
                    u = command_value(tick(t, y, x), k, t, name)
                    if not math.isfinite(u):
                        raise bad_command(u, k, t)
                    u_log[j] = u
                plant.act(applied_force(u, f))
            else:
                plant.act(None)
            if k < n - 1:
                plant.advance()
        on_block(Block(k0=k0, k1=k0 + nb, y_meas=y_log, u_cmd=u_log))
