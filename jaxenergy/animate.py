"""Animations of a planned motion: the arm following it beside the nominal motion, the drawn
power over time under them, as GIF (Pillow) or MP4 (ffmpeg).

The arms are drawn by matplotlib (Agg, no display) as their kinematic skeleton from FK, or,
where an OpenGL context exists and ``renderer="mujoco"`` (or ``"auto"``) asks for it, by
MuJoCo's offscreen renderer on the MJCF of :mod:`jaxenergy.mjcf`. Both motions come from
the one pipeline (:func:`jaxenergy.export.plan_series`), on the row's own time grid.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import os
import shutil
import tempfile

import jax
import numpy as np

from jaxenergy.errors import JaxEnergyError
from jaxenergy.export import Motion, plan_series
from jaxenergy.kinematics import fk, fk_frames
from jaxenergy.profiles import nominal_params
from jaxenergy.results import atomic_write

LOG = logging.getLogger("jaxenergy")

FORMATS = (".gif", ".mp4")
RENDERERS = ("auto", "matplotlib", "mujoco")
DEFAULT_FPS = 25.0
DEFAULT_SIZE = (800, 600)   # pixels
MAX_FRAMES = 2000
MAX_SIDE = 4000             # pixels
_DPI = 100


def check_output(path) -> str:
    """The container of ``path`` (``".gif"`` or ``".mp4"``); an error for any other, or for
    mp4 where ffmpeg is not installed."""
    ext = os.path.splitext(os.fspath(path))[1].lower()
    if ext not in FORMATS:
        raise JaxEnergyError(f"--out {os.fspath(path)!r}: expected a .gif or .mp4 file")
    if ext == ".mp4" and shutil.which("ffmpeg") is None:
        raise JaxEnergyError(f"--out {os.fspath(path)!r}: mp4 needs ffmpeg, which is not installed: "
                             "install it or write a .gif")
    return ext


def check_size(text) -> tuple[int, int]:
    """``"WxH"`` -> (W, H) pixels, each in [64, MAX_SIDE] and even (video encoders need it)."""
    try:
        w, h = (int(x) for x in str(text).lower().split("x"))
    except ValueError:
        raise JaxEnergyError(f"--size {text!r}: expected WIDTHxHEIGHT in pixels, e.g. 800x600") from None
    if not (64 <= w <= MAX_SIDE and 64 <= h <= MAX_SIDE and w % 2 == 0 and h % 2 == 0):
        raise JaxEnergyError(f"--size {text!r}: expected even widths and heights in [64, {MAX_SIDE}] pixels")
    return w, h


def frame_count(duration: float, fps=None, frames=None) -> tuple[int, float]:
    """(frames, fps): ``frames`` as given (>= 2) or ``duration * fps + 1``; the fps of the
    file is ``fps`` (default :data:`DEFAULT_FPS`)."""
    fps = DEFAULT_FPS if fps is None else fps
    if isinstance(fps, bool) or not isinstance(fps, (int, float)) or not (math.isfinite(fps) and 0 < fps <= 120):
        raise JaxEnergyError(f"--fps {fps!r}: expected frames per second in (0, 120]")
    if frames is None:
        frames = int(round(duration * fps)) + 1
    if isinstance(frames, bool) or not isinstance(frames, int) or not 2 <= frames <= MAX_FRAMES:
        raise JaxEnergyError(f"--frames {frames!r}: expected an integer in [2, {MAX_FRAMES}]")
    return frames, float(fps)


@dataclasses.dataclass(frozen=True)
class Scene:
    """What an animation shows, numpy: the motion and, beside it, the nominal motion."""

    t: np.ndarray                 # (N,) the row's time grid [s]
    frames: np.ndarray            # (F,) indices into it
    q: np.ndarray                 # (N, n) joint angles [rad]
    q_nominal: np.ndarray
    power: np.ndarray             # (N,) drawn power [W]
    power_nominal: np.ndarray
    energy_J: float               # energy (trapezoidal rule, Eq. 6) [J]
    energy_nominal_J: float
    # (F, n + 2 + n, 3) the drawn chain at each frame [m]: base, then per joint the point d_i
    # along z_{i-1} and the frame origin, then the tool point
    skeleton: np.ndarray
    skeleton_nominal: np.ndarray
    label: str                    # the motion's profile


def skeleton(robot, q) -> np.ndarray:
    """(2n + 2, 3) points of the arm's kinematic chain at ``q`` (n,): the base, then per joint
    i the point ``d_i`` along ``z_{i-1}`` and the DH origin of frame i, then the tool point."""
    R, p = (np.asarray(x) for x in jax.device_get(fk_frames(robot, q)))
    tool = np.asarray(fk(robot, q)[1])
    d = np.asarray(robot.dh_d, float)
    pts = [np.zeros(3)]
    prev_p, prev_z = np.zeros(3), np.array([0.0, 0.0, 1.0])
    for i in range(p.shape[0]):
        pts.append(prev_p + d[i] * prev_z)
        pts.append(p[i])
        prev_p, prev_z = p[i], R[i][:, 2]
    pts.append(tool)
    return np.asarray(pts)


def _energy(t, w) -> float:
    return float(np.sum(0.5 * (w[1:] + w[:-1]) * np.diff(t)))


def scene(motion: Motion, frames: int) -> Scene:
    """The motion and its nominal counterpart (the task's nominal orientation, its speed law)
    on the row's grid; ``frames`` frames evenly in time (nearest grid samples)."""
    nominal = dataclasses.replace(motion, params=tuple(nominal_params(motion.task, motion.profile)), law=None)
    t, s = plan_series(motion)
    _, s0 = plan_series(nominal)
    idx = np.unique(np.rint(np.linspace(0, t.size - 1, frames)).astype(int))
    if idx.size != frames:
        raise JaxEnergyError(f"--frames {frames}: the motion has {t.size} samples: expected at most {t.size} frames")
    for name, x in (("motion", s), ("nominal motion", s0)):
        if not (np.all(np.isfinite(x.q)) and np.all(np.isfinite(x.drawn)) and np.all(x.valid)):
            raise JaxEnergyError(f"{motion.source}: the {name} is not finite or leaves the workspace")
    sk = np.stack([skeleton(motion.robot, s.q[k]) for k in idx])
    sk0 = np.stack([skeleton(motion.robot, s0.q[k]) for k in idx])
    return Scene(t, idx, s.q, s0.q, s.drawn, s0.drawn, _energy(t, s.drawn), _energy(t, s0.drawn), sk, sk0,
                 motion.profile)


def gl_renderer(model, width: int, height: int):
    """A ``mujoco.Renderer`` of ``model``, or None where no OpenGL context can be made."""
    import warnings

    try:
        import mujoco

        with warnings.catch_warnings():  # GLFW warns (no DISPLAY) before it fails
            warnings.simplefilter("ignore")
            return mujoco.Renderer(model, height=height, width=width)
    except Exception as e:  # no display, no EGL/OSMesa: the matplotlib drawing is used
        LOG.debug("MuJoCo offscreen renderer unavailable (%s): matplotlib draws the arms", e)
        return None


def _figure(sc: Scene, size, images: bool):
    import matplotlib

    matplotlib.use("Agg", force=True)  # headless: no display needed (as jaxenergy.figures)
    import matplotlib.pyplot as plt

    w, h = size
    fig = plt.figure(figsize=(w / _DPI, h / _DPI), dpi=_DPI)
    gs = fig.add_gridspec(2, 2, height_ratios=(3.0, 1.3), hspace=0.25, left=0.1, right=0.98, bottom=0.1, top=0.92)
    kw = {} if images else {"projection": "3d"}
    axes = [fig.add_subplot(gs[0, 0], **kw), fig.add_subplot(gs[0, 1], **kw)]
    power = fig.add_subplot(gs[1, :])
    power.plot(sc.t, sc.power, color="tab:blue", lw=1.2, label=f"{sc.label}: {sc.energy_J:.2f} J")
    power.plot(sc.t, sc.power_nominal, color="tab:gray", lw=1.0, ls="--", label=f"nominal: {sc.energy_nominal_J:.2f} J")
    power.set_xlabel("t [s]")
    power.set_ylabel("drawn power [W]")
    power.set_xlim(sc.t[0], sc.t[-1])
    power.legend(loc="upper right", fontsize=8)
    cursor = power.axvline(sc.t[0], color="k", lw=0.8)
    titles = (f"{sc.label}  ({sc.energy_J:.2f} J)", f"nominal  ({sc.energy_nominal_J:.2f} J)")
    for ax, title in zip(axes, titles):
        ax.set_title(title, fontsize=10)
    return plt, fig, axes, cursor


def _extent(sc: Scene):
    """Centre (3,) and half width [m] of a cube holding both drawn chains at every frame."""
    pts = np.concatenate([sc.skeleton.reshape(-1, 3), sc.skeleton_nominal.reshape(-1, 3)])
    return 0.5 * (pts.min(axis=0) + pts.max(axis=0)), 0.5 * float(np.max(pts.max(axis=0) - pts.min(axis=0))) + 0.05


def _draw_matplotlib(sc: Scene, size):
    plt, fig, axes, cursor = _figure(sc, size, images=False)
    centre, half = _extent(sc)
    lines, tips = [], []
    for ax, sk, color in zip(axes, (sc.skeleton, sc.skeleton_nominal), ("tab:blue", "tab:gray")):
        for i, c in enumerate("xyz"):
            getattr(ax, f"set_{c}lim")(centre[i] - half, centre[i] + half)
            getattr(ax, f"set_{c}label")(f"{c} [m]", fontsize=8)
        ax.set_box_aspect((1, 1, 1))
        ax.tick_params(labelsize=7)
        ax.plot(*sk[:, -1].T, color=color, lw=0.8, alpha=0.5)  # the tool's path
        (line,) = ax.plot(*sk[0].T, "-o", color=color, lw=3, ms=3)
        (tip,) = ax.plot(*sk[0, -1:].T, "o", color="tab:red", ms=4)
        lines.append(line)
        tips.append(tip)

    def draw(k):
        for line, tip, sk in zip(lines, tips, (sc.skeleton, sc.skeleton_nominal)):
            line.set_data_3d(*sk[k].T)
            tip.set_data_3d(*sk[k, -1:].T)
        cursor.set_xdata([sc.t[sc.frames[k]]] * 2)

    return plt, fig, draw


def _draw_mujoco(sc: Scene, size, renderer, model):
    import mujoco

    plt, fig, axes, cursor = _figure(sc, size, images=True)
    data = mujoco.MjData(model)
    w, h = renderer.width, renderer.height
    centre, half = _extent(sc)
    cam = mujoco.MjvCamera()  # a free camera on the workspace of both motions
    cam.lookat[:] = centre
    cam.distance, cam.azimuth, cam.elevation = 3.0 * half, 135.0, -20.0

    def image(q):
        data.qpos[:] = q
        mujoco.mj_forward(model, data)
        renderer.update_scene(data, camera=cam)
        return renderer.render()

    shown = []
    for ax, q in zip(axes, (sc.q, sc.q_nominal)):
        ax.set_axis_off()
        shown.append(ax.imshow(image(q[sc.frames[0]]), extent=(0, w, 0, h)))

    def draw(k):
        for img, q in zip(shown, (sc.q, sc.q_nominal)):
            img.set_data(image(q[sc.frames[k]]))
        cursor.set_xdata([sc.t[sc.frames[k]]] * 2)

    return plt, fig, draw


def animate(motion: Motion, out, fps=None, frames=None, size=DEFAULT_SIZE, renderer: str = "auto") -> dict:
    """Write the animation of ``motion`` to ``out`` (.gif or .mp4), atomically.

    Args:
      motion: the row (:func:`jaxenergy.export.read_motion`).
      out: destination; its extension picks the container.
      fps, frames: frames per second of the file (default 25) and the frame count (default
        ``duration * fps + 1``: real time).
      size: (width, height) pixels of every frame.
      renderer: ``"matplotlib"``, ``"mujoco"`` (an error without an OpenGL context) or
        ``"auto"`` (MuJoCo where it can render, matplotlib otherwise).

    Returns:
      dict: out, frames, fps, size, renderer, energy_J, energy_nominal_J.
    """
    ext = check_output(out)
    if renderer not in RENDERERS:
        raise JaxEnergyError(f"--renderer {renderer!r}: expected one of {', '.join(RENDERERS)}")
    frames, fps = frame_count(float(motion.task.duration), fps, frames)
    w, h = size
    gl = model = None
    if renderer != "matplotlib":
        from jaxenergy.mjcf import mj_model

        model = mj_model(motion.robot)
        gl = gl_renderer(model, w // 2, int(h * 0.6))
        if gl is None and renderer == "mujoco":
            raise JaxEnergyError("--renderer mujoco: no OpenGL context (set MUJOCO_GL=egl or osmesa where "
                                 "available), or use --renderer matplotlib")
    sc = scene(motion, frames)
    plt, fig, draw = _draw_mujoco(sc, size, gl, model) if gl is not None else _draw_matplotlib(sc, size)
    from matplotlib import animation

    writer = animation.PillowWriter(fps=fps) if ext == ".gif" else animation.FFMpegWriter(fps=fps)
    try:
        with tempfile.TemporaryDirectory(prefix=".jaxenergy-anim-") as tmp:
            path = os.path.join(tmp, "motion" + ext)
            with writer.saving(fig, path, dpi=_DPI):
                for k in range(frames):
                    draw(k)
                    writer.grab_frame()
            with open(path, "rb") as f:
                atomic_write(out, f.read(), "wb")
    finally:
        plt.close(fig)
        if gl is not None:
            gl.close()
    return {"out": os.fspath(out), "frames": frames, "fps": fps, "size": [w, h],
            "renderer": "mujoco" if gl is not None else "matplotlib",
            "energy_J": sc.energy_J, "energy_nominal_J": sc.energy_nominal_J}


__all__ = ["FORMATS", "RENDERERS", "DEFAULT_FPS", "DEFAULT_SIZE", "Scene", "check_output", "check_size",
           "frame_count", "skeleton", "scene", "gl_renderer", "animate"]
