"""The MuJoCo half car: ``mjcf/`` compiled with the numbers of a VehicleParams.

``mjcf/halfcar.xml`` and ``mjcf/scene.xml`` give the structure (bodies, joints,
tendons, motors, sensors, the road heightfield); every physical number is set here
through :class:`mujoco.MjSpec` from :class:`~halfcar_mj.params.VehicleParams`, and
:func:`compiled_values` reads them back for the test that checks they are exactly the
parameters. Spring preloads make the keyframe ``static`` (every joint at 0, flat road)
an equilibrium.

Tires. Each axle's tire is an affine actuator on the hub's vertical slide with force
``F0 + 2·k_t·(z_road − z_hub)``, ``z_road`` the heightfield under the wheel
(:func:`road_surface_height`: its float32 samples interpolated as MuJoCo's triangles
are) fed as the actuator's control every physics step. ``contact`` (default) clamps the
force to [0, ∞): the wheel leaves the road when the tire would pull. ``linear`` leaves
it unclamped: the linear model's bilateral tire.

MuJoCo's own geom–heightfield contact was tried first and rejected: it holds the static
load, but driving it is erratic for every tread shape and collision option (as
google-deepmind/mujoco issues 236, 689 and 2883 describe). A unilateral tire on the
heightfield's own surface gives the exact stiffness and lift-off without that noise.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import struct
from dataclasses import dataclass
from functools import cached_property, lru_cache
from importlib import resources
from typing import NamedTuple

import mujoco
import numpy as np

from halfcar_mj.errors import InputError, check_range
from halfcar_mj.params import WHEELS_PER_AXLE, VehicleParams
from halfcar_mj.suspension import damper_slopes
from halfcar_mj.tire import RoadInput
from halfcar_mj.timing import PHYSICS_DT_S

__all__ = [
    "ModelOptions",
    "CarIndex",
    "HalfCar",
    "build",
    "compiled_values",
    "mjcf_text",
    "road_surface_height",
    "road_input",
    "MOTOR_ACTUATORS",
    "road_asset",
    "TIRES",
    "ROAD_ASSET",
    "StateMap",
    "state_rows",
    "with_road",
]

TIRES: tuple[str, ...] = ("contact", "linear")
#: The heightfield file the scene names (mjcf/scene.xml), given as a spec asset.
ROAD_ASSET = "road.bin"
#: Road samples per chunk of the heightfield's preparation.
_CHUNK = 65536
#: The MJCF files, package data of ``halfcar_mj.mjcf`` (the repository's ``mjcf/``).
_MJCF_PACKAGE = "halfcar_mj.mjcf"

# Design geometry of the MJCF (heights above the road at static equilibrium). These
# place the bodies; with the struts attached at CG height (Eq 2.2) they do not enter the
# vertical dynamics, which is why they are not vehicle parameters.
_CG_HEIGHT = 0.55  # m, chassis frame origin = CG
_HUB_HEIGHT = 0.30  # m, hub centre (wheel radius, visual)


@dataclass(frozen=True, kw_only=True)
class ModelOptions:
    """Modelling choices of the MuJoCo car that are not vehicle parameters.

    Attributes
    ----------
    tire : {"contact", "linear"}
    timestep : float
        Physics step [s].
    integrator : str
        MuJoCo integrator name. ``implicitfast`` integrates the strut dampers implicitly;
        the fastest mode (wheel hop) is far inside the springs' explicit stability limit.
    """

    tire: str = "contact"
    timestep: float = PHYSICS_DT_S
    integrator: str = "implicitfast"

    def __post_init__(self) -> None:
        if self.tire not in TIRES:
            raise InputError("tire", self.tire, f"one of {list(TIRES)}")
        check_range("timestep", self.timestep, 0.0, 0.01, low_inclusive=False, unit="s")
        if self.integrator not in ("implicitfast", "implicit", "Euler", "RK4"):
            raise InputError("integrator", self.integrator, "one of ['implicitfast', 'implicit', 'Euler', 'RK4']")


@dataclass(frozen=True)
class CarIndex:
    """Addresses in qpos/qvel (equal here: slide and hinge joints only), ctrl and sensordata."""

    carrier: int
    heave: int
    pitch: int
    hub_f: int
    hub_r: int
    act_l: int
    act_r: int
    tire_f: int
    tire_r: int
    acc_cg_z: int
    gyro_y: int
    acc_hub_r_z: int
    acc_hub_f_z: int
    true_acc_cg_z: int
    strut_f: int
    strut_r: int
    f_motor_l: int
    f_motor_r: int
    f_tire_f: int
    f_tire_r: int
    acc_body_f: int = -1
    acc_body_r: int = -1
    acc_seat_d: int = -1
    acc_seat_r: int = -1
    pitch_acc: int = -1
    strut_vel_f: int = -1
    strut_vel_r: int = -1
    #: The motor envelope's actuators that take the pair's total command (empty without
    #: an envelope) and the sensor addresses of every envelope actuator's force.
    envelope_cmd: tuple[int, ...] = ()
    f_motor_extra: tuple[int, ...] = ()

    @classmethod
    def of(cls, m: mujoco.MjModel) -> "CarIndex":
        """The addresses in a compiled half car."""

        def dof(name: str) -> int:
            return int(m.jnt_dofadr[m.joint(name).id])

        def sens(name: str, axis: int = 0) -> int:
            return int(m.sensor_adr[m.sensor(name).id]) + axis

        return cls(
            carrier=dof("carrier_x"), heave=dof("heave"), pitch=dof("pitch"),
            hub_f=dof("hub_front_z"), hub_r=dof("hub_rear_z"),
            act_l=m.actuator("motor_rear_left").id, act_r=m.actuator("motor_rear_right").id,
            tire_f=m.actuator("tire_front").id, tire_r=m.actuator("tire_rear").id,
            acc_cg_z=sens("acc_cg", 2), gyro_y=sens("gyro_cg", 1), acc_hub_r_z=sens("acc_hub_rear", 2),
            acc_hub_f_z=sens("acc_hub_front", 2),
            true_acc_cg_z=sens("true_acc_cg", 2),
            strut_f=sens("strut_length_front"), strut_r=sens("strut_length_rear"),
            f_motor_l=sens("force_motor_left"), f_motor_r=sens("force_motor_right"),
            f_tire_f=sens("force_tire_front"), f_tire_r=sens("force_tire_rear"),
            acc_body_f=sens("acc_body_front", 2), acc_body_r=sens("acc_body_rear", 2),
            acc_seat_d=sens("acc_seat_driver", 2), acc_seat_r=sens("acc_seat_rear", 2),
            pitch_acc=sens("angacc_cg", 1), strut_vel_f=sens("strut_vel_front"), strut_vel_r=sens("strut_vel_rear"),
            envelope_cmd=tuple(m.actuator(n).id for n in MOTOR_ACTUATORS[2:4] if _has(m, mujoco.mjtObj.mjOBJ_ACTUATOR, n)),
            f_motor_extra=tuple(sens(f"force_{n}") for n in MOTOR_ACTUATORS[2:]
                                if _has(m, mujoco.mjtObj.mjOBJ_SENSOR, f"force_{n}")),
        )


def _has(m: mujoco.MjModel, objtype: mujoco.mjtObj, name: str) -> bool:
    return mujoco.mj_name2id(m, objtype, name) >= 0


@dataclass(frozen=True, eq=False)
class HalfCar:
    """A compiled half car with the indices the simulator needs.

    Attributes
    ----------
    model : mujoco.MjModel
    params : VehicleParams
    options : ModelOptions
    speed_mps : float
        Forward speed the carrier servo holds [m/s].
    active : bool
        Whether the rear damper is the active car's.
    x_cg0 : float
        World x of the CG at t = 0 [m] (rear wheel at x = 0).
    qpos0 : ndarray, shape (nq,)
        Static equilibrium on a flat road at height 0 (the ``static`` keyframe).
    xml : str (property)
        The compiled model as MJCF text, written when first read; the road heightfield is
        the file it names, :data:`ROAD_ASSET`.
    road_asset : bytes (property)
        That file's content: ``MjSpec.from_string(xml, assets={ROAD_ASSET: car.road_asset})``
        rebuilds the model to the precision of MuJoCo's XML writer.
    index : CarIndex
        Addresses of the joints, actuators and sensors.
    strut0 : ndarray, shape (2,)
        Strut (tendon) lengths at the static keyframe [m], front and rear: x3 = x4 = 0.
    """

    model: mujoco.MjModel
    params: VehicleParams
    options: ModelOptions
    speed_mps: float
    active: bool
    x_cg0: float
    qpos0: np.ndarray
    index: CarIndex
    strut0: np.ndarray

    @cached_property
    def xml(self) -> str:
        # The spec build() compiled, made again from what the model holds of the road
        # (its samples, the heightfield's size and the geom's position, float64 as they
        # were set) and of the keyframe, with the builtin textures MuJoCo's writer needs.
        m = self.model
        hid, gid, kid = m.hfield("road").id, m.geom("road").id, m.key("static").id
        spec = _car_spec(self.params, self.road_asset, m.hfield_size[hid].tolist(), m.geom_pos[gid].tolist(),
                         active=self.active, opt=self.options)
        spec.compile()  # as build(): compiled once before the keyframe is added
        _static_key(spec, qpos=m.key_qpos[kid], qvel=m.key_qvel[kid], ctrl=m.key_ctrl[kid],
                    act=m.key_act[kid] if m.na else None)
        return spec.to_xml()

    @property
    def road_asset(self) -> bytes:
        """The heightfield file :data:`ROAD_ASSET` of this model (MuJoCo's binary format).

        Built from the compiled model's own samples, the same bytes as the asset it was
        compiled from (rows and values are copied unchanged), so it is not kept beside it.
        """
        m = self.model
        hid = m.hfield("road").id
        nrow, ncol = int(m.hfield_nrow[hid]), int(m.hfield_ncol[hid])
        adr = int(m.hfield_adr[hid])
        data = np.ascontiguousarray(m.hfield_data[adr: adr + nrow * ncol], dtype=np.float32)
        return b"".join([struct.pack("<ii", nrow, ncol), memoryview(data).cast("B")])  # one copy

    @cached_property
    def state_map(self) -> "StateMap":
        """What :func:`state_rows` reads of this car."""
        ix = self.index
        return StateMap(hub_f=ix.hub_f, hub_r=ix.hub_r, strut_f=ix.strut_f, strut_r=ix.strut_r, pitch=ix.pitch,
                        heave=ix.heave, acc_hub_r_z=ix.acc_hub_r_z, gyro_y=ix.gyro_y, acc_cg_z=ix.acc_cg_z,
                        acc_hub_f_z=ix.acc_hub_f_z, strut0_f=float(self.strut0[0]), strut0_r=float(self.strut0[1]),
                        gravity=float(self.params.gravity))

    # Index helpers (qpos and dof addresses coincide for slide/hinge joints here).
    def qadr(self, joint: str) -> int:
        return int(self.model.jnt_qposadr[self.model.joint(joint).id])

    def dadr(self, joint: str) -> int:
        return int(self.model.jnt_dofadr[self.model.joint(joint).id])


class StateMap(NamedTuple):
    """Where the thesis' states and readings are in MuJoCo's qpos, qvel and sensordata."""

    hub_f: int
    hub_r: int
    strut_f: int
    strut_r: int
    pitch: int
    heave: int
    acc_hub_r_z: int
    gyro_y: int
    acc_cg_z: int
    acc_hub_f_z: int
    strut0_f: float  #: [m] the struts' static lengths (x3 = x4 = 0)
    strut0_r: float
    gravity: float  #: [m/s²]


def state_rows(sm, qpos, qvel, sens, z0, x, y):
    """The states x1 … x8 (Eq 2.5) and the true readings of MuJoCo state rows, in place.

    x1, x2 = road height − hub displacement; x3, x4 = strut compression from the static
    length (the true, nonlinear deflection); velocities from qvel. The readings are
    y = [z̈_r, θ̇, z̈_s] (the accelerometers' specific force less g:
    :func:`halfcar_mj.sensors.vertical_accel_from_specific_force`) and, with the
    ride-height preset's six columns, [z̈_f, x3, x4] after them.

    Parameters
    ----------
    sm : StateMap
    qpos, qvel, sens : ndarray, shape (n, nq), (n, nv), (n, nsensordata)
    z0 : ndarray, shape (n, 2)
        [m] The road heights under the wheels.
    x : ndarray, shape (n, 8)
    y : ndarray, shape (n, 3) or (n, 6)
    """
    g = sm.gravity
    for r in range(x.shape[0]):
        x[r, 0] = z0[r, 0] - qpos[r, sm.hub_f]
        x[r, 1] = z0[r, 1] - qpos[r, sm.hub_r]
        x[r, 2] = sm.strut0_f - sens[r, sm.strut_f]
        x[r, 3] = sm.strut0_r - sens[r, sm.strut_r]
        x[r, 4] = qvel[r, sm.hub_f]
        x[r, 5] = qvel[r, sm.hub_r]
        x[r, 6] = qvel[r, sm.pitch]
        x[r, 7] = qvel[r, sm.heave]
        y[r, 0] = sens[r, sm.acc_hub_r_z] - g
        y[r, 1] = sens[r, sm.gyro_y]
        y[r, 2] = sens[r, sm.acc_cg_z] - g
        if y.shape[1] == 6:
            y[r, 3] = sens[r, sm.acc_hub_f_z] - g
            y[r, 4] = x[r, 2]
            y[r, 5] = x[r, 3]


def with_road(car: HalfCar, road_x: np.ndarray, road_h: np.ndarray, *, in_place: bool = False) -> HalfCar | None:
    """``car`` on another road of its road's grid, without compiling: its model (a copy, or
    with ``in_place`` the model itself) with the road written where MuJoCo's compiler puts
    it (the heightfield, the road geom's position, size, box and radius as
    ``mjCGeom::Compile`` computes them), every array what :func:`build` compiles (a test
    checks them all). None for another grid."""
    m = car.model
    hid, gid = m.hfield("road").id, m.geom("road").id
    x, h = np.asarray(road_x, dtype=float), np.asarray(road_h, dtype=float)
    if int(m.hfield_nrow[hid]) != 2 or int(m.hfield_ncol[hid]) != h.size or x.size != h.size:
        return None
    asset, h_min, span = road_asset(h)
    size, pos = _hfield(x, h_min, span)
    if size[0] != m.hfield_size[hid][0] or pos[0] != m.geom_pos[gid][0]:
        return None
    if not in_place:
        m = copy.copy(m)
    adr = int(m.hfield_adr[hid])
    m.hfield_data[adr: adr + 2 * h.size] = np.frombuffer(asset, dtype=np.float32, offset=8)
    s0, s1, s2, s3 = size
    m.hfield_size[hid] = size
    m.geom_pos[gid] = pos
    m.geom_size[gid] = (s0, s1, 0.25 * s2 + 0.5 * s3)
    m.geom_aabb[gid] = ((s0 + -s0) / 2, (s1 + -s1) / 2, (s2 + -s3) / 2, (s0 - -s0) / 2, (s1 - -s1) / 2,
                        (s2 - -s3) / 2)
    m.geom_rbound[gid] = math.sqrt(s0 * s0 + s1 * s1 + max(s2 * s2, s3 * s3))
    return dataclasses.replace(car, model=m)  # a new HalfCar: its cached MJCF is made anew


def road_asset(h: np.ndarray) -> tuple[bytes, float, float]:
    """The road heightfield as MuJoCo's binary hfield file, and its base and elevation scale.

    The file is (int32 nrow, int32 ncol, float32 data[nrow·ncol]): two identical rows of the
    profile normalised to [0, 1] (MuJoCo scales them by ``size[2]`` and adds the geom's
    height). Returns the bytes, the lowest road height h_min [m] and the range span [m]
    (at least 1e-6: a flat road still needs a positive scale).
    """
    h_min, h_max = float(np.min(h)), float(np.max(h))
    span = max(h_max - h_min, 1e-6)
    n = int(np.asarray(h).size)
    out = bytearray(8 + 8 * n)
    out[:8] = struct.pack("<ii", 2, n)
    row = np.frombuffer(out, dtype=np.float32, count=n, offset=8)
    for i in range(0, n, _CHUNK):  # chunks: no float64 copy of a long road beside it
        row[i: i + _CHUNK] = ((h[i: i + _CHUNK] - h_min) / span).astype(np.float32)
    out[8 + 4 * n:] = out[8: 8 + 4 * n]  # the second row
    return bytes(out), h_min, span


def _hfield(x: np.ndarray, h_min: float, span: float) -> tuple[list[float], list[float]]:
    """The road heightfield's size and its geom's position, so that vertex i sits at
    world (x_i, h_i).

    MuJoCo spreads ``ncol`` vertices evenly over [−size0, size0] about the geom's
    position and scales the normalised data [0, 1] by size2.
    """
    dx = float(x[1] - x[0])
    for i in range(0, x.size - 1, _CHUNK):  # chunks: no temporaries the size of a long road
        if not np.allclose(np.diff(x[i: i + _CHUNK + 1]), dx, rtol=1e-9, atol=1e-12):
            raise InputError("road", "non-uniform grid", "a uniform profile grid")
    half = 0.5 * (x[-1] - x[0])
    return [half, 1.0, span, 0.1], [float(x[0]) + half, 0.0, h_min]


def build(
    params: VehicleParams,
    road_x: np.ndarray,
    road_h: np.ndarray,
    *,
    speed_mps: float,
    active: bool,
    options: ModelOptions | None = None,
) -> HalfCar:
    """Compile the half car over a road profile.

    Parameters
    ----------
    params : VehicleParams
    road_x, road_h : ndarray, shape (n,)
        Uniform road profile [m] (``halfcar_mj.road.profile``); the rear wheel starts
        at world x = 0, the front wheel at x = a + b.
    speed_mps : float, keyword-only
        Forward speed [m/s].
    active : bool, keyword-only
        Rear damper of the active car (``c_r_active``, motors fitted) or the passive
        one (``c_r_passive``).
    options : ModelOptions, keyword-only
    """
    opt = options or ModelOptions()
    V = check_range("speed", speed_mps, 0.0, 200.0, low_inclusive=False, unit="m/s")
    x = np.asarray(road_x, dtype=float)
    h = np.asarray(road_h, dtype=float)
    asset, h_min, span = road_asset(h)
    hfield_size, road_pos = _hfield(x, h_min, span)
    spec = _car_spec(params, asset, hfield_size, road_pos, active=active, opt=opt)
    # The builtin textures (the skybox, the asphalt) flat and 1 × 1 for the compilation
    # that only sizes the keyframe, flat at their sizes for the last one, and their
    # pixels painted in: generating them is most of a compilation's time.
    textures = _flat_textures(spec)
    model = spec.compile()
    qvel = [0.0] * model.nv
    qvel[int(model.jnt_dofadr[model.joint("carrier_x").id])] = V
    act = None
    if model.na:
        act = np.zeros(model.na)
        act[_latched_acts(model)] = 1.0
    _static_key(spec, qpos=np.zeros(model.nq), qvel=qvel, ctrl=np.zeros(model.nu), act=act)
    del model  # before the next compile: one heightfield copy at a time
    for tex, width, height in textures:
        tex.width, tex.height = width, height
    model = spec.compile()
    _paint_textures(model)
    return HalfCar(
        model=model, params=params, options=opt, speed_mps=V, active=active,
        x_cg0=params.b, qpos0=np.zeros(model.nq), index=CarIndex.of(model),
        strut0=_static_strut_lengths(model),
    )


def _car_spec(p: VehicleParams, asset: bytes, hfield_size: list[float], road_pos: list[float], *, active: bool,
              opt: ModelOptions) -> mujoco.MjSpec:
    """The spec of the car ``p`` over the road heightfield ``asset`` (placed by
    ``hfield_size`` and ``road_pos``, :func:`_hfield`), without its keyframe
    (:func:`_static_key`): what :func:`build` compiles and :attr:`HalfCar.xml` writes."""
    strut_load = dict(zip(("front", "rear"), p.static_strut_load()))
    tire_load = dict(zip(("front", "rear"), p.static_axle_load()))
    spec = _spec({ROAD_ASSET: asset})
    spec.option.timestep = opt.timestep
    spec.option.integrator = getattr(mujoco.mjtIntegrator, f"mjINT_{opt.integrator.upper()}")
    spec.option.gravity = [0.0, 0.0, -p.gravity]

    # Chassis: sprung mass and pitch inertia at the CG. Roll and yaw inertias do not
    # enter the planar motion; they are set equal to I_yy only to keep the body valid.
    ch = spec.body("chassis")
    ch.mass = p.sprung_mass
    ch.inertia = [p.pitch_inertia] * 3
    spec.site("strut_top_front").pos = [p.a, 0.0, 0.0]
    spec.site("strut_top_rear").pos = [-p.b, 0.0, 0.0]
    spec.site("seat_driver").pos = [p.driver_seat_x, 0.0, 0.0]
    spec.site("seat_rear").pos = [p.rear_seat_x, 0.0, 0.0]
    mu_axle = WHEELS_PER_AXLE * p.unsprung_mass
    k_tire = WHEELS_PER_AXLE * p.k_t
    for end, x_axle in (("front", p.a), ("rear", -p.b)):
        hub = spec.body(f"hub_{end}")
        hub.pos = [x_axle, 0.0, _HUB_HEIGHT]
        hub.mass = mu_axle
        hub.inertia = [1e-2] * 3  # slide joint only: rotational inertia never used
        k_s = WHEELS_PER_AXLE * (p.k_sf if end == "front" else p.k_sr)
        c_s = WHEELS_PER_AXLE * (p.c_f if end == "front" else p.c_r(active=active))
        ten = spec.tendon(f"susp_{end}")
        ten.stiffness = [k_s, 0.0, 0.0]
        # The strut's own damping: the linear coefficient, or with nonlinear dampers the
        # compression low-speed slope, to which _add_dampers adds one-sided ramps.
        ten.damping = [c_s if _damper_neutral(p) else WHEELS_PER_AXLE * damper_slopes(p, c_s / WHEELS_PER_AXLE)[2],
                       0.0, 0.0]
        # Compressed by its static load at the design length.
        free_len = (_CG_HEIGHT - _HUB_HEIGHT) + strut_load[end] / k_s
        ten.springlength = [free_len, free_len]
        tire = spec.actuator(f"tire_{end}")
        tire.gainprm[0] = k_tire
        tire.biasprm[0] = tire_load[end]
        tire.biasprm[1] = -k_tire
        # Tire damping: -2·c_t·ż_hub here; the road's +2·c_t·ż_road comes with the feed
        # (halfcar_mj.tire.feed: ctrl = z_road + (c_t/k_t)·ż_road).
        tire.biasprm[2] = -WHEELS_PER_AXLE * p.tire_damping
        if opt.tire == "contact":
            tire.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
            tire.forcerange = [0.0, 1e9]  # the road can push, never pull
        else:
            tire.forcelimited = mujoco.mjtLimited.mjLIMITED_FALSE

    for name in ("motor_rear_left", "motor_rear_right"):
        act = spec.actuator(name)
        act.ctrlrange = [-p.motor_force_max, p.motor_force_max]
        act.forcerange = [-p.motor_force_max, p.motor_force_max]
        if p.motor_time_constant > 0.0:
            _lag(act, p.motor_time_constant)
    _add_stops(spec, p)
    _add_dampers(spec, p, active=active)
    _add_motor_envelope(spec, p)

    spec.body("carrier").pos = [p.b, 0.0, 0.0]  # rear wheel at world x = 0 (HalfCar.x_cg0)
    spec.hfield("road").size = hfield_size
    spec.geom("road").pos = road_pos
    return spec


def _static_key(spec: mujoco.MjSpec, *, qpos, qvel, ctrl, act) -> None:
    """Add the keyframe ``static`` (``act`` None: the model has no activations)."""
    key = spec.add_key()
    key.name = "static"
    key.qpos = [float(v) for v in qpos]
    key.qvel = [float(v) for v in qvel]
    key.ctrl = [float(v) for v in ctrl]
    if act is not None:
        key.act = [float(v) for v in act]


#: Strut length at static equilibrium [m]: the strut runs vertically from the chassis
#: attachment at CG height to the hub centre (the keyframe ``static``; HalfCar.strut0).
_STRUT0 = _CG_HEIGHT - _HUB_HEIGHT
#: Names of the actuators that make up the rear motors' force (the motors themselves first).
MOTOR_ACTUATORS = ("motor_rear_left", "motor_rear_right", "motor_envelope_up", "motor_envelope_down",
                   "motor_overspeed_up", "motor_overspeed_down")


def _latched_acts(m: mujoco.MjModel) -> list[int]:
    """Activation addresses of the ramps whose unit activation is latched (:func:`_ramp`)."""
    return [int(m.actuator_actadr[i]) for i in range(m.nu)
            if m.actuator_dyntype[i] == mujoco.mjtDyn.mjDYN_INTEGRATOR
            and m.actuator_gaintype[i] == mujoco.mjtGain.mjGAIN_AFFINE]


def _lag(act, tau: float) -> None:
    """First-order lag of an actuator's force behind its control (exact discretisation)."""
    act.dyntype = mujoco.mjtDyn.mjDYN_FILTEREXACT
    act.dynprm[0] = tau


