"""Vehicle parameters of the half car: one frozen dataclass, two published sets, TOML.

The thesis publishes two parameter sets that disagree (``docs/thesis.md``):

``thesis_code``
    The MATLAB code of Appendix F: total mass M = 1500 kg, sprung mass
    M_s = M − 4·m_u = 1316 kg, k_sr = 20074 N/m, c_f = 1000 N·s/m, rear damper
    50 N·s/m when the motors are fitted, passive rear damper c_r = c_f.
``thesis_table``
    Table 2.1: "vehicle mass" 1600 kg, k_sr = 20000 N/m, c = 1100 N·s/m. Read like Appendix
    F's M (total, minus four unsprung masses): M_s = 1600 − 4·46 = 1416 kg (Reconstructed).
    No active rear damping is given ("close to zero"): the code's 50 N·s/m (Reconstructed).

Stiffnesses and dampings are per corner, the unsprung mass per wheel: the axle carries two
of each (``docs/conventions.md``). Every vehicle number lives here; the MJCF and the linear
plant are built from it.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import os
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from halfcar_mj.errors import InputError, check_range, oneline, path_name, show, show_path
from halfcar_mj.userfile import read_regular

__all__ = ["VehicleParams", "NAMED_SETS", "named", "load", "from_toml", "WHEELS_PER_AXLE", "MAX_PARAMS_FILE_BYTES",
           "field_names", "allowed_fields", "describe", "ELEMENTS", "with_element", "without_stops"]

#: The half car's axle stands for two wheels (two tires, two springs, two rear motors).
WHEELS_PER_AXLE = 2
#: Largest parameter file [bytes] (1 MiB), refused before it is read (a full one is ~300 B).
MAX_PARAMS_FILE_BYTES = 2**20


def _f(unit: str, low: float, high: float, doc: str, *, low_inclusive: bool = False, default: float | None = None) -> Any:
    """A VehicleParams field; with a ``default`` a parameter file may leave it out."""
    meta = {"unit": unit, "low": low, "high": high, "low_inclusive": low_inclusive, "doc": doc}
    if default is None:
        return field(metadata=meta)
    return field(default=default, metadata=meta)


@dataclass(frozen=True, kw_only=True)
class VehicleParams:
    """Physical parameters of the half car (SI units).

    Each field's metadata carries ``unit``, the allowed interval (``low``, ``high``,
    ``low_inclusive``) and ``doc``. Construction validates every field, so an instance
    is always physically meaningful.
    """

    sprung_mass: float = _f("kg", 0.0, 1e5, "Sprung (body) mass M_s.")
    unsprung_mass: float = _f("kg", 0.0, 1e4, "Unsprung mass m_u of one wheel (an axle carries two).")
    a: float = _f("m", 0.0, 10.0, "Distance from the CG to the front axle.")
    b: float = _f("m", 0.0, 10.0, "Distance from the CG to the rear axle.")
    pitch_inertia: float = _f("kg*m^2", 0.0, 1e6, "Pitch moment of inertia I_yy of the sprung mass about the CG.")
    k_sf: float = _f("N/m", 0.0, 1e8, "Front suspension spring stiffness, per corner.")
    k_sr: float = _f("N/m", 0.0, 1e8, "Rear suspension spring stiffness, per corner.")
    c_f: float = _f("N*s/m", 0.0, 1e6, "Front damping coefficient, per corner.", low_inclusive=True)
    c_r_passive: float = _f("N*s/m", 0.0, 1e6, "Rear damping per corner of the passive car (damper fitted).", low_inclusive=True)
    c_r_active: float = _f("N*s/m", 0.0, 1e6, "Rear damping per corner when the linear motors are fitted.", low_inclusive=True)
    k_t: float = _f("N/m", 0.0, 1e9, "Vertical tire stiffness, per tire.")
    motor_force_max: float = _f("N", 0.0, 1e6, "Force limit of one rear linear motor (two at the rear).")
    gravity: float = _f("m/s^2", 0.0, 100.0, "Gravitational acceleration.", low_inclusive=True)
    # ---- Where the occupants sit (for the seat accelerations of the comfort metrics).
    driver_seat_x: float = _f(
        "m", -10.0, 10.0,
        "Driver's seat position forward of the CG (negative: behind it). -0.1 m: the front H-point of a "
        "mid-size sedan sits about 1.3 m behind the front axle (a = 1.2 m here).", low_inclusive=True, default=-0.1)
    rear_seat_x: float = _f(
        "m", -10.0, 10.0,
        "Rear passenger's seat position forward of the CG. -0.95 m: 0.85 m (a typical couple distance) "
        "behind the driver's.", low_inclusive=True, default=-0.95)
    # ---- Bump and rebound stops (present in every set). Per corner. The characteristic
    # (halfcar_mj.suspension.stop_force) is fitted to the ADAMS/Car example jounce-bumper
    # table that Project Chrono ships as its default spring stop
    # (src/chrono/utils/ChForceFunctors.cpp, SpringForce::enable_stops: 1.0, 2.5, 4.5,
    # 7.5, 12.5 kN at 10-50 mm, then 112.5 kN more over 10 mm: solid); ours gives 1.3,
    # 3.2, 5.7, 8.8, 12.5 kN at 10-50 mm and a hard limit of the strut at 50 mm.
    bump_stop_clearance: float = _f(
        "m", 0.0, 1.0,
        "Strut compression from static at which the bump stop is reached. 0.08 m: beyond the thesis' 0.05 m "
        "design limit (Section 7.2), within the 70-100 mm of jounce travel typical of a mid-size car "
        "(Reimpell, Stoll & Betzler, The Automotive Chassis, 2nd ed., 2001, Ch. 5). The linear model has "
        "no stops: a linear run beyond it is flagged in its summary.", default=0.08)
    bump_stop_travel: float = _f(
        "m", 0.0, 0.5,
        "Compression of the elastomer bump stop over which its stiffness rises linearly from "
        "bump_stop_rate to bump_stop_rate_end; at its end the stop is solid (a hard limit of the strut). "
        "0.05 m (the ADAMS/Car table, near-rigid beyond 50 mm).", default=0.05)
    bump_stop_rate: float = _f("N/m", 0.0, 1e8, "Bump-stop stiffness at first contact, per corner.", default=1.0e5)
    bump_stop_rate_end: float = _f(
        "N/m", 0.0, 1e9, "Bump-stop stiffness at the end of its travel, per corner (>= bump_stop_rate).",
        default=4.0e5)
    bump_stop_damping: float = _f(
        "N*s/m", 0.0, 1e6,
        "Damping of the bump stop while it is compressed, per corner; it never makes the stop pull. "
        "500 N*s/m: a loss factor of about 0.15 (polyurethane elastomers) at 10 Hz on the stop's "
        "mid-travel stiffness, an estimate (the ADAMS/Car table has none).", low_inclusive=True, default=500.0)
    rebound_stop_clearance: float = _f(
        "m", 0.0, 1.0,
        "Strut extension from static at which the rebound stop is reached (0.08 m; source as the bump stop).",
        default=0.08)
    rebound_stop_travel: float = _f(
        "m", 0.0, 0.5, "As bump_stop_travel, for the rebound stop (Chrono uses the same table for both).",
        default=0.05)
    rebound_stop_rate: float = _f("N/m", 0.0, 1e8, "Rebound-stop stiffness at first contact, per corner.",
                                  default=1.0e5)
    rebound_stop_rate_end: float = _f(
        "N/m", 0.0, 1e9, "Rebound-stop stiffness at the end of its travel, per corner (>= rebound_stop_rate).",
        default=4.0e5)
    rebound_stop_damping: float = _f(
        "N*s/m", 0.0, 1e6, "Damping of the rebound stop while it is compressed, per corner (as the bump stop).",
        low_inclusive=True, default=500.0)
    # ---- Nonlinear dampers (neutral: linear). The shape applies to each axle's coefficient
    # (c_f, c_r_passive / c_r_active), the mean of the rebound and compression slopes.
    damper_rebound_ratio: float = _f(
        "1", 0.0, 10.0,
        "Rebound / compression ratio of the dampers' low-speed slopes (1: symmetric, today's car).",
        default=1.0)
    damper_knee_velocity: float = _f(
        "m/s", 0.0, 10.0,
        "Strut velocity (either direction) beyond which the dampers' slope is damper_high_speed_ratio "
        "times the low-speed slope (digressive valve blow-off).", default=0.1)
    damper_high_speed_ratio: float = _f(
        "1", 0.0, 10.0,
        "High-speed / low-speed slope of the dampers beyond the knee (1: no knee, today's car; < 1 digressive).",
        low_inclusive=True, default=1.0)
    # ---- Actuator dynamics (neutral: ideal force source).
    motor_time_constant: float = _f(
        "s", 0.0, 1.0,
        "Time constant of the first-order lag from commanded to produced motor force (0: ideal, "
        "today's car).", low_inclusive=True, default=0.0)
    motor_back_emf: float = _f(
        "N*s/m", 0.0, 1e6,
        "Back-EMF slope of one motor's force-velocity envelope: the force available in the motoring "
        "direction falls by this much per m/s of strut velocity, reaching 0 at motor_force_max / motor_back_emf "
        "(0: no envelope, today's car).", low_inclusive=True, default=0.0)
    # ---- Tire (neutral: point contact, no damping). Per tire.
    tire_damping: float = _f(
        "N*s/m", 0.0, 1e6, "Vertical tire damping, per tire (0: today's car).", low_inclusive=True, default=0.0)
    tire_ellipse_length: float = _f(
        "m", 0.0, 2.0,
        "Half-length a_e of the tandem elliptical cams that envelop the road (Schmeitz 2004); 0: point "
        "tire (today's car).", low_inclusive=True, default=0.0)
    tire_ellipse_height: float = _f(
        "m", 0.0, 2.0, "Half-height b_e of the elliptical cams.", default=0.3)
    tire_ellipse_order: float = _f(
        "1", 1.0, 10.0, "Exponent c_e of the super-ellipse (|x/a_e|^c_e + |z/b_e|^c_e = 1).", default=2.0)
    tire_cam_separation: float = _f(
        "m", 0.0, 2.0, "Distance l_s between the two cams of the tandem.", low_inclusive=True, default=0.0)
    # ---- Sensors as they are (neutral: Table 3.1 white noise only).
    sensor_acc_bias: float = _f(
        "m/s^2", 0.0, 10.0,
        "Standard deviation of an accelerometer's turn-on bias (drawn once per run and sensor).",
        low_inclusive=True, default=0.0)
    sensor_acc_bias_walk: float = _f(
        "m/s^2/sqrt(s)", 0.0, 10.0, "Intensity of an accelerometer's bias random walk.",
        low_inclusive=True, default=0.0)
    sensor_acc_lsb: float = _f(
        "m/s^2", 0.0, 10.0, "Quantisation step of the accelerometers (0: none).", low_inclusive=True, default=0.0)
    sensor_gyro_bias: float = _f(
        "rad/s", 0.0, 1.0, "Standard deviation of the gyro's turn-on bias.", low_inclusive=True, default=0.0)
    sensor_gyro_bias_walk: float = _f(
        "rad/s/sqrt(s)", 0.0, 1.0, "Intensity of the gyro's bias random walk.", low_inclusive=True, default=0.0)
    sensor_gyro_lsb: float = _f(
        "rad/s", 0.0, 1.0, "Quantisation step of the gyro (0: none).", low_inclusive=True, default=0.0)
    sensor_filter_cutoff: float = _f(
        "Hz", 0.0, 1e4,
        "Cut-off of the sensors' anti-aliasing low-pass filter (second-order Butterworth at the physics "
        "rate); 0: none.", low_inclusive=True, default=0.0)
    sensor_latency: float = _f(
        "s", 0.0, 0.1, "Delay from the sensing instant to the controller's reading (whole physics steps).",
        low_inclusive=True, default=0.0)

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            m = f.metadata
            check_range(
                f.name,
                getattr(self, f.name),
                m["low"],
                m["high"],
                low_inclusive=m["low_inclusive"],
                unit=m["unit"],
            )
            # Store plain floats so equality, hashing and JSON are uniform.
            object.__setattr__(self, f.name, float(getattr(self, f.name)))
        for stop in ("bump", "rebound"):
            k0, k1 = getattr(self, f"{stop}_stop_rate"), getattr(self, f"{stop}_stop_rate_end")
            if k1 < k0:
                raise InputError(f"{stop}_stop_rate_end", k1, f">= {stop}_stop_rate = {k0:g} N/m (a progressive stop)")

    # ----------------------------------------------------------------- derived
    @property
    def wheelbase(self) -> float:
        """Wheelbase a + b [m]."""
        return self.a + self.b

    @property
    def total_mass(self) -> float:
        """Sprung plus four unsprung masses [kg]."""
        return self.sprung_mass + 2 * WHEELS_PER_AXLE * self.unsprung_mass

    def c_r(self, *, active: bool) -> float:
        """Rear damping per corner [N·s/m] for the active or the passive car."""
        return self.c_r_active if active else self.c_r_passive

    @property
    def total_force_max(self) -> float:
        """Total rear actuator force limit, both motors [N]."""
        return WHEELS_PER_AXLE * self.motor_force_max

    def static_strut_load(self) -> tuple[float, float]:
        """Static load of the front and rear axle's struts (both corners) [N]: M_s·g in the ratio b : a."""
        l = self.wheelbase
        g = self.gravity
        return (self.sprung_mass * g * self.b / l, self.sprung_mass * g * self.a / l)

    def static_axle_load(self) -> tuple[float, float]:
        """Static tire load of the front and rear axle (both tires) [N]: the strut loads
        (:meth:`static_strut_load`) plus each axle's own two unsprung masses."""
        wu = WHEELS_PER_AXLE * self.unsprung_mass * self.gravity
        front, rear = self.static_strut_load()
        return (front + wu, rear + wu)

    def replace(self, **changes: float) -> "VehicleParams":
        """Copy with some fields changed (validated again)."""
        unknown = set(changes) - {f.name for f in dataclasses.fields(self)}
        if unknown:
            name = sorted(unknown)[0]
            raise InputError(name, changes[name], allowed_fields(name))
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, float]:
        """Field name → value [SI]."""
        return dataclasses.asdict(self)


