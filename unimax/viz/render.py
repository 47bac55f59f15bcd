"""Kinematic playback of motions on a character: MuJoCo offscreen frames, MP4 videos, PNG contact sheets.

Rendering is headless: without ``MUJOCO_GL`` set, this module picks OSMesa
(software, ``apt-get install libosmesa6``) or else EGL. MuJoCo reads
``MUJOCO_GL`` once, when it is first imported, and most of unimax imports
MuJoCo before this module; so when MuJoCo came up with its default (GLFW,
which needs a display) and there is no display, the headless context class is
swapped in before the first renderer is made (:func:`gl_backend`).

Cost is kept low for a 2-core CPU: no floor reflection (it draws the scene
twice) and a 1024-px shadow map instead of the models' 4096 give ~10 frames/s
at the default 480x360 with OSMesa.
"""

from __future__ import annotations

import copy
import ctypes.util
import importlib
import math
import os
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

# Must run before the first `import mujoco` of the process to take effect there.
_HEADLESS_BACKENDS = ("osmesa", "egl")
_BACKEND_LIBRARY = {"osmesa": "OSMesa", "egl": "EGL"}


def _library_present(backend: str) -> bool:
    return ctypes.util.find_library(_BACKEND_LIBRARY[backend]) is not None


if not os.environ.get("MUJOCO_GL") and "mujoco" not in sys.modules:
    for _b in _HEADLESS_BACKENDS:
        if _library_present(_b):
            os.environ["MUJOCO_GL"] = _b
            break

import mujoco  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402

from unimax.atomic import atomic_path  # noqa: E402
from unimax.character import load_character  # noqa: E402
from unimax.character.character import Character  # noqa: E402
from unimax.motion.check import qpos_trajectory  # noqa: E402
from unimax.motion.clip import MotionClip  # noqa: E402
from unimax.motion.manifest import load_motion_file  # noqa: E402
from unimax.motion.motion_lib import MotionLib  # noqa: E402
from unimax.sim.markers import Marker, add_to_scene  # noqa: E402

VIDEO_SUFFIX = ".mp4"
SHEET_SUFFIX = ".png"
SHADOW_SIZE = 1024

_swapped_backend: str | None = None


class RenderError(RuntimeError):
    """No OpenGL backend could render (the message says what was tried and how to fix it)."""


def gl_backend() -> str:
    """The OpenGL backend MuJoCo's renderer will use, switching to a headless one if needed.

    Raises :class:`RenderError` when MuJoCo would need a display that is not
    there and neither OSMesa nor EGL can be loaded.
    """
    global _swapped_backend
    from mujoco.rendering.classic import gl_context

    requested = os.environ.get("MUJOCO_GL", "").lower().strip()
    if requested:
        return requested
    if _swapped_backend is not None:
        return _swapped_backend
    if os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"):
        return "glfw"
    problems = []
    for backend in _HEADLESS_BACKENDS:
        if not _library_present(backend):
            problems.append(f"{backend}: lib{_BACKEND_LIBRARY[backend]} not found")
            continue
        try:
            context_cls = importlib.import_module(f"mujoco.{backend}").GLContext
        except (ImportError, OSError, RuntimeError, AttributeError) as err:
            problems.append(f"{backend}: {err}")
            continue
        gl_context.GLContext = context_cls  # what mujoco.Renderer instantiates
        _swapped_backend = backend
        return backend
    raise RenderError(
        "no headless OpenGL backend for MuJoCo (no DISPLAY; " + "; ".join(problems) + "). "
        "Install OSMesa (`apt-get install -y libosmesa6`) or set MUJOCO_GL to a working backend."
    )


@dataclass(frozen=True)
class Camera:
    """A camera that follows the pelvis horizontally at a fixed height (so squats read as going down)."""

    distance: float = 3.0
    azimuth: float = 150.0  # degrees; the character faces +x: 180 is a front view, 90 its right side
    elevation: float = -12.0
    lookat_height: float = 0.85


