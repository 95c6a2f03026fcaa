"""Rollout videos: offscreen MuJoCo frames of saved states, labelled panels, H.264 MP4s.

A video is made from rollouts (:mod:`vfilc.sim.rollout`) alone, so no run is repeated:
:class:`SceneRenderer` puts a state into a private copy of the model (forward kinematics
only) and renders it offscreen with :class:`mujoco.Renderer` (set ``MUJOCO_GL=egl`` or
``osmesa`` before mujoco is first imported on a machine without a display);
:func:`render_video` lays one or more :class:`Panel` s side by side (or in a grid of
``columns``, with a text legend in a spare cell), writes the title, the
time and a note (e.g. the measured f_res) on every frame with Pillow, and encodes an H.264
MP4 (yuv420p, ``+faststart``, playable in every browser) through imageio-ffmpeg, with a PNG
poster frame beside it."""

from __future__ import annotations

import copy
import dataclasses
import functools
import math
import os
import time
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import mujoco
import numpy as np

from vfilc.core.cache import atomic_write
from vfilc.core.config import (
    VIDEO_CRF,
    VIDEO_FPS,
    VIDEO_PANEL_SIZE,
    VIDEO_PRESET,
    VIDEO_SAMPLES,
    ConfigError,
)
from vfilc.sim.rollout import Rollout

if TYPE_CHECKING:  # pragma: no cover
    from vfilc.sim.tasks import TaskEnv

__all__ = [
    "SceneRenderer",
    "render_frames",
    "task_camera",
    "bilateral_camera",
    "arm_labels",
    "label_frame",
    "Panel",
    "Video",
    "render_video",
    "grid_layout",
    "legend_cell",
]


def _model_of(scene: mujoco.MjModel | TaskEnv) -> mujoco.MjModel:
    if isinstance(scene, mujoco.MjModel):
        return scene
    model = getattr(scene, "model", None)
    if not isinstance(model, mujoco.MjModel):
        raise ConfigError(f"scene must be an MjModel or a TaskEnv, got {type(scene).__name__}")
    return model


def _check_size(size: object, name: str = "size") -> tuple[int, int]:
    ok = (
        isinstance(size, tuple | list)
        and len(size) == 2
        and all(isinstance(v, int) and not isinstance(v, bool) for v in size)
    )
    if not ok or not (16 <= size[0] <= 4096 and 16 <= size[1] <= 4096):  # type: ignore[index]
        raise ConfigError(f"{name} must be (width, height) in pixels, 16 to 4096, got {size!r}")
    return int(size[0]), int(size[1])  # type: ignore[index]