def field_names() -> list[str]:
    """Names of the VehicleParams fields, in declaration order."""
    return [f.name for f in dataclasses.fields(VehicleParams)]


def allowed_fields(key: object, *, extra: tuple[str, ...] = ()) -> str:
    """What a message allows for an unknown field name: the closest fields, not all 40.

    The full list is ``mjcf/README.md``'s table (and :func:`describe`).
    """
    names = field_names() + list(extra)
    close = difflib.get_close_matches(str(key), names, n=3, cutoff=0.5)
    hint = f" (closest: {', '.join(close)})" if close else ""
    return f"a VehicleParams field{' or ' + ', '.join(repr(e) for e in extra) if extra else ''}{hint}; the fields are listed in mjcf/README.md"


_M_U = 46.0  # Table 2.1 and Appendix F agree: 46 kg per wheel.

#: The published sets. Provenance per number in the module docstring.
NAMED_SETS: dict[str, VehicleParams] = {
    "thesis_code": VehicleParams(
        sprung_mass=1500.0 - 4 * _M_U,  # Appendix F: M_s = M - 2*mf - 2*mr
        unsprung_mass=_M_U,
        a=1.2,
        b=1.5,
        pitch_inertia=2000.0,
        k_sf=15000.0,
        k_sr=20074.0,
        c_f=1000.0,
        c_r_passive=1000.0,  # passive: rear damper fitted, c_r = c_f (docs/thesis.md)
        c_r_active=50.0,  # Appendix F: cr = 50
        k_t=180000.0,
        motor_force_max=2150.0,
        gravity=9.81,
    ),
    "thesis_table": VehicleParams(
        sprung_mass=1600.0 - 4 * _M_U,  # Table 2.1 "vehicle mass" read as total (Reconstructed)
        unsprung_mass=_M_U,
        a=1.2,
        b=1.5,
        pitch_inertia=2000.0,
        k_sf=15000.0,
        k_sr=20000.0,
        c_f=1100.0,
        c_r_passive=1100.0,
        c_r_active=50.0,  # not in Table 2.1: the code's value (Reconstructed)
        k_t=180000.0,
        motor_force_max=2150.0,
        gravity=9.81,
    ),
}


