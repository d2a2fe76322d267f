"""Offscreen video of a run: the half car driving over its road, seen from the side.

Headless through MuJoCo's OpenGL offscreen buffer: ``MUJOCO_GL``'s backend when set, else
without a display EGL (no display or GPU needed), then OSMesa.

Replay: a run is rendered from its configurations at the frame times, not simulated again;
the logged states determine them exactly (:func:`qpos_from_series`), so a run read back
from ``timeseries.csv`` or ``run.mcap`` renders too. :func:`record_qpos` runs ``sim.run``
and interpolates configurations to the frame times (every joint is a slide or hinge).

Camera: a free camera looks along +y and follows the carrier's x; the road's checker
texture scrolls past. A second car (``compare_car``, orange) is drawn in the bottom half
(``layout="split"``, default) or in the lane behind in one scene (``layout="lane"``).

Output: an H.264 (libx264, yuv420p) MP4 through imageio-ffmpeg and/or one PNG per frame
(Pillow), each written under a temporary name and renamed when complete.
"""

from __future__ import annotations

import contextlib
import copy
import importlib
import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import mujoco
import numpy as np
from tqdm import tqdm

from halfcar_mj import atomic, sim
from halfcar_mj.errors import InputError, check_range
from halfcar_mj.model import HalfCar
from halfcar_mj.runio import RunSeries

__all__ = [
    "RenderError",
    "Recording",
    "frame_times",
    "qpos_from_series",
    "qpos_at",
    "record_qpos",
    "render_run",
    "render_series",
    "check_fps",
    "check_size",
    "gl_unavailable",
    "is_frame_file",
    "Scene",
]

#: Camera: distance [m], elevation [deg] and look-at height [m]: one car in the frame,
#: one car per half of the frame (split), two lanes in one view (lane).
_CAM_SINGLE = (6.5, -10.0, 0.65)
_CAM_SPLIT = (4.5, -8.0, 0.65)
_CAM_LANE = (9.0, -22.0, 0.55)
_LAYOUTS = ("split", "lane")
#: The compare car's lane: +y (behind the active car as seen from the camera). The road
#: heightfield is 2 m wide (|y| <= 1), so one road width puts the lanes edge to edge.
_LANE_DY = 2.0
_COMPARE_RGBA = (0.90, 0.50, 0.15, 1.0)
_BODY_GEOMS = ("body_shell", "cabin")
_MAX_FPS = 240


class RenderError(RuntimeError):
    """Offscreen rendering or video encoding failed (no OpenGL, ffmpeg error, ...)."""


@dataclass(frozen=True)
class Recording:
    """A run and its configurations at the video's frame times.

    Attributes
    ----------
    t, qpos : ndarray, shapes (n_frames,), (n_frames, nq)
        Frame times k / fps [s], and the configurations at ``t``.
    result : sim.SimResult
        The run (series, measurements, events).
    """

    t: np.ndarray
    qpos: np.ndarray
    result: sim.SimResult


def frame_times(duration_s: float, fps: int) -> np.ndarray:
    """Frame times k / fps for k = 0 .. round(duration·fps) − 1 [s]: ``duration_s`` to the frame."""
    T = check_range("duration", duration_s, 0.0, 3600.0, low_inclusive=False, unit="s")
    f = check_fps(fps)
    n = max(1, int(round(T * f)))
    return np.arange(n) / f


def check_fps(fps: Any) -> int:
    if isinstance(fps, bool) or not isinstance(fps, (int, np.integer)) or not 1 <= int(fps) <= _MAX_FPS:
        raise InputError("fps", fps, f"an integer in [1, {_MAX_FPS}]")
    return int(fps)