class SceneRenderer:
    """Render states of one model offscreen (a context manager; :meth:`close` frees GL).

    The renderer keeps a private copy of the model (its offscreen buffer is sized to
    ``size``, shadows and reflections are off unless asked for: in software rendering a
    shadow map costs several times the frame itself), and sets each state with forward
    kinematics only: ``qpos`` places every body, nothing is simulated.
    """

    def __init__(
        self,
        scene: mujoco.MjModel | TaskEnv,
        size: tuple[int, int] = VIDEO_PANEL_SIZE,
        *,
        shadows: bool = False,
        reflections: bool = False,
        samples: int = VIDEO_SAMPLES,
    ) -> None:
        self.width, self.height = _check_size(size)
        if not isinstance(samples, int) or isinstance(samples, bool) or not 0 <= samples <= 16:
            raise ConfigError(
                f"samples (multisampling) must be an integer 0 to 16, got {samples!r}"
            )
        model = copy.deepcopy(_model_of(scene))
        model.vis.global_.offwidth = max(model.vis.global_.offwidth, self.width)
        model.vis.global_.offheight = max(model.vis.global_.offheight, self.height)
        model.vis.quality.offsamples = samples
        self.model = model
        self.data = mujoco.MjData(model)
        self._body0 = (model.body_pos.copy(), model.body_quat.copy())
        try:
            self._renderer = mujoco.Renderer(model, self.height, self.width)
        except Exception as err:  # the GL backend's own errors are of many kinds
            backend = os.environ.get("MUJOCO_GL", "")
            raise RuntimeError(
                f"offscreen rendering could not start (MUJOCO_GL={backend!r}): {err}. Set "
                "MUJOCO_GL=egl (Debian: apt-get install libegl1 libgl1-mesa-dri) or "
                "MUJOCO_GL=osmesa (apt-get install libosmesa6) before mujoco is imported."
            ) from err
        flags = self._renderer.scene.flags
        flags[mujoco.mjtRndFlag.mjRND_SHADOW] = bool(shadows)
        flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = bool(reflections)

    def __enter__(self) -> SceneRenderer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        r = getattr(self, "_renderer", None)
        if r is not None:
            r.close()
            self._renderer = None

    def set_state(
        self,
        qpos: np.ndarray,
        body_pos: np.ndarray | None = None,
        body_quat: np.ndarray | None = None,
    ) -> None:
        """Place the scene: body placement (the model's own when None), then ``qpos``."""
        m, d = self.model, self.data
        m.body_pos[:] = self._body0[0] if body_pos is None else body_pos
        m.body_quat[:] = self._body0[1] if body_quat is None else body_quat
        q = np.asarray(qpos)
        if q.shape != (m.nq,):
            raise ConfigError(f"qpos must have shape ({m.nq},), got {q.shape}")
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)  # subtree centres, which tracking cameras and lights use
        mujoco.mj_camlight(m, d)
        if m.ntendon:
            mujoco.mj_tendon(m, d)

    def render(self, camera: mujoco.MjvCamera | int | str = -1) -> np.ndarray:
        """An RGB image (height, width, 3) uint8 of the current state from ``camera``."""
        if self._renderer is None:
            raise RuntimeError("the renderer is closed")
        self._renderer.update_scene(self.data, camera)
        return self._renderer.render().copy()

    def project(self, points: Sequence[Sequence[float]] | np.ndarray) -> np.ndarray:
        """Pixel (column, row) of world ``points`` (k, 3) in the last rendered view.

        Uses the OpenGL camera of the last :meth:`render`; a point behind the camera gives
        NaN.
        """
        if self._renderer is None:
            raise RuntimeError("the renderer is closed")
        p = np.atleast_2d(np.asarray(points, dtype=float))
        scn = self._renderer.scene
        cam = mujoco.mjv_averageCamera(scn.camera[0], scn.camera[1])  # the two eyes' mean
        fwd, up = np.asarray(cam.forward), np.asarray(cam.up)
        right = np.cross(fwd, up)
        rel = p - np.asarray(cam.pos)
        z = rel @ fwd
        half_h = 0.5 * (cam.frustum_top - cam.frustum_bottom)
        half_w = cam.frustum_width if cam.frustum_width > 0 else half_h * self.width / self.height
        with np.errstate(divide="ignore", invalid="ignore"):
            x = (rel @ right) * cam.frustum_near / z
            y = (rel @ up) * cam.frustum_near / z
        col = (x - (cam.frustum_center - half_w)) / (2.0 * half_w) * self.width
        row = (cam.frustum_top - y) / (cam.frustum_top - cam.frustum_bottom) * self.height
        out = np.stack([col, row], axis=1)
        out[z <= 0] = np.nan
        return out


def render_frames(
    scene: mujoco.MjModel | TaskEnv,
    states: Rollout | np.ndarray,
    camera: mujoco.MjvCamera | int | str = -1,
    size: tuple[int, int] = VIDEO_PANEL_SIZE,
    **renderer_options: Any,
) -> np.ndarray:
    """Every state of ``states`` rendered: (n, height, width, 3) uint8.

    ``states`` is a :class:`Rollout` (its body placement is used) or a (n, nq) array.
    """
    model = _model_of(scene)
    if not isinstance(states, Rollout):
        q = np.asarray(states)
        if q.ndim != 2:
            raise ConfigError(f"states must be a Rollout or an (n, nq) array, got {q.shape}")
        states = Rollout(np.arange(q.shape[0]) / VIDEO_FPS, q, VIDEO_FPS)
    states.check_model(model)
    with SceneRenderer(model, size, **renderer_options) as r:
        out = np.empty((states.n, r.height, r.width, 3), dtype=np.uint8)
        for i in range(states.n):
            r.set_state(states.qpos[i], states.body_pos, states.body_quat)
            out[i] = r.render(camera)
    return out


def _copy_camera(cam: mujoco.MjvCamera) -> mujoco.MjvCamera:
    out = mujoco.MjvCamera()
    out.type, out.fixedcamid, out.trackbodyid = cam.type, cam.fixedcamid, cam.trackbodyid
    out.lookat[:] = cam.lookat
    out.distance, out.azimuth, out.elevation = cam.distance, cam.azimuth, cam.elevation
    return out


