"""The thesis' linear half car: Eq 2.5–2.9 as a state space, with its output maps.

States (Eq 2.5), deviations from static equilibrium::

    x1 = z0f − zf          front wheel travel (tire deflection) [m]
    x2 = z0r − zr          rear wheel travel [m]
    x3 = zf − zs + a·θ     front suspension deflection [m]
    x4 = zr − zs − b·θ     rear suspension deflection [m]
    x5 = żf, x6 = żr       unsprung velocities [m/s]
    x7 = θ̇                 pitch rate [rad/s], θ > 0 nose-down
    x8 = żs                sprung (CG) velocity [m/s]

Input u: total rear motor force [N] (both motors), > 0 pushes the body up and the
rear wheels down. Disturbance w = [ż0f, ż0r]: road velocities under the wheels.

Two corrections/choices relative to the printed Eq 2.9, each switchable so the
validation can show its effect:

* Row 4 (ẋ4) uses −b·x7, as the Appendix F code does and as x4's definition
  requires (d/dt of −b·θ). The printed +b is a sign typo: ``variant="printed"``
  reproduces it, and a test shows that passive plant is unstable.
* ``coupling="thesis"`` keeps the +V_x·θ̇ term of the heave equation (Eq 2.1:
  M_s(z̈_s − V_x θ̇) = F_sf + F_sr) in row 8; ``coupling="physical"`` drops it: a car
  moving at constant speed along a road has no such term (docs/thesis.md; the MuJoCo linearisation shows it).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from halfcar_mj.errors import InputError, check_range
from halfcar_mj.params import WHEELS_PER_AXLE, VehicleParams
from halfcar_mj.sensors import MEASURED_CHANNELS
from halfcar_mj.states import STATE_NAMES

__all__ = [
    "Coupling",
    "Plant",
    "plant",
    "OUTPUT_NAMES",
    "MEASURED_OUTPUTS",
    "check_coupling",
]

Coupling = Literal["physical", "thesis"]
COUPLINGS: tuple[str, ...] = ("physical", "thesis")


#: Outputs available from :meth:`Plant.output`, with their SI unit.
OUTPUT_NAMES: dict[str, str] = {
    "sma": "m/s^2",  # sprung mass (CG) vertical acceleration z̈_s
    "pitch_acc": "rad/s^2",
    "unsprung_acc_front": "m/s^2",
    "unsprung_acc_rear": "m/s^2",
    "pitch_rate": "rad/s",
    "sprung_vel": "m/s",
    "susp_defl_front": "m",
    "susp_defl_rear": "m",
    "wheel_travel_front": "m",
    "wheel_travel_rear": "m",
    "tire_load_front": "N",  # dynamic load of the axle's two tires, 2·k_t·x1
    "tire_load_rear": "N",
    "force": "N",  # total rear motor force u
}

#: The measured outputs y of Eq 2.6, in order (the sensors' own list).
MEASURED_OUTPUTS: tuple[str, ...] = MEASURED_CHANNELS


def check_coupling(coupling: str) -> str:
    """Validate a ``coupling`` option."""
    if coupling not in COUPLINGS:
        raise InputError("coupling", coupling, f"one of {list(COUPLINGS)}")
    return coupling


@dataclass(frozen=True, eq=False)
class Plant:
    """Continuous linear half car ẋ = A x + B u + G w, y = C x + D u.

    Attributes
    ----------
    A : ndarray, shape (8, 8)
    B : ndarray, shape (8, 1)
        Total rear motor force [N] → state derivatives.
    G : ndarray, shape (8, 2)
        Road velocities [ż0f, ż0r] [m/s] → state derivatives (Eq 2.9: into x1, x2).
    C : ndarray, shape (3, 8)
    D : ndarray, shape (3, 1)
        Measured outputs y = [z̈_r, θ̇, z̈_s] (Eq 2.6).
    params : VehicleParams
    speed_mps : float
        Forward speed V_x [m/s]; sets the road delay and the thesis coupling term.
    coupling : {"physical", "thesis"}
    active : bool
        Active car (rear damping ``c_r_active``, motors fitted) or passive
        (``c_r_passive``; ``B`` is still returned but a passive run applies u = 0).
    variant : {"code", "printed"}
        Row 4 as in Appendix F (−b, correct) or as printed in Eq 2.9 (+b).
    """

    A: np.ndarray
    B: np.ndarray
    G: np.ndarray
    C: np.ndarray
    D: np.ndarray
    params: VehicleParams
    speed_mps: float
    coupling: str
    active: bool
    variant: str = "code"
    _rows: dict[str, tuple[np.ndarray, float]] = field(default_factory=dict, repr=False)

    @property
    def n_states(self) -> int:
        return self.A.shape[0]

    @property
    def delay_s(self) -> float:
        """Front → rear road delay τ = (a + b)/V_x [s]."""
        return self.params.wheelbase / self.speed_mps

    @property
    def c_r(self) -> float:
        """Rear damping per corner used in this plant [N·s/m]."""
        return self.params.c_r(active=self.active)

    def output(self, name: str) -> tuple[np.ndarray, float]:
        """Output map ``z = c @ x + d * u`` of the output ``name`` (a key of
        :data:`OUTPUT_NAMES`): c, shape (8,), and the feedthrough d from u [output unit / N]
        (no output has feedthrough from w).
        """
        try:
            c, d = self._rows[name]
        except KeyError:
            raise InputError("output", name, f"one of {list(OUTPUT_NAMES)}") from None
        return c.copy(), d

    def outputs(self, names: tuple[str, ...] | list[str], K: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Stacked output maps, optionally with the loop closed by u = −K x.

        Returns
        -------
        Cz : ndarray, shape (p, 8)
            ``C_z − D_z K`` when ``K`` is given.
        Dz : ndarray, shape (p, 1)
            Feedthrough from u (open loop), zeros when ``K`` is given.
        """
        rows = [self.output(n) for n in names]
        Cz = np.array([r[0] for r in rows])
        Dz = np.array([[r[1]] for r in rows])
        if K is None:
            return Cz, Dz
        Kr = np.asarray(K, dtype=float).reshape(1, -1)
        return Cz - Dz @ Kr, np.zeros_like(Dz)

    def closed_loop_A(self, K: np.ndarray | None) -> np.ndarray:
        """A − B K for u = −K x (``K`` shape (8,) or (1, 8)); A when ``K`` is None."""
        if K is None:
            return self.A.copy()
        return self.A - self.B @ np.asarray(K, dtype=float).reshape(1, -1)