def qpos_from_series(car: HalfCar, series: RunSeries, *, tol_m: float = 1e-12) -> np.ndarray:
    """Configurations of the car at the series' ticks, rebuilt from its states.

    carrier_x = V·t; hub_*_z = z0 − x1 (x2); heave and pitch solve the strut lengths
    strut0 − x3, strut0 − x4 by Newton's method with MuJoCo's tendon Jacobian, warm-started
    from the previous tick, to ``tol_m`` [m]. ``car`` is the model the run was made with,
    ``series`` its n ticks. Returns shape (n, nq); RenderError if Newton's method does not
    converge (states no configuration produces).
    """
    m = car.model
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key("static").id)
    ia = {j: car.qadr(j) for j in ("carrier_x", "heave", "pitch", "hub_front_z", "hub_rear_z")}
    dof = [car.dadr("heave"), car.dadr("pitch")]
    tf, tr = m.tendon("susp_front").id, m.tendon("susp_rear").id
    strut0 = car.strut0
    x = np.asarray(series.x, dtype=float)
    n = x.shape[0]
    target = np.column_stack([strut0[0] - x[:, 2], strut0[1] - x[:, 3]])
    q = np.empty((n, m.nq))
    hs = np.zeros(2)  # heave, pitch: the static configuration is the first guess
    J_full = np.zeros((m.ntendon, m.nv))
    for k in range(n):
        d.qpos[:] = 0.0
        d.qpos[ia["carrier_x"]] = car.speed_mps * float(series.t[k])
        d.qpos[ia["hub_front_z"]] = series.z0f[k] - x[k, 0]
        d.qpos[ia["hub_rear_z"]] = series.z0r[k] - x[k, 1]
        for _ in range(20):
            d.qpos[ia["heave"]], d.qpos[ia["pitch"]] = hs
            mujoco.mj_kinematics(m, d)
            mujoco.mj_comPos(m, d)
            mujoco.mj_tendon(m, d)
            r = np.array([d.ten_length[tf], d.ten_length[tr]]) - target[k]
            if np.max(np.abs(r)) <= tol_m:
                break
            # d.ten_J is stored sparse (its rows' nonzeros in the model's ten_J_* layout).
            mujoco.mju_sparse2dense(J_full, d.ten_J, m.ten_J_rownnz, m.ten_J_rowadr, m.ten_J_colind)
            J = J_full[np.ix_([tf, tr], dof)]
            hs = hs - np.linalg.solve(J, r)
        else:
            raise RenderError(f"configuration at t = {series.t[k]:.3f} s not found: strut residual {np.max(np.abs(r)):.2e} m")
        q[k] = d.qpos
    return q


def qpos_at(t_ticks: np.ndarray, qpos_ticks: np.ndarray, t_frames: np.ndarray) -> np.ndarray:
    """Configurations at ``t_frames`` (shape (f,), inside the ticks) by linear
    interpolation between the ticks ``t_ticks`` (n,) of ``qpos_ticks`` (n, nq); valid for
    this car's slide and hinge joints. Returns shape (f, nq).
    """
    tt = np.asarray(t_ticks, float)
    qt = np.asarray(qpos_ticks, float)
    tf = np.asarray(t_frames, float)
    return np.column_stack([np.interp(tf, tt, qt[:, j]) for j in range(qt.shape[1])])


def record_qpos(
    car: HalfCar,
    controller: Any,
    *,
    duration_s: float,
    coupling: str = "physical",
    rng: np.random.Generator,
    fps: int = 30,
    control_dt: float | None = None,
) -> Recording:
    """Run the closed loop (``sim.run``) and the configurations at the frame times.

    ``duration_s`` [s], ``coupling``, ``rng`` (the sensor noise, as for ``sim.run``), ``fps``
    and ``control_dt`` [s] are keyword-only. Returns a :class:`Recording`.
    """
    t_frames = frame_times(duration_s, fps)
    result = sim.run(car, controller, duration_s=duration_s, coupling=coupling, rng=rng, control_dt=control_dt)
    q_ticks = qpos_from_series(car, result.series)
    return Recording(t=t_frames, qpos=qpos_at(result.series.t, q_ticks, t_frames), result=result)


# ------------------------------------------------------------------ rendering
def check_size(car: HalfCar, width: Any, height: Any) -> tuple[int, int]:
    vis = car.model.vis.global_
    for name, v, cap in (("width", width, int(vis.offwidth)), ("height", height, int(vis.offheight))):
        # Even: yuv420p stores chroma at half resolution. Capped by the offscreen framebuffer
        # (mjcf/scene.xml <visual><global offwidth/offheight>).
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or not (16 <= int(v) <= cap) or int(v) % 2:
            raise InputError(name, v, f"an even number of pixels in [16, {cap}]")
    return int(width), int(height)


_GL_HINT = "headless rendering needs Mesa's EGL (Debian packages libegl1 libegl-mesa0 libopengl0 libgl1-mesa-dri)"


def _headless() -> bool:
    return (os.name == "posix" and os.uname().sysname == "Linux" and not os.environ.get("DISPLAY")
            and not os.environ.get("WAYLAND_DISPLAY"))