def _ramp(spec: mujoco.MjSpec, name: str, tendon: str, b0: float, b1: float, b2: float, *, pushes: bool) -> None:
    """An affine actuator on a strut, F = b0 + b1·L + b2·dL/dt, clamped to one sign.

    ``pushes``: the force range is [0, ∞) (it can only lengthen the strut), else (−∞, 0].
    A sum of such ramps composes a piecewise-linear characteristic; where a ramp's
    affine force has the other sign it is clamped to exactly zero and MuJoCo leaves it
    out of the implicit integrator's derivatives, so an element that is not engaged
    changes nothing.
    """
    a = spec.add_actuator()
    a.name = name
    a.trntype = mujoco.mjtTrn.mjTRN_TENDON
    a.target = tendon
    if b2 <= 0.0:
        a.gaintype = mujoco.mjtGain.mjGAIN_FIXED
        a.gainprm[0] = 0.0
        a.biastype = mujoco.mjtBias.mjBIAS_AFFINE
        a.biasprm[0], a.biasprm[1], a.biasprm[2] = b0, b1, b2
    else:
        # MuJoCo's compiler drops a positive velocity bias (it would be negative
        # damping on its own), but a ramp that takes damping away beyond a knee needs
        # one. The same affine force as a gain, (b0 + b1·L + b2·v)·act, times a latched
        # unit activation: an integrator whose control is held at 0 and whose keyframe
        # value is 1 (:func:`_latched_acts`), so act stays exactly 1 in every step and
        # rollout.
        a.gaintype = mujoco.mjtGain.mjGAIN_AFFINE
        a.gainprm[0], a.gainprm[1], a.gainprm[2] = b0, b1, b2
        a.biastype = mujoco.mjtBias.mjBIAS_NONE
        a.dyntype = mujoco.mjtDyn.mjDYN_INTEGRATOR
        a.actlimited = mujoco.mjtLimited.mjLIMITED_TRUE
        a.actrange = [0.0, 1.0]
        a.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
        a.ctrlrange = [0.0, 1e-300]  # held at 0 (a zero-width range is refused)
    if b2 <= 0.0:
        a.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE
    a.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
    a.forcerange = [0.0, _UNBOUNDED] if pushes else [-_UNBOUNDED, 0.0]
    a.group = 4


