"""What the tire feels of the road: point contact or the tandem elliptical cam envelope.

The MuJoCo tire (:mod:`halfcar_mj.model`) is an affine actuator on the hub fed the road
height under the wheel; this module computes that height from the road surface.

Point tire (``tire_ellipse_length = 0``)
    The surface height under the wheel centre.

Enveloping tire (Schmeitz 2004; Schmeitz, Besselink & Jansen 2007, MF-Swift's tandem cam)
    Two rigid super-elliptical cams, ``|ξ/a_e|^c_e + |ζ/b_e|^c_e = 1``, l_s apart, rest
    on the road; each cam's lowest point is
    w(x) = max over |ξ| ≤ a_e of [h(x + ξ) − b_e·(1 − (1 − |ξ/a_e|^c_e)^(1/c_e))], and
    the effective height is w_eff(x) = (w(x − l_s/2) + w(x + l_s/2)) / 2 (no
    longitudinal force: the effective slope does not enter; l_s fixed at the static
    load's). The maximum is over a ξ grid finer than the road's
    (:data:`XI_PER_ROAD_STEP`); beyond the road's ends it continues flat.

Tire damping (``tire_damping`` c_t)
    The force 2·k_t·(z_r − z) + 2·c_t·(ż_r − ż) + F0 per axle: −2·c_t·ż from the
    actuator's velocity bias, the rest from its control ``z_r + (c_t/k_t)·ż_r``, ż_r the
    road's mean rate over the physics step.

The feed of a block of physics steps is computed before the block: no Python per step.
"""

from __future__ import annotations

import math
from typing import Callable

import numpy as np

from halfcar_mj.params import VehicleParams

__all__ = ["RoadInput", "cam_drop", "XI_PER_ROAD_STEP"]

#: ξ grid points per road step in the cam's maximum.
XI_PER_ROAD_STEP = 4
#: Positions per chunk of the cam maximum (bounds its temporary arrays).
_CHUNK = 4096
#: Basic curves kept for reuse (a block's stretch for each wheel, and the one before).
_CURVES_KEPT = 4
#: Largest basic curve kept [grid points]: a block of 10 s at 200 m/s on a 5 cm road grid.
_CURVE_MAX_POINTS = 170_000


def cam_drop(params: VehicleParams, xi: np.ndarray) -> np.ndarray:
    """Height of the cam's contour above its lowest point at offset ξ [m] (|ξ| ≤ a_e)."""
    a, b, c = params.tire_ellipse_length, params.tire_ellipse_height, params.tire_ellipse_order
    r = np.minimum(np.abs(np.asarray(xi, dtype=float)) / a, 1.0)
    return b * (1.0 - (1.0 - r ** c) ** (1.0 / c))