def _gl_context(width: int, height: int) -> Any:
    """An OpenGL context: ``MUJOCO_GL``'s backend, or EGL (then OSMesa) when headless."""
    backend = os.environ.get("MUJOCO_GL", "").lower().strip()
    if backend in ("", "glfw") and _headless():
        if backend == "glfw":
            raise RenderError(f"no display for MuJoCo's GLFW backend (MUJOCO_GL={backend!r}); {_GL_HINT}")
        # MUJOCO_GL unset and no display: GLFW would only warn and fail later.
        errors = []
        for name in ("egl", "osmesa"):
            try:
                module = importlib.import_module(f"mujoco.{name}")
                ctx = module.GLContext(width, height)
                ctx.make_current()
                return ctx
            except Exception as exc:  # noqa: BLE001 - each backend raises its own types
                errors.append(f"{name}: {_first_line(exc)}")
        raise RenderError(f"no headless OpenGL context ({'; '.join(errors)}); {_GL_HINT}")
    gl = getattr(mujoco, "GLContext", None)
    if gl is None:
        raise RenderError(f"no OpenGL context class in mujoco (MUJOCO_GL={backend!r}); {_GL_HINT}")
    try:
        ctx = gl(width, height)
        ctx.make_current()
    except Exception as exc:  # noqa: BLE001 - EGL/GLFW/OSMesa each raise their own types
        raise RenderError(f"cannot create an OpenGL context (MUJOCO_GL={backend!r}): {_first_line(exc)}; "
                          f"{_GL_HINT}") from None
    return ctx


def is_frame_file(name: str) -> bool:
    """Whether a file name is one of the PNG frames :func:`render_run` writes."""
    return re.fullmatch(r"frame_\d{5}\.png", name) is not None


def gl_unavailable() -> str | None:
    """Why no offscreen OpenGL context can be made here (trying :func:`render_run`'s backend
    with a freed 16 × 16 context), or None when one can."""
    try:
        ctx = _gl_context(16, 16)
    except RenderError as exc:
        return str(exc)
    ctx.free()
    return None


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return f"{type(exc).__name__}: {text.splitlines()[0] if text else '-'}"