#: Soft-constraint reference of the struts' solid limits (time constant [s], damping
#: ratio): the stiffest MuJoCo recommends at the 1 ms step (twice the step), critically
#: damped, so the constraint's own softness lets a strut pass its limit by millimetres
#: under the largest loads (tests/test_realistic_car.py measures it).
STOP_SOLREF = (0.002, 1.0)
#: Impedance of those limits (dmin, dmax, width [m], midpoint, power): near 1, so the
#: constraint is nearly hard (MuJoCo's default 0.9-0.95 lets a 700 kN load through).
STOP_SOLIMP = (0.99, 0.999, 0.001, 0.5, 2.0)
#: A force range's open end [N] (MuJoCo needs a number).
_UNBOUNDED = 1e12


def _add_stops(spec: mujoco.MjSpec, p: VehicleParams) -> None:
    """Bump and rebound stops on both struts (:func:`halfcar_mj.suspension.stop_force`).

    Per stop, MuJoCo's muscle passive force (``biastype="muscle"``, no activation:
    F0·0.5·x² up to x = 1, then linear) gives the progressive part, with x the stop's
    compression over its travel and F0 = (k1 − k0)·T, and an affine ramp gives k0·s and the
    damping. The muscle's length is ± the strut length, its range [0, 1] mapped to
    ``lengthrange`` [len_c − T, len_c] (``lmax`` = 3 puts the knee at the end of travel).
    """
    n = WHEELS_PER_AXLE
    for end in ("front", "rear"):
        tendon = f"susp_{end}"
        # Solid at the end of either stop's travel: the strut's length limit.
        ten = spec.tendon(tendon)
        ten.limited = mujoco.mjtLimited.mjLIMITED_TRUE
        ten.range = [_STRUT0 - p.bump_stop_clearance - p.bump_stop_travel,
                     _STRUT0 + p.rebound_stop_clearance + p.rebound_stop_travel]
        ten.solref_limit = list(STOP_SOLREF)
        ten.solimp_limit = list(STOP_SOLIMP)
        for stop, gear in (("bump", -1.0), ("rebound", 1.0)):
            clearance = getattr(p, f"{stop}_stop_clearance")
            T = getattr(p, f"{stop}_stop_travel")
            k0 = n * getattr(p, f"{stop}_stop_rate")
            k1 = n * getattr(p, f"{stop}_stop_rate_end")
            c = n * getattr(p, f"{stop}_stop_damping")
            # Strut length at contact; the muscle's length there (gear · length).
            L_c = _STRUT0 - clearance if stop == "bump" else _STRUT0 + clearance
            len_c = gear * L_c
            if k1 > k0:
                a = spec.add_actuator()
                a.name = f"{stop}_stop_{end}_progressive"
                a.trntype = mujoco.mjtTrn.mjTRN_TENDON
                a.target = tendon
                a.gear[0] = gear
                a.dyntype = mujoco.mjtDyn.mjDYN_NONE
                a.gaintype = mujoco.mjtGain.mjGAIN_MUSCLE
                a.biastype = mujoco.mjtBias.mjBIAS_MUSCLE
                # range0, range1, F0, scale, lmin, lmax, vmax, fpmax, fvmax
                prm = [0.0, 1.0, (k1 - k0) * T, 1.0, 0.5, 3.0, 1.0, 1.0, 1.4]
                for i, v in enumerate(prm):
                    a.gainprm[i] = v
                    a.biasprm[i] = v
                a.lengthrange = [len_c - T, len_c]
                a.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
                a.ctrlrange = [0.0, 1.0]  # held at 0: passive force only
                a.group = 4
            # k0·s + c·ds/dt: bump s = L_c − L (pushes), rebound s = L − L_c (pulls).
            _ramp(spec, f"{stop}_stop_{end}_linear", tendon, k0 * L_c, -k0, -c, pushes=stop == "bump")