#: ``realistic``: the thesis car's masses, geometry, springs and damping levels (the
#: ``thesis_code`` numbers), with typical mid-size-sedan values for every element the
#: linear model lacks. Sources per value in ``docs/car.md``.
NAMED_SETS["realistic"] = NAMED_SETS["thesis_code"].replace(
    # Dampers: rebound/compression 1.4/0.6 of the linear coefficient (ratio 2.33; Chrono's
    # Jeep Cherokee damper 2.1-3.0, Dixon's 2-3:1), digressive as the bilinear fit to
    # Chrono's BMW E90 strut c·v/(1 + 1.3·v): knee 0.13 m/s, high-speed slope 0.33.
    damper_rebound_ratio=7.0 / 3.0,
    damper_knee_velocity=0.13,
    damper_high_speed_ratio=0.33,
    # Tubular PM motor: 2 ms force lag (an estimate within the 1-5 ms electrical time
    # constants of tubular motors), no-load speed 3.1 m/s (Thrust Tube TB3810 at 320 V,
    # 101.6 V per m/s: a tentative datasheet reading), so 2150 N / 3.1 m/s.
    motor_time_constant=0.002,
    motor_back_emf=2150.0 / 3.1,
    # Tire: TNO MF-Swift 205/60R15 (TNO_car205_60R15.tir): VERTICAL_DAMPING 500 N*s/m;
    # ellipse a_e = 1.4634·R0, b_e = 0.9551·R0 (R0 = 0.3135 m), order 1.5257; cam
    # separation 0.8328 × the contact length at the static rear tire load (0.129 m).
    tire_damping=500.0,
    tire_ellipse_length=1.4634 * 0.3135,
    tire_ellipse_height=0.9551 * 0.3135,
    tire_ellipse_order=1.5257,
    tire_cam_separation=0.8328 * 0.129,
    # Sensors: consumer MEMS IMU (LSM6DSV / BMI088 class): residual bias after a
    # start-up calibration 2 mg and 0.05 deg/s (estimates), bias walks of 0.1 mg/sqrt(h)
    # and 0.03 deg/s/sqrt(h), 0.122 mg and 4.375 mdps LSB (LSM6DSV at ±4 g, ±125 dps),
    # a 40 Hz anti-aliasing low-pass (0.4 × the 100 Hz sampling rate; BMI088 accelerometer
    # at ODR 100 Hz, normal mode), 1 ms transfer latency.
    sensor_acc_bias=0.002 * 9.81,
    sensor_acc_bias_walk=1e-4 * 9.81 / 60.0,
    sensor_acc_lsb=0.122e-3 * 9.81,
    sensor_gyro_bias=math.radians(0.05),
    sensor_gyro_bias_walk=math.radians(0.03) / 60.0,
    sensor_gyro_lsb=math.radians(4.375e-3),
    sensor_filter_cutoff=40.0,
    sensor_latency=0.001,
)