class Scene:
    """One offscreen GL context and MuJoCo scene(s) for a video.

    ``layout="split"``: the car in the top half, the compare car in the bottom, each in its
    own scene, same camera (side by side they hide each other's wheels). ``layout="lane"``:
    one scene, the compare car's geoms added by ``mjv_addGeoms`` in the lane behind. Both
    use the first car's render context: same MJCF and road, so the same asset ids.
    """

    def __init__(self, car: HalfCar, width: int, height: int, compare: HalfCar | None, layout: str, fps: int) -> None:
        self.car, self.compare, self.layout = car, compare, layout
        self.width, self.height = width, height
        self.ctx = _gl_context(width, height)
        self.con = None
        try:
            self.m = self._render_model(car, fps)
            # Overlay text scaled with the image (at 150 % it would cover a 240 px car).
            font = mujoco.mjtFontScale.mjFONTSCALE_150 if height >= 400 else mujoco.mjtFontScale.mjFONTSCALE_100
            self.con = mujoco.MjrContext(self.m, font.value)
            mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN.value, self.con)
        except Exception as exc:
            self.close()
            raise RenderError(f"cannot set up MuJoCo's offscreen rendering: {_first_line(exc)}; {_GL_HINT}") from None
        split = compare is not None and layout == "split"
        lane = compare is not None and layout == "lane"
        half = height // 2
        # MjrRect origins are bottom-left (OpenGL): the top strip starts at height − half.
        self.rects = ([mujoco.MjrRect(0, height - half, width, half), mujoco.MjrRect(0, 0, width, height - half)]
                      if split else [mujoco.MjrRect(0, 0, width, height)])
        self.full = mujoco.MjrRect(0, 0, width, height)
        # The scenes keep their model's material data, so they are made from the copies too.
        self.m2 = self._render_model(compare, fps) if compare is not None else None
        extra = compare.model.ngeom + 4 * compare.model.ntendon if lane else 0
        self.scn = [self._new_scene(self.m, extra)]
        if split:
            self.scn.append(self._new_scene(self.m2, 0))
        self.opt = mujoco.MjvOption()
        self.pert = mujoco.MjvPerturb()
        dist, elev, z = _CAM_SPLIT if split else _CAM_LANE if lane else _CAM_SINGLE
        self.cam = mujoco.MjvCamera()
        self.cam.type = mujoco.mjtCamera.mjCAMERA_FREE
        self.cam.distance, self.cam.elevation, self.cam.azimuth = dist, elev, 90.0  # azimuth 90: looking along +y
        self.look_y = 0.5 * _LANE_DY if lane else 0.0
        self.look_z = z
        self.d = mujoco.MjData(self.m)
        self.d2 = mujoco.MjData(self.m2) if self.m2 is not None else None
        self.carrier = car.qadr("carrier_x")
        self.body_ids = {compare.model.geom(g).id for g in _BODY_GEOMS} if compare is not None else set()
        self.rgb = np.empty((height, width, 3), dtype=np.uint8)

    @staticmethod
    def _render_model(car: HalfCar, fps: int) -> mujoco.MjModel:
        """A copy of the model whose road checker visibly scrolls at the frame rate.

        The MJCF repeats the texture a fixed number of times, so on a short road the car
        would move several periods per frame; the copy's period is at least 2 m and three
        frames of travel. MuJoCo bakes texture coordinates into the render context, so the
        context is made from the copy; the car's own model is not changed.
        """
        m = copy.copy(car.model)  # MjModel's copy is a deep copy
        try:
            mat = m.material("asphalt").id
        except KeyError:
            return m
        size = m.hfield_size[m.hfield("road").id]
        period = max(2.0, 3.0 * car.speed_mps / fps)  # [m]
        m.mat_texrepeat[mat] = (2.0 * size[0] / period, 2.0 * size[1] / period)
        return m

    @staticmethod
    def _new_scene(m: mujoco.MjModel, extra: int) -> mujoco.MjvScene:
        scn = mujoco.MjvScene(m, maxgeom=m.ngeom + 4 * m.ntendon + 50 + extra)
        # The only light shines straight down, so the shadow is out of view: skip its pass.
        scn.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = False
        return scn

    def _recolor(self, scn: mujoco.MjvScene, first: int, dy: float) -> None:
        """Shift geoms [first, ngeom) by dy along y and paint the compare car's body."""
        geom_obj = int(mujoco.mjtObj.mjOBJ_GEOM)
        for i in range(first, scn.ngeom):
            g = scn.geoms[i]
            if dy:
                g.pos[1] += dy
            if g.objtype == geom_obj and g.objid in self.body_ids:
                g.rgba[:] = _COMPARE_RGBA

    def frame(self, q: np.ndarray, q2: np.ndarray | None, text: tuple[str, str]) -> np.ndarray:
        """The image (height, width, 3) uint8 of one frame; ``text``: overlay per car."""
        m, d = self.m, self.d
        cat = mujoco.mjtCatBit.mjCAT_ALL.value
        d.qpos[:] = q
        mujoco.mj_fwdPosition(m, d)  # kinematics and tendon paths: all the scene needs
        self.cam.lookat[:] = (self.car.x_cg0 + q[self.carrier], self.look_y, self.look_z)
        mujoco.mjv_updateScene(m, d, self.opt, self.pert, self.cam, cat, self.scn[0])
        if self.compare is not None and q2 is not None:
            m2, d2 = self.m2, self.d2
            d2.qpos[:] = q2
            mujoco.mj_fwdPosition(m2, d2)
            if self.layout == "lane":
                n0 = self.scn[0].ngeom
                mujoco.mjv_addGeoms(m2, d2, self.opt, self.pert, cat, self.scn[0])
                self._recolor(self.scn[0], n0, _LANE_DY)  # its car and its copy of the road
            else:
                mujoco.mjv_updateScene(m2, d2, self.opt, self.pert, self.cam, cat, self.scn[1])
                self._recolor(self.scn[1], 0, 0.0)
        font = mujoco.mjtFont.mjFONT_NORMAL.value
        topleft = mujoco.mjtGridPos.mjGRID_TOPLEFT.value
        if len(self.scn) == 2:
            for scn, rect, txt in zip(self.scn, self.rects, text):
                mujoco.mjr_render(rect, scn, self.con)
                mujoco.mjr_overlay(font, topleft, rect, txt, "", self.con)
            mujoco.mjr_rectangle(mujoco.MjrRect(0, self.rects[1].height - 1, self.width, 2), 1.0, 1.0, 1.0, 1.0)
        else:
            mujoco.mjr_render(self.rects[0], self.scn[0], self.con)
            mujoco.mjr_overlay(font, topleft, self.rects[0], "\n".join(t for t in text if t), "", self.con)
        mujoco.mjr_readPixels(self.rgb, None, self.full, self.con)
        return np.ascontiguousarray(self.rgb[::-1])  # OpenGL rows run bottom-up

    def close(self) -> None:
        if self.con is not None:
            self.con.free()
            self.con = None
        if self.ctx is not None:
            self.ctx.free()
            self.ctx = None