def _damper_neutral(p: VehicleParams) -> bool:
    return p.damper_rebound_ratio == 1.0 and p.damper_high_speed_ratio == 1.0


def _add_dampers(spec: mujoco.MjSpec, p: VehicleParams, *, active: bool) -> None:
    """Asymmetric, digressive dampers (:func:`halfcar_mj.suspension.damper_force`).

    The strut's linear damping carries the compression low-speed slope; three ramps add
    the rebound low-speed difference (active for v > 0) and the two knees (v > v_k,
    v < −v_k). A ramp −Δ·(v − v_knee) active on one side of its knee has the sign
    −Δ·side there, which fixes its one-sided force range. Neutral dampers add nothing.
    """
    if _damper_neutral(p):
        return
    n = WHEELS_PER_AXLE
    vk = p.damper_knee_velocity
    for end in ("front", "rear"):
        c = p.c_f if end == "front" else p.c_r(active=active)
        reb_lo, reb_hi, comp_lo, comp_hi = (n * x for x in damper_slopes(p, c))
        tendon = f"susp_{end}"
        for name, delta, v_knee, side in (("rebound", reb_lo - comp_lo, 0.0, 1.0),
                                          ("rebound_knee", reb_hi - reb_lo, vk, 1.0),
                                          ("compression_knee", comp_hi - comp_lo, -vk, -1.0)):
            if delta == 0.0:
                continue
            _ramp(spec, f"damper_{end}_{name}", tendon, delta * v_knee, 0.0, -delta, pushes=-delta * side > 0.0)