def task_camera(env: TaskEnv, *, zoom_out: float = 1.35) -> mujoco.MjvCamera:
    """The task's own camera (:meth:`TaskEnv.camera`) moved back by ``zoom_out``, so the
    whole follower stays in the frame through the periodic motion."""
    if not (isinstance(zoom_out, int | float) and 0.2 <= zoom_out <= 5.0):
        raise ConfigError(f"zoom_out must be a factor from 0.2 to 5, got {zoom_out!r}")
    cam = _copy_camera(env.camera())
    cam.distance *= float(zoom_out)
    cam.lookat[2] += 0.06 * (float(zoom_out) - 1.0) / 0.35  # a little higher: the arm's top
    return cam


def _base_positions(model: mujoco.MjModel) -> dict[str, np.ndarray]:
    out = {}
    for side in ("leader", "follower"):
        bid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, f"{side}_base")
        if bid >= 0:
            out[side] = model.body_pos[bid].copy()
    return out


def bilateral_camera(env: TaskEnv) -> mujoco.MjvCamera:
    """One view of both arms of a demonstration scene (best at 16:9, e.g. 640 x 360).

    Seen from in front of the follower and to its outer side, from above: the follower and
    its task objects in the foreground on the right, the leader behind it on the left, both
    arms in three-quarter profile so that their strokes along x move across the picture.
    """
    bases = _base_positions(env.model)
    if set(bases) != {"leader", "follower"}:
        raise ConfigError("bilateral_camera needs a scene with both arms (make_task(mode='demo'))")
    mid = 0.5 * (bases["leader"] + bases["follower"])
    spacing = float(np.linalg.norm(bases["follower"] - bases["leader"]))
    cam = mujoco.MjvCamera()
    cam.lookat[:] = mid + np.array([0.2, 0.05, 0.15])
    cam.distance = 0.7 + spacing
    cam.azimuth, cam.elevation = 235.0, -28.0
    return cam


def arm_labels(env: TaskEnv) -> list[tuple[str, np.ndarray]]:
    """``("leader", point)``, ``("follower", point)``: where to write each arm's name (just
    in front of its base, on the floor) for :class:`Panel`'s ``labels``."""
    return [
        (side, pos + np.array([0.14, 0.0, 0.0])) for side, pos in _base_positions(env.model).items()
    ]


@functools.lru_cache(maxsize=8)
def _font(size: int) -> Any:
    from PIL import ImageFont

    return ImageFont.load_default(size=size)