def _check_frames(name: str, q: Any, nq: int) -> np.ndarray:
    a = np.asarray(q, dtype=float)
    if a.ndim != 2 or a.shape[1] != nq or a.shape[0] < 1 or not np.all(np.isfinite(a)):
        raise InputError(name, f"array of shape {a.shape}", f"finite configurations of shape (n_frames, {nq})")
    return a


def render_run(
    car: HalfCar,
    *,
    qpos_frames: np.ndarray,
    out_path: str | Path | None,
    fps: int = 30,
    width: int = 640,
    height: int = 480,
    compare_car: HalfCar | None = None,
    compare_qpos_frames: np.ndarray | None = None,
    labels: tuple[str, str] = ("car", "compare"),
    layout: str = "split",
    frames_dir: str | Path | None = None,
    progress: bool = True,
) -> Path | None:
    """Render a run as an MP4 clip and/or PNG frames; returns ``out_path``.

    Parameters
    ----------
    car : HalfCar
    qpos_frames : ndarray, shape (n_frames, nq), keyword-only
        Configurations at t = k / fps (:func:`record_qpos`).
    out_path : str or Path or None, keyword-only
        MP4 file (``.mp4``); None writes only ``frames_dir``.
    fps, width, height : int, keyword-only
        Frames per second; pixels, even, at most the model's offscreen buffer (1280 × 720).
    compare_car, compare_qpos_frames : HalfCar, ndarray (n_frames, nq), keyword-only
        A second car over the same road profile (drawn orange) and its configurations.
    labels : (str, str), keyword-only
        Names of the two cars for the overlay.
    layout : {"split", "lane"}, keyword-only
        With a compare car: the two halves of the frame, or one scene (:class:`Scene`).
    frames_dir : str or Path or None, keyword-only
        Directory (new or empty) for ``frame_00000.png``, ...
    progress : bool, keyword-only
        tqdm progress bar on stderr.

    Raises
    ------
    InputError
        Bad options, before anything is rendered or written.
    RenderError
        No OpenGL context, or ffmpeg failed; nothing is left under the output names.
    """
    f = check_fps(fps)
    w, h = check_size(car, width, height)
    if layout not in _LAYOUTS:
        raise InputError("layout", layout, f"one of {list(_LAYOUTS)}")
    q = _check_frames("qpos_frames", qpos_frames, car.model.nq)
    q2 = None
    if compare_car is not None:
        if compare_qpos_frames is None:
            raise InputError("compare_qpos_frames", None, "the compare car's configurations, shape (n_frames, nq)")
        q2 = _check_frames("compare_qpos_frames", compare_qpos_frames, compare_car.model.nq)
        if q2.shape[0] != q.shape[0]:
            raise InputError("compare_qpos_frames", f"{q2.shape[0]} frames", f"{q.shape[0]} frames, as qpos_frames")
        gc, g = compare_car.model.geom("road").id, car.model.geom("road").id
        same_road = (compare_car.road_asset == car.road_asset
                     and np.array_equal(compare_car.model.geom_pos[gc], car.model.geom_pos[g])
                     and np.array_equal(compare_car.model.hfield_size, car.model.hfield_size))
        if not same_road or compare_car.model.ngeom != car.model.ngeom:
            raise InputError("compare_car", "a car over another road", "a car built from the same MJCF over the same road profile")
    out = Path(out_path) if out_path is not None else None
    if out is None and frames_dir is None:
        raise InputError("out_path", None, "an .mp4 path, or a frames_dir, or both")
    if out is not None and out.suffix.lower() != ".mp4":
        raise InputError("out", str(out), "a path ending in .mp4")
    fdir = Path(frames_dir) if frames_dir is not None else None
    if fdir is not None:  # a previous run's frames are replaced whole, anything else refused
        atomic.check_output_dir(fdir, parameter="frames", expected=is_frame_file)

    writer = None
    with contextlib.ExitStack() as stack:
        scene = Scene(car, w, h, compare_car, layout, f)
        stack.callback(scene.close)
        if out is not None:
            tmp_video = stack.enter_context(atomic.staged_file(out))
            writer = _video_writer(tmp_video, w, h, f)
            stack.callback(_abandon_writer, writer)
        tmp_frames = (stack.enter_context(atomic.staged_dir(fdir, expected=is_frame_file, parameter="frames"))
                      if fdir is not None else None)
        png = _png_writer() if tmp_frames is not None else None
        split = compare_car is not None and layout == "split"
        bar = tqdm(total=q.shape[0], unit="frame", desc=(out or fdir).name, disable=not progress, leave=False)
        try:
            for k in range(q.shape[0]):
                stamp = f"t = {k / f:6.2f} s"
                if compare_car is None:
                    text = (f"{stamp}\n{labels[0]}", "")
                elif split:
                    text = (f"{stamp}\n{labels[0]}", labels[1])
                else:
                    text = (f"{stamp}\n{labels[0]} (blue)\n{labels[1]} (orange)", "")
                img = scene.frame(q[k], None if q2 is None else q2[k], text)
                if writer is not None:
                    writer.send(img)
                if png is not None:
                    png(img, tmp_frames / f"frame_{k:05d}.png")
                bar.update(1)
        finally:
            bar.close()
        if writer is not None:
            _close_writer(writer)  # before the staged file is renamed into place
    return out