def _render_model(character: Character, width: int, height: int) -> mujoco.MjModel:
    """A private copy of the character's model with cheap visuals and a big enough offscreen buffer."""
    model = copy.deepcopy(character.model)
    model.vis.quality.shadowsize = min(int(model.vis.quality.shadowsize), SHADOW_SIZE)
    model.vis.global_.offwidth = max(int(model.vis.global_.offwidth), width)
    model.vis.global_.offheight = max(int(model.vis.global_.offheight), height)
    return model


def render_qpos_frames(
    character: Character,
    qpos: np.ndarray,
    width: int = 480,
    height: int = 360,
    camera: Camera | None = None,
    markers: Sequence[Sequence[Marker]] | None = None,
) -> list[np.ndarray]:
    """RGB frames (height, width, 3) uint8 of the character posed at each ``qpos`` row (T, nq),
    with ``markers[t]`` (a task's goal, :mod:`unimax.sim.markers`) drawn into frame t."""
    qpos = np.asarray(qpos, dtype=np.float64)
    if qpos.ndim != 2 or qpos.shape[1] != character.model.nq:
        raise ValueError(f"qpos must have shape (T, {character.model.nq}) for {character.name!r}, got {qpos.shape}")
    if width < 1 or height < 1:
        raise ValueError(f"image size must be positive, got {width}x{height}")
    if markers is not None and len(markers) != len(qpos):
        raise ValueError(f"markers must hold one list per frame: {len(markers)} for {len(qpos)} frames")
    camera = camera or Camera()
    gl_backend()
    model = _render_model(character, width, height)
    data = mujoco.MjData(model)
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.distance, cam.azimuth, cam.elevation = camera.distance, camera.azimuth, camera.elevation
    root_body = int(character.body_ids[0])
    frames: list[np.ndarray] = []
    try:
        renderer = mujoco.Renderer(model, height=height, width=width)
    except Exception as err:  # the GL context failed to come up
        raise RenderError(f"could not create a MuJoCo renderer with backend {gl_backend()!r}: {err}") from err
    try:
        renderer.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0
        for q in qpos:
            data.qpos[:] = q
            mujoco.mj_kinematics(model, data)
            mujoco.mj_camlight(model, data)
            pelvis = data.xpos[root_body]
            cam.lookat[:] = (pelvis[0], pelvis[1], camera.lookat_height)
            renderer.update_scene(data, camera=cam)
            if markers is not None:
                add_to_scene(renderer.scene, markers[len(frames)])
            frames.append(renderer.render().copy())
    finally:
        renderer.close()  # explicit: its destructor can fail at interpreter shutdown
    return frames


def write_video(frames: Sequence[np.ndarray], path: str | Path, fps: float = 30.0) -> Path:
    """Write frames as an H.264 MP4 (imageio-ffmpeg)."""
    import imageio.v2 as imageio

    if not frames:
        raise ValueError(f"{path}: no frames to write")
    path = Path(path)
    # encoded into a temporary and renamed when complete: a killed encoder leaves no short video under the final name
    with atomic_path(path) as tmp:
        # macro_block_size=2: keep even sizes as they are (yuv420p needs even), no 16-px rescale
        with imageio.get_writer(tmp, format="FFMPEG", fps=fps, codec="libx264", quality=7, macro_block_size=2, ffmpeg_log_level="error") as writer:
            for frame in frames:
                writer.append_data(np.asarray(frame))
    return path