#: The elements a real car adds to the linear model, as groups of VehicleParams fields
#: (docs/car.md). Stops are in every set; the others are neutral in the thesis sets.
ELEMENTS: dict[str, tuple[str, ...]] = {
    "stops": tuple(f"{s}_stop_{k}" for s in ("bump", "rebound")
                   for k in ("clearance", "travel", "rate", "rate_end", "damping")),
    "dampers": ("damper_rebound_ratio", "damper_knee_velocity", "damper_high_speed_ratio"),
    "actuator": ("motor_time_constant", "motor_back_emf"),
    "tire": ("tire_damping", "tire_ellipse_length", "tire_ellipse_height", "tire_ellipse_order",
             "tire_cam_separation"),
    "sensors": ("sensor_acc_bias", "sensor_acc_bias_walk", "sensor_acc_lsb", "sensor_gyro_bias",
                "sensor_gyro_bias_walk", "sensor_gyro_lsb", "sensor_filter_cutoff", "sensor_latency"),
}


def with_element(base: VehicleParams, element: str, source: VehicleParams | None = None) -> VehicleParams:
    """``base`` with one element's fields taken from ``source`` (default: the ``realistic`` set)."""
    if element not in ELEMENTS:
        raise InputError("element", element, f"one of {list(ELEMENTS)}")
    src = source or NAMED_SETS["realistic"]
    return base.replace(**{f: getattr(src, f) for f in ELEMENTS[element]})