def _video_writer(path: Path, width: int, height: int, fps: int) -> Any:
    import imageio_ffmpeg

    gen = imageio_ffmpeg.write_frames(
        str(path), (width, height), fps=fps, codec="libx264", pix_fmt_in="rgb24", pix_fmt_out="yuv420p",
        quality=None, macro_block_size=2, ffmpeg_log_level="error",
        # Constant quality; +bitexact keeps ffmpeg's version string out of the file.
        output_params=["-crf", "20", "-preset", "fast", "-fflags", "+bitexact"],
    )
    try:
        gen.send(None)  # start ffmpeg
    except Exception as exc:  # noqa: BLE001
        raise RenderError(f"cannot start ffmpeg for {path.name}: {exc}") from None
    return gen


def _abandon_writer(gen: Any) -> None:
    """Stop ffmpeg without caring for its result (the clip is being discarded)."""
    try:
        gen.close()
    except Exception:  # noqa: BLE001 - already failing or already closed
        pass


def _close_writer(gen: Any) -> None:
    try:
        gen.close()
    except Exception as exc:  # noqa: BLE001
        raise RenderError(f"ffmpeg failed: {' '.join(str(exc).split())[:300]}") from None


def _png_writer() -> Callable[[np.ndarray, Path], None]:
    from PIL import Image  # a matplotlib dependency

    def write(img: np.ndarray, path: Path) -> None:
        Image.fromarray(img).save(path, format="PNG", compress_level=4)

    return write


# ------------------------------------------------------------------ runs to video
def render_series(
    runs: list[tuple[HalfCar, RunSeries]],
    *,
    out_path: str | Path | None,
    fps: int = 30,
    width: int = 640,
    height: int = 480,
    labels: tuple[str, str] = ("car", "compare"),
    layout: str = "split",
    frames_dir: str | Path | None = None,
    progress: bool = True,
) -> Path | None:
    """Render one run, or a run and a second one beside it, from their series.

    ``runs``: one or two (HalfCar, RunSeries) over the same road, the car each was simulated
    with and its series (``validation.experiment.RunResult.series``); configurations are
    rebuilt (:func:`qpos_from_series`), not simulated again. Other keywords as for
    :func:`render_run`.
    """
    if not 1 <= len(runs) <= 2:
        raise InputError("runs", len(runs), "one run, or two to compare")
    f = check_fps(fps)
    frames = []
    for car, series in runs:
        t_frames = frame_times(float(series.t[-1]), f)
        frames.append(qpos_at(series.t, qpos_from_series(car, series), t_frames))
    (car, _), compare = runs[0], (runs[1][0] if len(runs) == 2 else None)
    return render_run(car, qpos_frames=frames[0], out_path=out_path, fps=f, width=width, height=height,
                      compare_car=compare, compare_qpos_frames=frames[1] if compare is not None else None,
                      labels=labels, layout=layout, frames_dir=frames_dir, progress=progress)