def label_frame(
    image: np.ndarray,
    *,
    title: str = "",
    lines: Sequence[str] = (),
    anchors: Sequence[tuple[str, tuple[float, float]]] = (),
) -> np.ndarray:
    """``image`` (h, w, 3) uint8 with text on it: ``title`` on a dark band at the top left,
    ``lines`` at the bottom left, each ``anchors`` text centred on its pixel (column, row)."""
    from PIL import Image, ImageDraw

    img = np.asarray(image)
    if img.ndim != 3 or img.shape[2] != 3 or img.dtype != np.uint8:
        raise ConfigError(f"image must be (h, w, 3) uint8, got {img.shape} {img.dtype}")
    h, w = img.shape[:2]
    big, small = _font(max(10, round(h / 15))), _font(max(9, round(h / 19)))
    pad = max(3, round(h / 80))
    items: list[tuple[tuple[float, float], str, Any, str]] = []
    if title:
        items.append(((2 * pad, 2 * pad), title, big, "la"))
    y = h - 2 * pad
    for text in reversed([s for s in lines if s]):
        items.append(((2 * pad, y), text, small, "ld"))
        y -= small.size + 3 * pad
    for text, (col, row) in anchors:
        if math.isfinite(col) and math.isfinite(row):
            col = min(max(col, 0.1 * w), 0.9 * w)
            row = min(max(row, 0.15 * h), 0.9 * h)
            items.append(((col, row), text, small, "mm"))
    out = img.copy()
    for xy, text, font, anchor in items:  # darken a box behind each text (about 40 %)
        x0, y0, x1, y1 = font.getbbox(text, anchor=anchor)
        c0, r0 = max(0, int(xy[0] + x0 - pad)), max(0, int(xy[1] + y0 - pad))
        c1, r1 = min(w, int(xy[0] + x1 + pad + 1)), min(h, int(xy[1] + y1 + pad + 1))
        box = out[r0:r1, c0:c1]
        box[:] = (box.astype(np.uint16) * 2 // 5).astype(np.uint8)
    pic = Image.fromarray(out)
    draw = ImageDraw.Draw(pic)
    for xy, text, font, anchor in items:
        draw.text(xy, text, font=font, fill=(255, 255, 255), anchor=anchor)
    return np.asarray(pic)


@dataclasses.dataclass(frozen=True, eq=False)
class Panel:
    """One scene of a video.

    ``scene``: the model (or TaskEnv) the rollout was recorded in; ``camera``: a free
    camera, a camera id or name; ``note``: a line under the time, one string for the whole
    clip or one per state of ``rollout`` (a live value); ``labels``: ``(text, world point)``
    written where the point appears (e.g. :func:`arm_labels`); ``end_note``: what to say
    once the rollout has ended (e.g. why the attempt stopped), its last frame held.
    """

    scene: mujoco.MjModel | TaskEnv
    rollout: Rollout
    title: str
    camera: mujoco.MjvCamera | int | str = -1
    note: str | Sequence[str] = ""
    labels: Sequence[tuple[str, Sequence[float]]] = ()
    end_note: str = ""

    def __post_init__(self) -> None:
        if not isinstance(self.rollout, Rollout):
            raise ConfigError(f"rollout must be a Rollout, got {type(self.rollout).__name__}")
        self.rollout.check_model(_model_of(self.scene))
        if not isinstance(self.title, str):
            raise ConfigError(f"title must be a string, got {self.title!r}")
        if not isinstance(self.note, str):
            notes = list(self.note)
            if len(notes) != self.rollout.n or not all(isinstance(s, str) for s in notes):
                raise ConfigError(
                    f"note must be a string or one string per state ({self.rollout.n}), "
                    f"got {len(notes)} items"
                )
        for item in self.labels:
            if not (len(item) == 2 and isinstance(item[0], str) and np.shape(item[1]) == (3,)):
                raise ConfigError(f"labels must be (text, (x, y, z)) pairs, got {item!r}")

    def note_at(self, i: int) -> str:
        return self.note if isinstance(self.note, str) else self.note[i]


@dataclasses.dataclass(frozen=True)
class Video:
    """An encoded video and what it took: ``n_renders`` scenes rendered in ``render_s``,
    labelled and laid out in ``text_s``, and ``encode_s`` spent waiting for the encoder
    (seconds of wall time)."""

    path: Path
    poster: Path
    width: int
    height: int
    fps: float
    n_frames: int
    n_renders: int
    render_s: float
    text_s: float
    encode_s: float

    @property
    def duration(self) -> float:
        return self.n_frames / self.fps

    @property
    def size_bytes(self) -> int:
        return self.path.stat().st_size


_GAP = 4  # pixels between panels


def grid_layout(
    n_panels: int, size: tuple[int, int], columns: int | None = None
) -> tuple[int, int, list[tuple[int, int]]]:
    """(frame width, frame height, the (column, row) pixel of each cell's top left corner)
    of ``n_panels`` cells of ``size`` filled row by row, ``columns`` to a row (default: all
    in one row), :data:`_GAP` pixels between cells; the frame is rounded up to even sizes
    (yuv420p).  The cells beyond ``n_panels`` of the last row are the spare ones."""
    if not isinstance(n_panels, int) or isinstance(n_panels, bool) or n_panels < 1:
        raise ConfigError(f"n_panels must be a positive integer, got {n_panels!r}")
    w, h = _check_size(size)
    if columns is None:
        columns = n_panels
    if not isinstance(columns, int) or isinstance(columns, bool) or not 1 <= columns <= n_panels:
        raise ConfigError(
            f"columns must be an integer from 1 to the number of panels ({n_panels}), or None "
            f"for one row, got {columns!r}"
        )
    n_cells = -(-n_panels // columns) * columns
    cells = [((k % columns) * (w + _GAP), (k // columns) * (h + _GAP)) for k in range(n_cells)]
    rows = n_cells // columns
    total_w = columns * w + (columns - 1) * _GAP
    total_h = rows * h + (rows - 1) * _GAP
    return total_w + total_w % 2, total_h + total_h % 2, cells


def legend_cell(lines: Sequence[str], size: tuple[int, int]) -> np.ndarray:
    """A white cell of ``size`` with ``lines`` in dark text, each a paragraph wrapped at its
    words to the cell's width, in the size of a panel's notes (:func:`label_frame`); a
    paragraph that begins with ``"# "`` is a heading (the titles' size).  A text that does not
    fit is refused."""
    from PIL import Image, ImageDraw

    w, h = _check_size(size)
    if isinstance(lines, str) or not all(isinstance(s, str) for s in lines):
        raise ConfigError(
            f"legend must be a sequence of strings (one per paragraph), got {lines!r}"
        )
    big, small = _font(max(10, round(h / 15))), _font(max(9, round(h / 19)))
    pad = max(3, round(h / 80))
    pic = Image.new("RGB", (w, h), (255, 255, 255))
    draw = ImageDraw.Draw(pic)
    x, y, width = 3 * pad, 3 * pad, w - 6 * pad
    for para in lines:
        font = big if para.startswith("# ") else small
        words, row = (para[2:] if para.startswith("# ") else para).split(), ""
        rows = []
        for word in words:
            trial = f"{row} {word}" if row else word
            if row and draw.textlength(trial, font=font) > width:
                rows.append(row)
                row = word
            else:
                row = trial
        rows.append(row)
        for text in rows:
            if draw.textlength(text, font=font) > width or y + font.size > h - 2 * pad:
                raise ConfigError(
                    f"the legend does not fit in a {w} x {h} cell (at {text!r}): shorten it"
                )
            draw.text((x, y), text, font=font, fill=(20, 20, 20))
            y += font.size + pad
        y += 2 * pad
    return np.asarray(pic)


def check_mp4_path(path: Path | str) -> Path:
    p = Path(path)
    if p.suffix != ".mp4":
        raise ConfigError(f"path must name an .mp4 file, got {str(path)!r}")
    return p


def render_video(
    panels: Sequence[Panel],
    path: Path | str,
    *,
    size: tuple[int, int] = VIDEO_PANEL_SIZE,
    start: float | None = None,
    duration: float | None = None,
    crf: int = VIDEO_CRF,
    preset: str = VIDEO_PRESET,
    poster_time: float | None = None,
    show_time: bool = True,
    columns: int | None = None,
    legend: Sequence[str] = (),
    **renderer_options: Any,
) -> Video:
    """Render ``panels`` (each ``size``) into an H.264 MP4 at ``path``, with a PNG poster of
    the same name.

    The panels fill a grid row by row, ``columns`` to a row (default: all side by side), 4
    pixels between cells (:func:`grid_layout`); a spare cell of the last row is white, the
    first one holding ``legend`` (:func:`legend_cell`) if given.

    The clip covers ``start`` to ``start + duration`` of the rollouts' time (default: from
    the earliest first state to the latest last one) at the rollouts' common fps; a panel
    whose rollout has ended holds its last frame and shows its ``end_note``.  The poster is
    the frame at ``poster_time`` (default: the middle of the clip).  Every argument is
    checked before anything is rendered; the files are written atomically.
    """
    import imageio_ffmpeg

    panels = list(panels)
    if not panels or not all(isinstance(p, Panel) for p in panels):
        raise ConfigError("panels must be a non-empty sequence of Panel")
    out = check_mp4_path(path)
    w, h = _check_size(size)
    if w % 2 or h % 2:
        raise ConfigError(f"size must be even in both directions (yuv420p), got {size!r}")
    fps_set = {p.rollout.fps for p in panels}
    if len(fps_set) != 1:
        raise ConfigError(f"the panels' rollouts must share one fps, got {sorted(fps_set)}")
    fps = fps_set.pop()
    if not (isinstance(crf, int) and 0 <= crf <= 51):
        raise ConfigError(f"crf must be an integer 0 (lossless) to 51, got {crf!r}")
    presets = ("ultrafast", "superfast", "veryfast", "faster", "fast", "medium", "slow")
    if preset not in presets:
        raise ConfigError(f"preset must be one of {list(presets)}, got {preset!r}")
    if start is not None and not (isinstance(start, int | float) and math.isfinite(start)):
        raise ConfigError(f"start must be a time in seconds, got {start!r}")
    t0 = min(float(p.rollout.times[0]) for p in panels) if start is None else float(start)
    if duration is None:
        t_end = max(float(p.rollout.times[-1]) + 1.0 / fps for p in panels)
        duration = t_end - t0
    if not (isinstance(duration, int | float) and 0 < duration <= 600):
        raise ConfigError(f"duration must be in (0, 600] s, got {duration!r}")
    total_w, total_h, cells = grid_layout(len(panels), (w, h), columns)
    spare = cells[len(panels) :]
    legend_img = None
    if isinstance(legend, str) or len(legend):
        if not spare:
            rows = "one row" if columns is None else f"{columns} columns"
            raise ConfigError(
                f"a legend needs a spare cell: {len(panels)} panels in {rows} leave none"
            )
        legend_img = legend_cell(legend, (w, h))
    n_frames = max(1, round(float(duration) * fps))
    poster_k = n_frames // 2 if poster_time is None else round((poster_time - t0) * fps)
    if not 0 <= poster_k < n_frames:
        raise ConfigError(
            f"poster_time {poster_time!r} is outside the clip [{t0}, {t0 + duration})"
        )

    renderers: dict[int, SceneRenderer] = {}
    poster = out.with_suffix(".png")
    tmp = out.with_name(f".tmp-{out.name}")
    timing = {"render": 0.0, "text": 0.0, "encode": 0.0}
    n_renders = 0
    poster_frame: list[np.ndarray] = []

    def frames() -> Iterator[np.ndarray]:
        nonlocal n_renders
        shown: list[tuple[int, bool] | None] = [None] * len(panels)
        canvas = np.full((total_h, total_w, 3), 255, dtype=np.uint8)
        if legend_img is not None:
            x, y = spare[0]
            canvas[y : y + h, x : x + w] = legend_img
        for k in range(n_frames):
            t = t0 + k / fps
            for j, p in enumerate(panels):
                ro = p.rollout
                i = int(np.clip(round((t - ro.times[0]) * fps), 0, ro.n - 1))
                ended = t > ro.times[-1] + 0.5 / fps
                if shown[j] == (i, ended):
                    continue  # the same state and text as the frame before: keep it
                tic = time.perf_counter()
                r = renderers[id(_model_of(p.scene))]
                r.set_state(ro.qpos[i], ro.body_pos, ro.body_quat)
                img = r.render(p.camera)
                anchors = []
                if p.labels:
                    pix = r.project([pt for _, pt in p.labels])
                    names = [s for s, _ in p.labels]
                    anchors = [(s, (c, rw)) for s, (c, rw) in zip(names, pix, strict=True)]
                n_renders += 1
                tac = time.perf_counter()
                timing["render"] += tac - tic
                lines = []
                if show_time:
                    lines.append(f"t {ro.times[i]:5.2f} s" + ("  (ended)" if ended else ""))
                lines.append(p.end_note if ended and p.end_note else p.note_at(i))
                x, y = cells[j]
                canvas[y : y + h, x : x + w] = label_frame(
                    img, title=p.title, lines=lines, anchors=anchors
                )
                shown[j] = (i, ended)
                timing["text"] += time.perf_counter() - tac
            if k == poster_k:
                poster_frame.append(canvas.copy())
            yield canvas

    out.parent.mkdir(parents=True, exist_ok=True)
    try:
        for p in panels:
            m = _model_of(p.scene)
            if id(m) not in renderers:
                renderers[id(m)] = SceneRenderer(m, (w, h), **renderer_options)
        writer = imageio_ffmpeg.write_frames(
            str(tmp),
            (total_w, total_h),
            fps=fps,
            codec="libx264",
            pix_fmt_in="rgb24",
            pix_fmt_out="yuv420p",
            quality=None,
            macro_block_size=2,
            ffmpeg_log_level="error",
            output_params=[
                *("-preset", preset, "-crf", str(crf), "-tune", "animation"),
                *("-threads", "1", "-movflags", "+faststart", "-f", "mp4"),
            ],
        )
        writer.send(None)
        for frame in frames():
            tic = time.perf_counter()
            writer.send(frame)
            timing["encode"] += time.perf_counter() - tic
        tic = time.perf_counter()
        writer.close()
        timing["encode"] += time.perf_counter() - tic
        from PIL import Image

        os.replace(tmp, out)
        pic = Image.fromarray(poster_frame[0])
        atomic_write(poster, lambda fh: pic.save(fh, format="PNG"))
    finally:
        for r in renderers.values():
            r.close()
        if tmp.exists():
            tmp.unlink()
    return Video(
        out,
        poster,
        total_w,
        total_h,
        fps,
        n_frames,
        n_renders,
        timing["render"],
        timing["text"],
        timing["encode"],
    )