def plant(
    params: VehicleParams,
    *,
    speed_mps: float = 40 / 3.6,
    coupling: str = "physical",
    active: bool = True,
    variant: Literal["code", "printed"] = "code",
) -> Plant:
    """Build the Eq 2.9 state space for a parameter set.

    Parameters
    ----------
    params : VehicleParams
    speed_mps : float, keyword-only
        Forward speed [m/s], > 0.
    coupling : {"physical", "thesis"}, keyword-only
        Whether row 8 carries the +V_x coefficient on x7 (Eq 2.1 as printed).
    active : bool, keyword-only
        Rear damping ``c_r_active`` (True) or ``c_r_passive`` (False).
    variant : {"code", "printed"}, keyword-only
        Row 4 column 7 as −b (Appendix F) or +b (Eq 2.9's sign typo, to show its effect).
    """
    V = check_range("speed", speed_mps, 0.0, 1e3, low_inclusive=False, unit="m/s")
    check_coupling(coupling)
    if variant not in ("code", "printed"):
        raise InputError("variant", variant, "one of ['code', 'printed']")
    p = params
    a, b = p.a, p.b
    mu = p.unsprung_mass  # per wheel; the axle equation is divided through by 2·m_u
    ms, I = p.sprung_mass, p.pitch_inertia
    ksf, ksr, kt = p.k_sf, p.k_sr, p.k_t
    cf = p.c_f
    cr = p.c_r(active=active)
    n = WHEELS_PER_AXLE
    row4_b = -b if variant == "code" else b
    vx = V if coupling == "thesis" else 0.0

    A = np.zeros((8, 8))
    A[0, 4] = -1.0
    A[1, 5] = -1.0
    A[2, [4, 6, 7]] = [1.0, a, -1.0]
    A[3, [5, 6, 7]] = [1.0, row4_b, -1.0]
    # Axle equations 2·m_u·z̈ = F_t − F_s, divided by 2·m_u (the factor 2 cancels).
    A[4, [0, 2, 4, 6, 7]] = [kt / mu, -ksf / mu, -cf / mu, -a * cf / mu, cf / mu]
    A[5, [1, 3, 5, 6, 7]] = [kt / mu, -ksr / mu, -cr / mu, b * cr / mu, cr / mu]
    # Pitch, θ > 0 nose-down: I θ̈ = −a·F_sf + b·F_sr (the code's A; Eq 2.1 prints the
    # opposite sign, which together with its sign convention is the same physics).
    A[6, [2, 3, 4, 5, 6, 7]] = [
        -n * ksf * a / I,
        n * ksr * b / I,
        -n * cf * a / I,
        n * cr * b / I,
        -n * (a**2 * cf + b**2 * cr) / I,
        n * (cf * a - cr * b) / I,
    ]
    A[7, [2, 3, 4, 5, 6, 7]] = [
        n * ksf / ms,
        n * ksr / ms,
        n * cf / ms,
        n * cr / ms,
        n * (cf * a - cr * b) / ms + vx,
        -n * (cf + cr) / ms,
    ]
    B = np.zeros((8, 1))
    B[5, 0] = -1.0 / (n * mu)
    B[6, 0] = b / I
    B[7, 0] = 1.0 / ms
    G = np.zeros((8, 2))
    G[0, 0] = 1.0
    G[1, 1] = 1.0

    rows: dict[str, tuple[np.ndarray, float]] = {}

    def unit(i: int, scale: float = 1.0) -> np.ndarray:
        e = np.zeros(8)
        e[i] = scale
        return e

    rows["sma"] = (A[7].copy(), float(B[7, 0]))
    rows["pitch_acc"] = (A[6].copy(), float(B[6, 0]))
    rows["unsprung_acc_front"] = (A[4].copy(), float(B[4, 0]))
    rows["unsprung_acc_rear"] = (A[5].copy(), float(B[5, 0]))
    for i, name in enumerate(STATE_NAMES):
        rows[name] = (unit(i), 0.0)
    rows["tire_load_front"] = (unit(0, n * kt), 0.0)
    rows["tire_load_rear"] = (unit(1, n * kt), 0.0)
    rows["force"] = (np.zeros(8), 1.0)

    C = np.array([rows[k][0] for k in MEASURED_OUTPUTS])
    D = np.array([[rows[k][1]] for k in MEASURED_OUTPUTS])
    return Plant(
        A=A, B=B, G=G, C=C, D=D, params=p, speed_mps=V, coupling=coupling,
        active=active, variant=variant, _rows=rows,
    )