def _add_motor_envelope(spec: mujoco.MjSpec, p: VehicleParams) -> None:
    """The motors' force-velocity envelope (:func:`halfcar_mj.suspension.motor_envelope`).

    Per axle (both motors get the same command: one force F_a = 2·F_max, one back-EMF slope
    2·c_e), with u the pair's lagged command force (the envelope actuators have the same lag
    and get the total command)::

        up:         min(0,  F_a − 2c_e·v − u)     cuts the motoring force for v > 0
        down:       max(0, −F_a − 2c_e·v − u)     likewise for v < 0
        overspeed:  max(0, 2c_e·v − 2F_a), min(0, 2c_e·v + 2F_a)   holds it at ∓F_a

    Total: clamp(u, max(−F_a, −F_a − 2c_e v), min(F_a, F_a − 2c_e v)) for every v.
    """
    if p.motor_back_emf == 0.0:
        return
    n = WHEELS_PER_AXLE
    F, ce = n * p.motor_force_max, n * p.motor_back_emf
    for name, b0, pushes in (("motor_envelope_up", F, False), ("motor_envelope_down", -F, True)):
        a = spec.add_actuator()
        a.name = name
        a.trntype = mujoco.mjtTrn.mjTRN_TENDON
        a.target = "susp_rear"
        a.gaintype = mujoco.mjtGain.mjGAIN_FIXED
        a.gainprm[0] = -1.0
        a.biastype = mujoco.mjtBias.mjBIAS_AFFINE
        a.biasprm[0], a.biasprm[1], a.biasprm[2] = b0, 0.0, -ce
        a.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
        a.ctrlrange = [-F, F]
        a.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
        a.forcerange = [0.0, _UNBOUNDED] if pushes else [-_UNBOUNDED, 0.0]
        if p.motor_time_constant > 0.0:
            _lag(a, p.motor_time_constant)
    _ramp(spec, "motor_overspeed_up", "susp_rear", -2.0 * F, 0.0, ce, pushes=True)
    _ramp(spec, "motor_overspeed_down", "susp_rear", 2.0 * F, 0.0, ce, pushes=False)
    for name in MOTOR_ACTUATORS[2:]:
        sensor = spec.add_sensor()
        sensor.name = f"force_{name}"
        sensor.type = mujoco.mjtSensor.mjSENS_ACTUATORFRC
        sensor.objtype = mujoco.mjtObj.mjOBJ_ACTUATOR
        sensor.objname = name