def without_stops(base: VehicleParams) -> VehicleParams:
    """``base`` with its stops moved out of reach (0.19 m clearances: the struts' length limit
    keeps 1 cm of strut), for the study's "what do the stops change" column."""
    return base.replace(bump_stop_clearance=0.19, rebound_stop_clearance=0.19)


def named(name: str) -> VehicleParams:
    """Return a published parameter set by name (``thesis_code`` or ``thesis_table``)."""
    try:
        return NAMED_SETS[name]
    except KeyError:
        raise InputError("params", name, f"one of {sorted(NAMED_SETS)} or a .toml file") from None


def _read_params_bytes(path: str | Path) -> bytes:
    """The bytes of a parameter file; InputError ``params`` for what cannot be one.

    The type is checked before opening (a FIFO would block); at most
    ``MAX_PARAMS_FILE_BYTES + 1`` bytes are read, so a huge or growing file is refused unread.
    """
    allowed = f"a readable TOML file of at most {MAX_PARAMS_FILE_BYTES // 2**20} MiB"
    return read_regular(path, MAX_PARAMS_FILE_BYTES,
                        lambda reason: InputError("params", show_path(str(path)), f"{allowed} ({reason})"))


_TOML_POSITION = re.compile(r"\s*\(at line (\d+), column (\d+)\)\s*$|\s*\(at end of document\)\s*$")