def write_contact_sheet(
    frames: Sequence[np.ndarray],
    path: str | Path,
    columns: int = 4,
    times: Sequence[float] | None = None,
    title: str | None = None,
) -> Path:
    """Write a PNG grid of frames, each labelled with its time (seconds) when ``times`` is given."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    if not frames:
        raise ValueError(f"{path}: no frames for a contact sheet")
    if times is not None and len(times) != len(frames):
        raise ValueError(f"{path}: {len(times)} times for {len(frames)} frames")
    columns = max(1, min(columns, len(frames)))
    rows = math.ceil(len(frames) / columns)
    h, w = frames[0].shape[:2]
    dpi = 100
    label_px = 18 if times is not None else 0
    title_px = 24 if title else 0
    fig = Figure(figsize=(columns * w / dpi, (rows * (h + label_px) + title_px) / dpi), dpi=dpi)
    FigureCanvasAgg(fig)
    if title:
        fig.suptitle(title, fontsize=10, y=1.0 - 4 / (rows * (h + label_px) + title_px), va="top")
    top = 1.0 - title_px / (rows * (h + label_px) + title_px)
    cell_h = top / rows
    for i, frame in enumerate(frames):
        r, c = divmod(i, columns)
        image_h = cell_h * h / (h + label_px)
        ax = fig.add_axes((c / columns, top - (r + 1) * cell_h, 1.0 / columns, image_h))
        ax.imshow(frame, interpolation="nearest")
        ax.set_axis_off()
        if times is not None:
            ax.set_title(f"t = {times[i]:.2f} s", fontsize=8, pad=2)
    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=dpi, format="png")
    return path


def clip_qpos(clip: MotionClip, character: Character, times: np.ndarray) -> np.ndarray:
    """MuJoCo qpos (T, nq) of a clip on a character at ``times`` (seconds), via MotionLib's interpolation."""
    lib = MotionLib([clip], character, dtype=torch.float64)
    t = torch.as_tensor(np.asarray(times, dtype=np.float64))
    state = lib.state(torch.zeros(t.shape, dtype=torch.long), t)
    return qpos_trajectory(state.root_pos.numpy(), state.root_rot.numpy(), state.dof_pos.numpy())


def sample_times(duration: float, fps: float) -> np.ndarray:
    """Times 0, 1/fps, ... up to the clip's duration (inclusive within rounding)."""
    if not fps > 0:
        raise ValueError(f"fps must be positive, got {fps}")
    return np.arange(int(math.floor(duration * fps + 1e-6)) + 1, dtype=np.float64) / fps


def _output_path(out: str | Path) -> Path:
    out = Path(out)
    if out.suffix.lower() not in (VIDEO_SUFFIX, SHEET_SUFFIX):
        raise ValueError(f"{out}: unknown output type '{out.suffix}'; use {VIDEO_SUFFIX} (video) or {SHEET_SUFFIX} (contact sheet)")
    return out


def render_clip(
    clip: MotionClip,
    character: Character,
    out: str | Path,
    width: int = 480,
    height: int = 360,
    fps: float = 30.0,
    sheet_frames: int = 8,
    columns: int = 4,
) -> Path:
    """Render a clip to ``out``: ``.mp4`` plays it at ``fps``; ``.png`` is a contact sheet of ``sheet_frames`` poses."""
    out = _output_path(out)
    if out.suffix.lower() == VIDEO_SUFFIX:
        times = sample_times(clip.duration, fps)
        frames = render_qpos_frames(character, clip_qpos(clip, character, times), width, height)
        return write_video(frames, out, fps)
    times = np.linspace(0.0, clip.duration, max(1, sheet_frames))
    frames = render_qpos_frames(character, clip_qpos(clip, character, times), width, height)
    title = f"{clip.name} on {character.name} ({clip.duration:.2f} s)"
    return write_contact_sheet(frames, out, columns=columns, times=times.tolist(), title=title)


def render_clip_file(
    path: str | Path,
    out: str | Path,
    character_name: str = "warrior",
    width: int = 480,
    height: int = 360,
    fps: float = 30.0,
) -> Path:
    """``unimax motion render``: load a motion file and render it (see :func:`render_clip`)."""
    out = _output_path(out)
    clip = load_motion_file(path)
    return render_clip(clip, load_character(character_name), out, width=width, height=height, fps=fps)