@lru_cache(maxsize=None)
def mjcf_text(name: str) -> str:
    """The text of one of the package's MJCF files (``scene.xml``, ``halfcar.xml``)."""
    return resources.files(_MJCF_PACKAGE).joinpath(name).read_text(encoding="utf-8")


def _spec(assets: dict[str, bytes]) -> mujoco.MjSpec:
    """A fresh spec of the scene, its include read from the package data, the road asset given."""
    return mujoco.MjSpec.from_string(mjcf_text("scene.xml"),
                                     include={"halfcar.xml": mjcf_text("halfcar.xml").encode("utf-8")},
                                     assets=assets)


@lru_cache(maxsize=None)
def _builtin_pixels() -> np.ndarray:
    """The texture pixels (``MjModel.tex_data``) of the package's scene, as MuJoCo's
    compiler generates them from their builtin patterns: made once per process from one
    compilation of :func:`_spec` over a flat road (read-only)."""
    pixels = _spec({ROAD_ASSET: road_asset(np.zeros(2))[0]}).compile().tex_data.copy()
    pixels.flags.writeable = False
    return pixels


def _flat_textures(spec: mujoco.MjSpec) -> list[tuple[mujoco.MjsTexture, int, int]]:
    """Make every builtin texture of a :func:`_spec` spec flat and 1 × 1 pixel: generated
    in no time (the 512² gradient skybox is ~95 % of a compilation). Returns those
    textures with their own widths and heights, to be set back before the compilation
    whose textures count (:func:`_paint_textures`)."""
    out = []
    for tex in spec.textures:
        if tex.builtin != mujoco.mjtBuiltin.mjBUILTIN_NONE:
            out.append((tex, tex.width, tex.height))
            tex.builtin = mujoco.mjtBuiltin.mjBUILTIN_FLAT
            tex.width = tex.height = 1
    return out