def _toml_error(name: str, text: str, exc: Exception) -> InputError:
    """InputError for text tomllib refused, naming the line where the error says it is.

    Python 3.11-3.13 put the position only in the message ("(at line 3, column 5)");
    3.14 adds ``lineno``. Errors other than TOMLDecodeError (an integer over Python's
    4300-digit limit, nesting beyond the recursion limit) carry no position.
    """
    msg = str(exc) if isinstance(exc, ValueError) else "nesting too deep"
    m = _TOML_POSITION.search(msg)
    line = getattr(exc, "lineno", None) or (int(m.group(1)) if m and m.group(1) else None)
    if line is None and m:  # "at end of document"
        line = text.count("\n") + 1
    if line is None and isinstance(exc, ValueError) and "digits" in msg:
        digits = re.search(r"[0-9_]{4300,}", text)
        line = text.count("\n", 0, digits.start()) + 1 if digits else None
    reason = oneline(_TOML_POSITION.sub("", msg), 80)
    if line is None:
        return InputError(name, "unparsable text", f"valid TOML ({reason})")
    source = text.split("\n")[line - 1] if line <= text.count("\n") + 1 else ""
    return InputError(f"{name} line {line}", show(source.strip()), f"valid TOML ({reason})")


def _toml_key_line(text: str, key: str) -> int | None:
    """Line of the top-level definition of ``key`` in TOML text, or None if not found.

    A top-level key is written before the first table header, as ``key =``,
    ``"key" =``, ``'key' =`` or a dotted ``key.sub =``; or it is a table ``[key]``.
    Keys spelled with escapes are not found (the message then names the key only).
    """
    q = re.escape(key)
    spelled = rf"(?:{q}|\"{q}\"|'{q}')"
    assign = re.compile(rf"[ \t]*{spelled}[ \t]*[=.]")
    header = re.compile(rf"[ \t]*\[\[?[ \t]*{spelled}[ \t]*[\].]")
    in_root = True
    for number, line in enumerate(text.split("\n"), 1):
        if in_root and assign.match(line):
            return number
        if header.match(line):
            return number
        if line.lstrip().startswith("["):
            in_root = False
    return None


def _number(parameter: str, value: Any, f: dataclasses.Field) -> float:
    """A field's value from a file: a finite real number in the field's range.

    :func:`check_range` (refusing bools, strings, arrays, tables, dates, nan, inf), with the
    value clipped in the message and ints beyond the float range refused (OverflowError).
    """
    m = f.metadata
    bounds = dict(low_inclusive=m["low_inclusive"], unit=m["unit"])
    probe = value
    if isinstance(value, int) and not isinstance(value, bool):
        try:
            float(value)
        except OverflowError:
            probe = math.inf  # out of every range: check_range words the allowed text
    try:
        return check_range(parameter, probe, m["low"], m["high"], **bounds)
    except InputError as exc:
        raise InputError(parameter, show(value), exc.allowed) from None