class RoadInput:
    """The road height a tire feels, from a road surface.

    Parameters
    ----------
    params : VehicleParams
        Its tire fields (``tire_ellipse_*``, ``tire_cam_separation``, ``tire_damping``,
        ``k_t``).
    surface : callable(ndarray) -> ndarray
        Road surface height [m] at world positions x [m] (the heightfield's own surface).
    x_range : (float, float)
        Where the surface is defined [m]; the envelope continues it flat beyond.
    road_step : float
        Spacing of the surface's vertices [m] (sets the cam's ξ grid).
    """

    def __init__(self, params: VehicleParams, surface: Callable[[np.ndarray], np.ndarray], *,
                 x_range: tuple[float, float], road_step: float) -> None:
        self.surface = surface
        self.x_lo, self.x_hi = float(x_range[0]), float(x_range[1])
        self.point = params.tire_ellipse_length == 0.0
        self.damping = params.tire_damping / params.k_t  # [s]: c_t/k_t
        if not self.point:
            a = params.tire_ellipse_length
            n = max(8, math.ceil(a / road_step * XI_PER_ROAD_STEP))
            self.xi = np.linspace(-a, a, 2 * n + 1)
            self.drop = cam_drop(params, self.xi)
            self.half_sep = 0.5 * params.tire_cam_separation
            self.grid_step = road_step / XI_PER_ROAD_STEP
        self._curves: list[tuple[int, np.ndarray, np.ndarray]] = []  # (first index, grid, w), newest first

    def cam(self, x: np.ndarray) -> np.ndarray:
        """Lowest point of one cam centred at x [m] (the basic curve w)."""
        x = np.asarray(x, dtype=float)
        out = np.empty(x.shape)
        flat_x, flat_out = x.reshape(-1), out.reshape(-1)
        for i in range(0, flat_x.size, _CHUNK):
            xc = flat_x[i: i + _CHUNK]
            q = np.clip(xc[:, None] + self.xi[None, :], self.x_lo, self.x_hi)
            flat_out[i: i + _CHUNK] = np.max(self.surface(q.reshape(-1)).reshape(q.shape) - self.drop, axis=1)
        return out

    def height(self, x: np.ndarray) -> np.ndarray:
        """Effective road height under wheel centres at x [m].

        The envelope: the basic curve w is evaluated on a grid of spacing
        road_step / XI_PER_ROAD_STEP anchored at the road's start (so a position gets
        the same value whichever block of a run asks for it) and interpolated
        linearly at x ∓ l_s/2.
        """
        if self.point:
            return self.surface(x)
        x = np.asarray(x, dtype=float)
        grid, w = self._basic_curve(*self._span(float(np.min(x)), float(np.max(x))))
        return 0.5 * (np.interp(x - self.half_sep, grid, w) + np.interp(x + self.half_sep, grid, w))

    def _span(self, x_min: float, x_max: float) -> tuple[int, int]:
        """The basic curve's grid indices that wheel centres in [x_min, x_max] need."""
        g = self.grid_step
        j0 = math.floor((x_min - self.half_sep - self.x_lo) / g) - 1
        j1 = math.ceil((x_max + self.half_sep - self.x_lo) / g) + 1
        return j0, j1

    def _basic_curve(self, j0: int, j1: int) -> tuple[np.ndarray, np.ndarray]:
        """The grid points j0 … j1 and w there, from the last curves computed when they cover it.

        A block of a run asks for the same stretch of road several times (the feed's
        midpoints and the two ends of each step, the ticks' heights) and for both wheels;
        the value at grid point j depends on j alone (the grid is anchored at the road's
        start, the maximum is taken point by point), so a slice of a wider curve is the
        curve itself, bit for bit, and np.interp between the same two points is too.
        """
        for c0, grid, w in self._curves:
            if c0 <= j0 and j1 - c0 < grid.size:
                return grid[j0 - c0: j1 - c0 + 1], w[j0 - c0: j1 - c0 + 1]
        grid = self.x_lo + self.grid_step * np.arange(j0, j1 + 1)
        w = self.cam(grid)
        if grid.size <= _CURVE_MAX_POINTS:  # a block's stretch; not a whole long road
            self._curves = ([(j0, grid, w)] + self._curves)[:_CURVES_KEPT]
        return grid, w

    def feed(self, x_mid: np.ndarray, step: float, dt: float) -> np.ndarray:
        """The tire actuator's control over physics steps whose midpoints are at x_mid [m].

        Each step moves the wheel by ``step`` [m] in ``dt`` [s]; the control is the
        height at the midpoint plus, with tire damping, (c_t/k_t) times the road's mean
        rate over the step, (w(x_mid + step/2) − w(x_mid − step/2)) / dt.
        """
        half = 0.5 * step
        if not self.point and self.damping != 0.0:  # one basic curve for the three heights below
            x = np.asarray(x_mid, dtype=float)
            self._basic_curve(*self._span(float(np.min(x)) - half, float(np.max(x)) + half))
        mid = self.height(x_mid)
        if self.damping == 0.0:
            return mid
        rate = (self.height(x_mid + half) - self.height(x_mid - half)) / dt
        return mid + self.damping * rate