def _paint_textures(m: mujoco.MjModel) -> None:
    """Give a model compiled from a :func:`_flat_textures` spec its builtin textures'
    pixels (:func:`_builtin_pixels`): then it is the model the spec compiles to, every
    array the same bytes (tests/test_mujoco_model.py)."""
    pixels = _builtin_pixels()
    if m.tex_data.shape != pixels.shape:  # the scene's textures are the package's own
        raise RuntimeError(f"texture data of {m.tex_data.size} bytes, the scene's have {pixels.size}")
    m.tex_data[:] = pixels


def _static_strut_lengths(m: mujoco.MjModel) -> np.ndarray:
    """Strut (tendon) lengths at the ``static`` keyframe [m], shape (2,) front, rear."""
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key("static").id)
    mujoco.mj_kinematics(m, d)
    mujoco.mj_tendon(m, d)
    lengths = np.array([d.ten_length[m.tendon("susp_front").id], d.ten_length[m.tendon("susp_rear").id]])
    lengths.flags.writeable = False
    return lengths


def compiled_values(car: HalfCar) -> dict[str, float]:
    """Physical numbers read back from the compiled model (for the parameter test)."""
    m = car.model
    out = {
        "sprung_mass": float(m.body_mass[m.body("chassis").id]),
        "pitch_inertia": float(m.body_inertia[m.body("chassis").id][1]),
        "a": float(m.site_pos[m.site("strut_top_front").id][0]),
        "b": float(-m.site_pos[m.site("strut_top_rear").id][0]),
        "hub_front_x": float(m.body_pos[m.body("hub_front").id][0]),
        "hub_rear_x": float(-m.body_pos[m.body("hub_rear").id][0]),
        "k_s_front_axle": float(m.tendon_stiffness[m.tendon("susp_front").id]),
        "k_s_rear_axle": float(m.tendon_stiffness[m.tendon("susp_rear").id]),
        "c_front_axle": float(m.tendon_damping[m.tendon("susp_front").id]),
        "c_rear_axle": float(m.tendon_damping[m.tendon("susp_rear").id]),
        "motor_force_max": float(m.actuator_forcerange[m.actuator("motor_rear_left").id][1]),
        "motor_ctrl_max": float(m.actuator_ctrlrange[m.actuator("motor_rear_right").id][1]),
        "gravity": float(-m.opt.gravity[2]),
    }
    for end in ("front", "rear"):
        aid = m.actuator(f"tire_{end}").id
        out[f"unsprung_{end}_axle"] = float(m.body_mass[m.body(f"hub_{end}").id])
        out[f"k_t_{end}_axle"] = float(m.actuator_gainprm[aid][0])
        out[f"k_t_{end}_axle_bias"] = float(-m.actuator_biasprm[aid][1])
        out[f"tire_{end}_static_load"] = float(m.actuator_biasprm[aid][0])
    return out