def from_toml(path: str | Path) -> VehicleParams:
    """Load parameters from a TOML file: the VehicleParams fields as top-level keys in SI
    units; with ``base = "thesis_code"`` (or another named set) only the keys that differ.

    At most :data:`MAX_PARAMS_FILE_BYTES` of UTF-8 (a BOM is dropped). Bad input is a one-line
    InputError: ``params`` naming the path (missing, unreadable, not a regular file, too
    large), or ``params file PATH [line N] [key 'KEY']`` (not UTF-8, invalid TOML, unknown or
    missing key, unknown ``base``, a value not a finite real number in range).
    """
    if not isinstance(path, (str, os.PathLike)):  # os.stat would take an int as a descriptor
        raise InputError("params", show(path), "a path to a .toml file")
    name = f"params file {path_name(str(path))}"
    raw = _read_params_bytes(path)
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = raw.count(b"\n", 0, exc.start) + 1
        raise InputError(f"{name} line {line}", show(raw[exc.start:exc.start + 8]), "UTF-8 text") from None
    text = text.removeprefix("\ufeff")
    try:
        # TOML has nan/inf literals; they are rejected below by the range check.
        data = tomllib.loads(text)
    except (ValueError, RecursionError) as exc:  # TOMLDecodeError is a ValueError
        raise _toml_error(name, text, exc) from None

    def where(key: str) -> str:
        line = _toml_key_line(text, key)
        return f"{name}{'' if line is None else f' line {line}'} key '{oneline(key, 40)}'"

    names = field_names()
    for key in data:
        if key not in names and key != "base":
            raise InputError(where(key), show(data[key]), allowed_fields(key, extra=("base",)))
    base_name = data.pop("base", None)
    if base_name is not None:
        if not isinstance(base_name, str) or base_name not in NAMED_SETS:
            raise InputError(where("base"), show(base_name), f"one of {sorted(NAMED_SETS)}")
        base = NAMED_SETS[base_name].to_dict()
    else:
        required = [f.name for f in dataclasses.fields(VehicleParams) if f.default is dataclasses.MISSING]
        missing = [n for n in required if n not in data]
        if missing:
            raise InputError(f"{name} key '{missing[0]}'", "missing",
                             "every VehicleParams field, or base = \"thesis_code\"")
        base = {}
    values = dict(base)
    for key in names:
        if key in data:
            values[key] = _number(where(key), data[key], VehicleParams.__dataclass_fields__[key])
    try:
        return VehicleParams(**values)
    except InputError as exc:
        # A cross-field check (e.g. a stop's end rate below its start rate): name file and key.
        raise InputError(where(exc.parameter) if exc.parameter in names else name, exc.value, exc.allowed) from None


def load(spec: str) -> VehicleParams:
    """Resolve a ``--params`` value: a named set or a path to a ``.toml`` file."""
    if not isinstance(spec, str):
        raise InputError("params", show(spec), f"one of {sorted(NAMED_SETS)} or a path ending in .toml")
    if spec in NAMED_SETS:
        return NAMED_SETS[spec]
    if spec.endswith(".toml"):
        return from_toml(spec)
    raise InputError("params", show(spec), f"one of {sorted(NAMED_SETS)} or a path ending in .toml")


def describe() -> str:
    """A Markdown table of the fields with units, bounds and every named set."""
    sets = list(NAMED_SETS)
    rows = ["| field | unit | allowed | " + " | ".join(sets) + " | meaning |",
            "|---|---|---|" + "---|" * len(sets) + "---|"]
    for f in dataclasses.fields(VehicleParams):
        m = f.metadata
        lo = "[" if m["low_inclusive"] else "("
        rng = f"{lo}{m['low']:g}, {m['high']:g}]"
        values = " | ".join(f"{getattr(NAMED_SETS[n], f.name):g}" for n in sets)
        rows.append(f"| `{f.name}` | {m['unit']} | {rng} | {values} | {m['doc']} |")
    return "\n".join(rows)


assert math.isclose(NAMED_SETS["thesis_code"].sprung_mass, 1316.0)
