"""A controller of one's own for ``halfcar-mj score``: the tick protocol and nothing else.

    halfcar-mj score path/to/leaky_skyhook.py:LeakySkyhook --quick --out runs/my-card

A sky-hook on the rear body point: its vertical velocity estimated from the readings
(a leaky integral of the body's heave acceleration plus b × the pitch rate, θ > 0
nose-down), the force opposing it. Built once per run with the car it is built for
(``params``: halfcar_mj.params.VehicleParams) and the controller period ``dt`` [s].
"""


class LeakySkyhook:
    """u = −gain · v_rear, v_rear = (leaky ∫ z̈_s dt) + b · θ̇."""

    def __init__(self, params=None, dt=0.01, gain=1500.0, leak=0.98):
        self.dt, self.gain, self.leak = dt, gain, leak
        self.b = params.b if params is not None else 1.5  # CG to rear axle [m]
        self.reset()

    def reset(self):
        self.v = 0.0

    def tick(self, t, y, x_true):
        """y = [rear unsprung acc. [m/s²], pitch rate [rad/s], heave acc. [m/s²]]; x_true
        is for oracle controllers only. Returns the total rear force [N]."""
        self.v = self.leak * self.v + y[2] * self.dt
        return float(-self.gain * (self.v + self.b * y[1]))