def road_surface_height(car: HalfCar, x_world: np.ndarray) -> np.ndarray:
    """Height [m] of the compiled road heightfield along its centre line at ``x_world`` [m].

    The heightfield's own float32 samples, linearly interpolated (the surface of MuJoCo's
    triangles on a field constant across y): the road the MuJoCo tires are fed.
    InputError for a position off the heightfield.
    """
    m = car.model
    hid = m.hfield("road").id
    gid = m.geom("road").id
    ncol = int(m.hfield_ncol[hid])
    size = m.hfield_size[hid]
    x0 = float(m.geom_pos[gid][0]) - float(size[0])
    xq = np.asarray(x_world, dtype=float)
    if xq.size == 0:
        return np.zeros(xq.shape)
    x_lo, x_hi = float(np.min(xq)), float(np.max(xq))
    x_end = x0 + 2.0 * float(size[0])
    if x_lo < x0 - 1e-9 or x_hi > x_end + 1e-9:
        bad = xq[(xq < x0 - 1e-9) | (xq > x_end + 1e-9)].flat[0]
        raise InputError("road position", float(bad), f"a position on the heightfield, [{x0:g}, {x_end:g}] m")
    # Only the samples around the positions asked for (a block of a run covers a few
    # metres of a road that may be 100 km long): the same sample positions and values
    # as the whole row, so np.interp gives the same numbers.
    step = 2.0 * float(size[0]) / (ncol - 1)
    i_lo = max(0, int((x_lo - x0) / step) - 2)
    i_hi = min(ncol, int((x_hi - x0) / step) + 3)
    xs = x0 + 2.0 * float(size[0]) * np.arange(i_lo, i_hi) / (ncol - 1)
    row = np.asarray(m.hfield_data[m.hfield_adr[hid] + i_lo: m.hfield_adr[hid] + i_hi], dtype=np.float64)
    return float(m.geom_pos[gid][2]) + float(size[2]) * np.interp(xq, xs, row)


def road_input(car: HalfCar) -> RoadInput:
    """The road height the car's tires feel (:class:`halfcar_mj.tire.RoadInput`) over its heightfield."""
    m = car.model
    hid = m.hfield("road").id
    size = m.hfield_size[hid]
    x0 = float(m.geom_pos[m.geom("road").id][0]) - float(size[0])
    step = 2.0 * float(size[0]) / (int(m.hfield_ncol[hid]) - 1)
    return RoadInput(car.params, lambda xq: road_surface_height(car, xq), x_range=(x0, x0 + 2.0 * float(size[0])),
                     road_step=step)
