"""Rollout videos: saved states, offscreen frames, text, H.264 files, and the book's checks."""

from __future__ import annotations

import dataclasses
import shutil
from pathlib import Path

import imageio_ffmpeg
import mujoco
import numpy as np
import pytest
from PIL import Image

from vfilc.book import reproduce, videos
from vfilc.core.config import CONTROL_HZ, ConfigError
from vfilc.media import mp4, render
from vfilc.sim import rollout as rollouts

ROOT = Path(__file__).resolve().parent.parent

# A red box on a slide along x over a grey floor, a blue ball on a fixed body, one light.
TINY = """
<mujoco>
  <visual><global offwidth="64" offheight="64"/></visual>
  <worldbody>
    <light pos="0 0 3" dir="0 0 -1"/>
    <geom type="plane" size="1 1 0.1" rgba="0.3 0.3 0.3 1"/>
    <body name="box" pos="0 0 0.05">
      <joint name="x" type="slide" axis="1 0 0"/>
      <geom type="box" size="0.05 0.05 0.05" rgba="1 0 0 1"/>
    </body>
    <body name="ball" pos="0 0.25 0.05">
      <geom type="sphere" size="0.04" rgba="0 0 1 1"/>
    </body>
  </worldbody>
</mujoco>
"""
SIZE = (160, 120)


@pytest.fixture(scope="module")
def tiny() -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_string(TINY)


def top_camera() -> mujoco.MjvCamera:
    cam = mujoco.MjvCamera()
    cam.lookat[:] = (0.0, 0.1, 0.0)
    cam.distance, cam.azimuth, cam.elevation = 1.2, 90.0, -89.0
    return cam


def rollout(xs, fps=25.0, **meta) -> rollouts.Rollout:
    q = np.asarray(xs, dtype=float).reshape(-1, 1)
    return rollouts.Rollout(np.arange(len(q)) / fps, q, fps, meta=meta)


def centroid(img: np.ndarray, channel: int) -> np.ndarray:
    """(column, row) centre of the pixels of a saturated primary colour."""
    others = [c for c in range(3) if c != channel]
    x = img.astype(int)
    mask = x[..., channel] - x[..., others].max(axis=-1) > 80
    assert mask.sum() > 20, "the coloured object is not in the picture"
    rows, cols = np.nonzero(mask)
    return np.array([cols.mean(), rows.mean()])


# --- rollouts ---------------------------------------------------------------------------------


def test_rollout_round_trip_keeps_states_placement_and_meta(tmp_path, tiny):
    q = np.array([[0.0], [0.1], [0.2]])
    tiny.body_pos[2] = (0.1, 0.3, 0.05)  # a placed fixed body, as the tasks do
    try:
        ro = rollouts.Rollout.from_model(tiny, [2.0, 2.04, 2.08], q, meta={"f_res": 1.21})
    finally:
        tiny.body_pos[2] = (0.0, 0.25, 0.05)
    path = rollouts.save_rollout(tmp_path / "a.npz", ro)
    back = rollouts.load_rollout(path, tiny)
    assert back.qpos.dtype == np.float32 and back.qpos.shape == (3, 1)
    np.testing.assert_array_equal(back.qpos, q.astype(np.float32))
    np.testing.assert_allclose(back.times, [2.0, 2.04, 2.08])
    np.testing.assert_allclose(back.body_pos[2], (0.1, 0.3, 0.05))
    assert back.meta == {"f_res": 1.21} and back.fps == 25.0
    assert back.duration == pytest.approx(3 / 25)


@pytest.mark.parametrize(
    ("times", "qpos", "message"),
    [
        ([0.0, 0.04], [[0.0]], r"qpos must have shape \(n, nq\) with n = len\(times\) = 2"),
        ([0.0, 0.04, 0.1], [[0.0]] * 3, r"evenly spaced at 1/fps = 0\.04.*row 1"),
        ([0.0, 0.04], [[0.0], [np.nan]], r"row 1 \(t = 0\.040 s\) is not"),
        ([], np.zeros((0, 1)), "non-empty"),
    ],
)
def test_rollout_refuses_bad_states(times, qpos, message):
    with pytest.raises(ConfigError, match=message):
        rollouts.Rollout(times, qpos, 25)


def test_rollout_refuses_bad_fps_meta_and_another_scene(tiny):
    with pytest.raises(ConfigError, match=r"fps must be in \(0, 500\]"):
        rollouts.Rollout([0.0], [[0.0]], 0)
    with pytest.raises(ConfigError, match="meta must hold JSON values"):
        rollouts.Rollout([0.0], [[0.0]], 25, meta={"x": object()})
    with pytest.raises(ConfigError, match="nq = 2 but the model has nq = 1"):
        rollouts.Rollout([0.0], [[0.0, 0.0]], 25).check_model(tiny)


def test_load_rollout_names_the_file_and_what_is_wrong(tmp_path, tiny):
    with pytest.raises(ConfigError, match=r"must name a \.npz file"):
        rollouts.load_rollout(tmp_path / "a.json")
    with pytest.raises(ConfigError, match="does not exist"):
        rollouts.load_rollout(tmp_path / "none.npz")
    np.savez(tmp_path / "other.npz", times=np.zeros(2))
    with pytest.raises(ConfigError, match=r"other\.npz is not a rollout file: it lacks \['format'"):
        rollouts.load_rollout(tmp_path / "other.npz")
    path = rollouts.save_rollout(tmp_path / "two.npz", rollouts.Rollout([0.0], [[0.0, 1.0]], 25))
    with pytest.raises(ConfigError, match=r"two\.npz: the rollout has nq = 2"):
        rollouts.load_rollout(path, tiny)
    with np.load(path) as z:
        fields = dict(z)
    fields["version"] = np.array(99)
    np.savez(tmp_path / "old.npz", **fields)
    with pytest.raises(ConfigError, match="layout version 99"):
        rollouts.load_rollout(tmp_path / "old.npz")


def test_window_keeps_the_states_in_the_interval():
    ro = rollout(np.arange(10) * 0.01)  # t = 0, 0.04, ..., 0.36
    w = ro.window(0.08, 0.12)
    np.testing.assert_allclose(w.times, [0.08, 0.12, 0.16])
    np.testing.assert_allclose(w.qpos[:, 0], [0.02, 0.03, 0.04], rtol=1e-6)
    with pytest.raises(ConfigError, match="no state in"):
        ro.window(5.0, 1.0)


def test_recorder_keeps_every_twentieth_tick_and_refuses_a_gap(tiny):
    data = mujoco.MjData(tiny)
    rec = rollouts.RolloutRecorder(tiny, fps=25)
    kept = []
    for k in range(CONTROL_HZ + 1):  # one second of 500 Hz ticks, both ends included
        data.qpos[0] = k * 1e-3
        if rec.record(k / CONTROL_HZ, data.qpos):
            kept.append(k)
    assert kept == list(range(0, CONTROL_HZ + 1, 20))
    ro = rec.rollout(task="tiny")
    assert ro.n == 26 and ro.meta == {"task": "tiny"}
    np.testing.assert_allclose(ro.qpos[:, 0], np.array(kept) * 1e-3, rtol=1e-6)
    with pytest.raises(ConfigError, match="from frame 25 to frame 27"):
        rec.record(27 / 25, data.qpos)
    with pytest.raises(ConfigError, match="must divide the control rate"):
        rollouts.RolloutRecorder(tiny, fps=30)
    with pytest.raises(ConfigError, match="nothing recorded"):
        rollouts.RolloutRecorder(tiny).rollout()


# --- frames -----------------------------------------------------------------------------------


def test_frames_follow_qpos_and_the_projection_finds_the_box(tiny):
    frames = render.render_frames(tiny, rollout([0.0, 0.0, 0.2]), top_camera(), SIZE)
    assert frames.shape == (3, SIZE[1], SIZE[0], 3) and frames.dtype == np.uint8
    np.testing.assert_array_equal(frames[0], frames[1])  # same state, same picture
    assert np.abs(frames[2].astype(int) - frames[0]).sum() > 0
    with render.SceneRenderer(tiny, SIZE) as r:
        for x, img in ((0.0, frames[0]), (0.2, frames[2])):
            r.set_state(np.array([x]))
            np.testing.assert_array_equal(r.render(top_camera()), img)
            where = r.project([[x, 0.0, 0.1]])[0]  # the box's top face
            assert np.linalg.norm(centroid(img, 0) - where) < 3.0
    # 0.2 m along x moves the box across the picture, the ball stays
    assert abs(centroid(frames[2], 0)[0] - centroid(frames[0], 0)[0]) > 15
    np.testing.assert_allclose(centroid(frames[2], 2), centroid(frames[0], 2), atol=0.5)


def test_the_rollouts_body_placement_is_rendered(tiny):
    moved = tiny.body_pos.copy()
    moved[2] = (0.2, 0.25, 0.05)
    ro = rollouts.Rollout([0.0], [[0.0]], 25, body_pos=moved, body_quat=tiny.body_quat.copy())
    a = render.render_frames(tiny, rollout([0.0]), top_camera(), SIZE)[0]
    b = render.render_frames(tiny, ro, top_camera(), SIZE)[0]
    assert abs(centroid(b, 2)[0] - centroid(a, 2)[0]) > 15
    np.testing.assert_allclose(tiny.body_pos[2], (0.0, 0.25, 0.05))  # model left alone


def test_text_is_drawn_where_it_is_asked_for(tiny):
    img = render.render_frames(tiny, rollout([0.0]), top_camera(), SIZE)[0]
    labelled = render.label_frame(img, title="VFILC it 10", lines=["f_res 1.21 Hz"])
    changed = np.any(labelled != img, axis=-1)
    h, w = img.shape[:2]
    assert changed[: h // 4, : w // 2].sum() > 50  # the title, top left
    assert changed[3 * h // 4 :, : w // 2].sum() > 50  # the note, bottom left
    assert not changed[h // 4 : 3 * h // 4, :].any()  # nothing in the middle band
    white = np.all(labelled[: h // 4, : w // 2] > 230, axis=-1).sum()
    assert white > 20  # white letters
    anchored = render.label_frame(img, anchors=[("leader", (w / 2, h / 2))])
    changed = np.any(anchored != img, axis=-1)
    rows, cols = np.nonzero(changed)
    assert abs(cols.mean() - w / 2) < 4 and abs(rows.mean() - h / 2) < 4


# --- videos -----------------------------------------------------------------------------------


def decode(path: Path) -> tuple[dict, np.ndarray]:
    gen = imageio_ffmpeg.read_frames(str(path))
    meta = next(gen)
    w, h = meta["size"]
    frames = np.stack([np.frombuffer(f, np.uint8).reshape(h, w, 3) for f in gen])
    return meta, frames


def test_video_is_h264_mp4_of_the_right_length_with_a_poster(tmp_path, tiny):
    ro = rollout(np.linspace(-0.2, 0.2, 30))
    v = render.render_video(
        [render.Panel(tiny, ro, "one", top_camera(), note="f_res 1.00 Hz")],
        tmp_path / "clip.mp4",
        size=SIZE,
    )
    assert v.n_frames == 30 and v.duration == pytest.approx(1.2)
    info = mp4.mp4_info(v.path)
    assert info.major_brand == "isom" and info.video_codecs == ("avc1",)
    assert info.duration_s == pytest.approx(30 / 25, abs=0.02)
    assert info.faststart
    track = next(t for t in info.tracks if t["handler"] == "vide")
    assert (track["width"], track["height"], track["samples"]) == (*SIZE, 30)
    assert imageio_ffmpeg.count_frames_and_secs(str(v.path)) == (30, pytest.approx(1.2))
    meta, frames = decode(v.path)
    assert meta["pix_fmt"].startswith("yuv420p") and frames.shape == (30, SIZE[1], SIZE[0], 3)
    poster = np.asarray(Image.open(v.poster).convert("RGB"))
    assert v.poster == tmp_path / "clip.png" and poster.shape == frames[15].shape
    assert np.abs(poster.astype(int) - frames[15]).mean() < 6  # the middle frame
    assert (
        np.abs(poster.astype(int) - frames[0]).mean()
        > np.abs(poster.astype(int) - frames[15]).mean()
    )
    assert not list(tmp_path.glob(".tmp-*"))


def test_side_by_side_holds_the_shorter_rollout_at_its_end(tmp_path, tiny):
    short, long = rollout(np.linspace(0, 0.1, 10)), rollout(np.linspace(-0.2, 0.2, 20))
    panels = [
        render.Panel(tiny, short, "VFIL it 1", top_camera(), end_note="stopped: speed_limit"),
        render.Panel(tiny, long, "VFILC it 10", top_camera(), note=[f"{i}" for i in range(20)]),
    ]
    v = render.render_video(panels, tmp_path / "pair.mp4", size=SIZE)
    assert (v.width, v.height, v.n_frames) == (2 * SIZE[0] + 4, SIZE[1], 20)
    assert v.n_renders == 10 + 1 + 20  # the held frame is drawn once more, with its end note
    _, frames = decode(v.path)
    left, right = frames[:, :, : SIZE[0]].astype(int), frames[:, :, SIZE[0] + 4 :].astype(int)
    assert np.abs(left[12] - left[18]).mean() < 1.0  # held
    assert np.abs(right[12] - right[18]).mean() > 1.0  # still moving
    assert np.abs(left[9] - left[12]).max() > 100  # the end note appears


def test_render_video_refuses_bad_arguments_before_rendering(tmp_path, tiny):
    panel = render.Panel(tiny, rollout([0.0, 0.1]), "p", top_camera())
    with pytest.raises(ConfigError, match=r"\.mp4"):
        render.render_video([panel], tmp_path / "clip.webm")
    with pytest.raises(ConfigError, match="even"):
        render.render_video([panel], tmp_path / "clip.mp4", size=(161, 120))
    with pytest.raises(ConfigError, match="share one fps"):
        other = render.Panel(tiny, rollout([0.0], fps=10), "q", top_camera())
        render.render_video([panel, other], tmp_path / "clip.mp4")
    with pytest.raises(ConfigError, match="crf"):
        render.render_video([panel], tmp_path / "clip.mp4", crf=60)
    with pytest.raises(ConfigError, match="one string per state"):
        render.Panel(tiny, rollout([0.0, 0.1]), "p", note=["a"])
    assert not list(tmp_path.iterdir())


def test_grid_puts_each_panel_in_its_cell_row_by_row_and_leaves_the_spare_cell_white(
    tmp_path, tiny
):
    w, h = SIZE
    xs = [-0.2, 0.0, 0.2]  # the red box somewhere else in each panel
    panels = [render.Panel(tiny, rollout([x] * 4), f"p{j}", top_camera()) for j, x in enumerate(xs)]
    v = render.render_video(panels, tmp_path / "grid.mp4", size=SIZE, columns=2, show_time=False)
    assert (v.width, v.height) == (2 * w + 4, 2 * h + 4)
    meta, frames = decode(v.path)
    assert tuple(meta["size"]) == (2 * w + 4, 2 * h + 4) and frames.shape[1:3] == (
        2 * h + 4,
        2 * w + 4,
    )
    poster = np.asarray(Image.open(v.poster).convert("RGB"))  # the canvas itself, lossless
    alone = [render.render_frames(tiny, rollout([x]), top_camera(), SIZE)[0] for x in xs]
    for (col, row), img in zip([(0, 0), (w + 4, 0), (0, h + 4)], alone, strict=True):
        cell = poster[row : row + h, col : col + w]
        np.testing.assert_allclose(centroid(cell, 0), centroid(img, 0), atol=1.0)
        # the cell is the panel's own picture (its title band aside)
        assert np.abs(cell[h // 4 :].astype(int) - img[h // 4 :]).mean() < 1.0
    assert np.all(poster[h + 4 :, w + 4 :] == 255)  # the spare cell
    assert np.all(poster[:, w : w + 4] == 255) and np.all(poster[h : h + 4] == 255)  # the gaps


def test_the_default_layout_is_one_row_and_one_column_stacks(tmp_path, tiny):
    one = [render.Panel(tiny, rollout([0.1] * 3), "one", top_camera(), note="n")]
    a = render.render_video(one, tmp_path / "a.mp4", size=SIZE)
    b = render.render_video(one, tmp_path / "b.mp4", size=SIZE, columns=1)
    assert (a.width, a.height) == (b.width, b.height) == SIZE
    assert np.array_equal(np.asarray(Image.open(a.poster)), np.asarray(Image.open(b.poster)))
    two = one + [render.Panel(tiny, rollout([-0.1] * 3), "two", top_camera())]
    row = render.render_video(two, tmp_path / "row.mp4", size=SIZE)
    col = render.render_video(two, tmp_path / "col.mp4", size=SIZE, columns=1)
    assert (row.width, row.height) == (2 * SIZE[0] + 4, SIZE[1])
    assert (col.width, col.height) == (SIZE[0], 2 * SIZE[1] + 4)
    pr, pc = (np.asarray(Image.open(v.poster).convert("RGB")) for v in (row, col))
    w, h = SIZE
    assert np.array_equal(pr[:, :w], pc[:h]) and np.array_equal(pr[:, w + 4 :], pc[h + 4 :])


def test_grid_layout_rounds_odd_frames_up_to_even_sizes():
    assert render.grid_layout(3, (160, 120), 2) == (
        324,
        244,
        [(0, 0), (164, 0), (0, 124), (164, 124)],
    )
    assert render.grid_layout(1, (160, 120)) == (160, 120, [(0, 0)])
    assert render.grid_layout(3, (18, 20), 3)[:2] == (62, 20)  # 3 * 18 + 2 * 4 = 62
    assert render.grid_layout(3, (18, 18), 1)[:2] == (18, 62)


def test_the_legend_is_written_in_the_spare_cell(tmp_path, tiny):
    w, h = SIZE
    panels = [render.Panel(tiny, rollout([x] * 2), "p", top_camera()) for x in (-0.1, 0.0, 0.1)]
    v = render.render_video(panels, tmp_path / "l.mp4", size=SIZE, columns=2,
                            legend=["# trial 0", "VFIL: stopped on grasp_lost"])  # fmt: skip
    cell = np.asarray(Image.open(v.poster).convert("RGB"))[h + 4 :, w + 4 :].astype(int)
    dark = cell.max(axis=-1) < 100
    assert dark[: h // 4].sum() > 30  # the heading and the line, dark on white at the top
    assert not dark[h // 2 :].any() and np.all(cell[h // 2 :] == 255)

    def text_lines(lines: list[str]) -> int:
        rows = np.nonzero((render.legend_cell(lines, SIZE).max(axis=-1) < 100).any(axis=1))[0]
        return 1 + int((np.diff(rows) > 1).sum())  # bands of rows with ink

    assert text_lines(["a few words"]) == 1
    assert text_lines(["a few words " * 3]) == 2  # one paragraph, wrapped at a word
    assert text_lines(["a few words", "more"]) == 2  # two paragraphs


def test_grid_and_legend_refuse_bad_arguments_before_rendering(tmp_path, tiny):
    panels = [render.Panel(tiny, rollout([0.0, 0.1]), "p", top_camera())] * 3
    for bad in (0, 4, 1.5, True, "2", -1):
        with pytest.raises(ConfigError, match=r"columns must be an integer from 1 to the number "
                           r"of panels \(3\)"):  # fmt: skip
            render.render_video(panels, tmp_path / "clip.mp4", size=SIZE, columns=bad)
    with pytest.raises(ConfigError, match="a legend needs a spare cell: 3 panels in one row"):
        render.render_video(panels, tmp_path / "clip.mp4", size=SIZE, legend=["x"])
    with pytest.raises(ConfigError, match="a legend needs a spare cell: 3 panels in 3 columns"):
        render.render_video(panels, tmp_path / "clip.mp4", size=SIZE, columns=3, legend=["x"])
    with pytest.raises(ConfigError, match="legend must be a sequence of strings"):
        render.render_video(panels, tmp_path / "clip.mp4", size=SIZE, columns=2, legend="x")
    with pytest.raises(ConfigError, match=r"the legend does not fit in a 160 x 120 cell"):
        render.render_video(panels, tmp_path / "clip.mp4", size=SIZE, columns=2,
                            legend=["many words here"] * 20)  # fmt: skip
    with pytest.raises(ConfigError, match="does not fit"):
        render.legend_cell(["a" * 80], SIZE)  # one word wider than the cell
    assert not list(tmp_path.iterdir())


@pytest.mark.slow
def test_a_wiping_scene_stepped_with_zero_control_becomes_a_clip(tmp_path):
    from vfilc.sim.tasks import make_task

    env = make_task("wiping", "h10cm", mode="autonomous")
    m, d = env.model, env.data
    rec = rollouts.RolloutRecorder(m)
    rec.record(d.time, d.qpos)
    for _ in range(round(1.0 / m.opt.timestep)):  # one second, no torque: the arm sags
        mujoco.mj_step(m, d)
        rec.record(d.time, d.qpos)
    ro = rollouts.load_rollout(rollouts.save_rollout(tmp_path / "zero.npz", rec.rollout()), m)
    assert ro.n == 26
    v = render.render_video(
        [render.Panel(env, ro, "zero control", render.task_camera(env))], tmp_path / "zero.mp4"
    )
    _, frames = decode(v.path)
    assert np.abs(frames[-1].astype(int) - frames[0]).mean() > 1.0
    assert mp4.mp4_info(v.path).duration_s == pytest.approx(26 / 25, abs=0.02)


def _h264(path: Path, n: int) -> Path:
    """``n`` black frames as H.264 in an MP4, written as FFmpeg does by default (moov last)."""
    w = imageio_ffmpeg.write_frames(str(path), SIZE, fps=25, codec="libx264", macro_block_size=1)
    w.send(None)
    for _ in range(n):
        w.send(np.zeros((SIZE[1], SIZE[0], 3), np.uint8))
    w.close()
    return path


def test_mp4_info_of_a_file_written_without_faststart(tmp_path):
    info = mp4.mp4_info(_h264(tmp_path / "slow.mp4", 5))
    assert info.video_codecs == ("avc1",) and not info.faststart
    assert info.major_brand == "isom" and "isom" in info.brands
    assert info.duration_s == pytest.approx(5 / 25, abs=0.02)
    track = next(t for t in info.tracks if t["handler"] == "vide")
    assert (track["width"], track["height"], track["samples"]) == (*SIZE, 5)
    assert mp4.video_file_problem(tmp_path / "slow.mp4") == ""


def test_a_file_the_book_cannot_play_gets_a_one_line_problem(tmp_path, monkeypatch):
    good = _h264(tmp_path / "good.mp4", 5).read_bytes()
    mkv = tmp_path / "other.mkv"
    w = imageio_ffmpeg.write_frames(str(mkv), SIZE, fps=25, codec="libx264", macro_block_size=1)
    w.send(None)
    w.send(np.zeros((SIZE[1], SIZE[0], 3), np.uint8))
    w.close()
    files = {
        "text.mp4": (b"not a movie at all", "does not start with an ftyp box"),
        "other.mkv": (mkv.read_bytes(), "does not start with an ftyp box"),
        "half.mp4": (good[: len(good) // 2], "runs past the end of the file"),
        "ftyp.mp4": (good[: int.from_bytes(good[:4], "big")], "not a complete movie"),
    }
    for name, (data, why) in files.items():
        (tmp_path / name).write_bytes(data)
        problem = mp4.video_file_problem(tmp_path / name)
        assert problem.startswith("is not a readable MP4") and why in problem, (name, problem)
        assert "\n" not in problem

    import av

    def refuse(*args, **kwargs):
        raise av.error.InvalidDataError(1094995529, "Invalid data", args[0])

    monkeypatch.setattr(av, "open", refuse)  # what FFmpeg's demuxer refuses is caught too
    problem = mp4.video_file_problem(tmp_path / "good.mp4")
    assert problem.startswith("is not a readable MP4 (FFmpeg cannot read") and "\n" not in problem


# --- the book ---------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def clip(tmp_path_factory, tiny) -> render.Video:
    out = tmp_path_factory.mktemp("clip")
    ro = rollout(np.linspace(-0.2, 0.2, 10))
    return render.render_video(
        [render.Panel(tiny, ro, "t", top_camera())], out / "clip.mp4", size=SIZE
    )


def test_show_video_publishes_the_files_with_paths_relative_to_the_page(tmp_path, clip):
    book = tmp_path / "book"
    html = videos.show_video(
        clip,
        caption="VFIL & VFILC",
        video_dir=book / "_static" / "videos",
        page_dir=book / "chapters",
    )
    (ref,) = videos.find_video_refs(html)
    assert ref.sources == ("../_static/videos/clip.mp4",)
    assert ref.poster == "../_static/videos/clip.png"
    assert (book / "chapters" / ref.sources[0]).resolve() == book / "_static/videos/clip.mp4"
    assert 'type="video/mp4"' in html and "controls" in html and 'preload="metadata"' in html
    assert "VFIL &amp; VFILC" in html
    # no side padding on the figure: a clip wider than the page's column fills all of it
    assert '<figure class="vfilc-video" style="padding-left: 0; padding-right: 0">' in html
    assert 'style="max-width: 100%; height: auto"' in html
    assert (book / "_static/videos/clip.png").is_file()


def test_show_video_refuses_a_file_that_is_not_a_video(tmp_path):
    (tmp_path / "x.mp4").write_bytes(b"not a movie")
    with pytest.raises(ConfigError, match=r"x\.mp4 is not a readable MP4"):
        videos.show_video(tmp_path / "x.mp4", video_dir=tmp_path / "v")


def test_problems_of_videos_in_pages(tmp_path, clip):
    site = tmp_path / "html"
    (site / "_static").mkdir(parents=True)
    (site / "chapters").mkdir()
    shutil.copy(clip.path, site / "_static" / "good.mp4")
    shutil.copy(clip.poster, site / "_static" / "good.png")
    (site / "_static" / "junk.mp4").write_bytes(b"\x00\x00\x00\x08free")
    mpeg4 = site / "_static" / "mpeg4.mp4"
    w = imageio_ffmpeg.write_frames(str(mpeg4), SIZE, fps=25, codec="mpeg4", macro_block_size=1)
    w.send(None)
    for _ in range(3):
        w.send(np.zeros((SIZE[1], SIZE[0], 3), np.uint8))
    w.close()

    def page(name: str, src: str, poster: str = "../_static/good.png") -> None:
        tag = videos.video_html(src, poster)
        (site / "chapters" / name).write_text(f"<html><body><p>x</p>{tag}</body></html>")

    page("a.html", "../_static/good.mp4")
    assert videos.built_video_problems(site) == (1, [])
    page("b.html", "../_static/gone.mp4")
    page("c.html", "../_static/junk.mp4")
    page("d.html", "../_static/mpeg4.mp4")
    page("e.html", "../_static/good.mp4", poster="../_static/gone.png")
    n, problems = videos.built_video_problems(site)
    assert n == 5 and len(problems) == 4
    text = "\n".join(problems)
    assert "chapters/b.html: video ../_static/gone.mp4" in text and "is missing" in text
    assert "junk.mp4" in text and "does not start with an ftyp box" in text
    assert "mpeg4.mp4" in text and "no H.264 (avc1) video track" in text
    assert "chapters/e.html: poster ../_static/gone.png" in text


def _video_book(tmp_path: Path, clip: render.Video) -> Path:
    """A book of one executed chapter that shows ``clip``, published the way chapters do."""
    import nbformat

    book = tmp_path / "book"
    (book / "chapters").mkdir(parents=True)
    (book / "_static").mkdir()
    shutil.copy(ROOT / "book" / "_static" / "favicon.svg", book / "_static")
    for name in ("_config.yml", "references.bib"):
        shutil.copy(ROOT / "book" / name, book)
    (book / "_toc.yml").write_text(
        "format: jb-book\nroot: intro\nchapters:\n  - file: chapters/01_clip\n"
    )
    (book / "intro.md").write_text("# Intro\n\nSee {doc}`chapters/01_clip`.\n")
    html = videos.show_video(
        clip, video_dir=book / "_static" / "videos", page_dir=book / "chapters"
    )
    nb = nbformat.v4.new_notebook()
    nb.metadata["kernelspec"] = {"name": "vfilc", "display_name": "vfilc", "language": "python"}
    out = nbformat.v4.new_output(
        "display_data", data={"text/html": html, "text/plain": "<video>"}, metadata={}
    )
    nb.cells = [
        nbformat.v4.new_markdown_cell("# A clip"),
        nbformat.v4.new_code_cell("videos.show_video(v)", outputs=[out], execution_count=1),
    ]
    nbformat.write(nb, book / "chapters" / "01_clip.ipynb")
    return book


def test_book_refuses_a_chapter_whose_video_is_missing(tmp_path, monkeypatch, clip):
    book = _video_book(tmp_path, clip)
    (book / "_static" / "videos" / "clip.mp4").unlink()
    monkeypatch.setattr(reproduce, "BOOK", book)
    with pytest.raises(ConfigError) as err:
        reproduce.build_book()
    text = str(err.value)
    assert "01_clip.ipynb: video ../_static/videos/clip.mp4" in text and "is missing" in text
    assert "Rerun the chapters" in text
    assert not (book / "_build").exists()  # refused before the build started


@pytest.mark.slow
def test_built_book_has_the_video_and_its_poster(tmp_path, monkeypatch, clip):
    book = _video_book(tmp_path, clip)
    monkeypatch.setattr(reproduce, "BOOK", book)
    monkeypatch.setattr(reproduce, "DATA_DIR", tmp_path / "data")  # keep timings.csv clean
    index = reproduce.build_book()
    site = index.parent
    page = site / "chapters" / "01_clip.html"
    refs = videos.find_video_refs(page.read_text())
    assert [r.sources for r in refs] == [("../_static/videos/clip.mp4",)]
    built = (page.parent / refs[0].sources[0]).resolve()
    assert built == site / "_static" / "videos" / "clip.mp4"
    info = mp4.mp4_info(built)
    assert info.video_codecs == ("avc1",) and info.duration_s > 0
    assert (page.parent / refs[0].poster).resolve().is_file()
    assert videos.built_video_problems(site) == (1, [])


# --- the comparison clip: which attempts, and what the text says of them ----------------------


def attempts_table(vfilc_rows, non_vfil_rows, *, f_cmd=1.4, condition="h10cm", n_iterations=4):
    """A results table of the wiping trial the chapter's clip shows (ci: trial 0 at 1.4 Hz on
    h10cm), from ``(iteration, attempt, f_res or a failure)`` per attempt, with a row of
    another trial that must not be picked up."""
    import pandas as pd

    def row(method, gain_set, it, at, what, trial=0):
        ok = not isinstance(what, str)
        return dict(method=method, condition=condition, f_cmd=f_cmd, gain_set=gain_set,
                    trial=trial, iteration=it, attempt=at, f_ref=f_cmd,
                    f_res=float(what) if ok else float("nan"), success=ok,
                    failure="" if ok else what, n_iterations=n_iterations)  # fmt: skip

    rows = [row("vfilc", "basic", *r) for r in vfilc_rows]
    rows += [row("non_vfil", "none", *r) for r in non_vfil_rows]
    rows += [row("vfilc", "basic", 1, 0, 9.99, trial=1), row("vfilc", "high", 1, 0, 8.88)]
    return pd.DataFrame(rows).sample(frac=1.0, random_state=0)  # in no particular order


def test_the_caption_says_what_each_attempt_did_from_the_table():
    from vfilc.media import clips

    table = attempts_table(
        [(1, 0, 1.25), (2, 0, "speed_limit"), (2, 1, 1.10), (3, 0, 1.12), (4, 0, "grasp_lost")],
        [(1, 0, "grasp_lost"), (1, 1, 0.90)],
    )
    shown = clips.shown_attempts("wiping", "ci", table)
    assert [a.title for a in shown] == ["VFIL (iteration 1)", "VFILC (iteration 3)", "non-VFIL"]
    assert [a.key for a in shown] == [(1, 0), (3, 0), (1, 0)]
    text = clips.clip_summary("wiping", "ci", table)
    assert text.startswith("The wiping task, trial 0 at 1.4 Hz on h10cm, VFILC with the basic")
    assert "VFIL (iteration 1): reached f_res 1.25 Hz, 89 % of the 1.4 Hz command." in text
    assert (
        "VFILC (iteration 3), its last successful attempt: reached f_res 1.12 Hz, 80 % of the "
        "1.4 Hz command." in text
    )
    assert (
        "non-VFIL: stopped on grasp_lost; its retry 1 (not shown) reached f_res 0.90 Hz, 64 % of "
        "the 1.4 Hz command." in text
    )
    assert text.endswith(
        "VFILC's iteration 3 is slower than VFIL's (1.12 against 1.25 Hz) and no closer to the "
        "1.4 Hz command."
    )
    assert "9.99" not in text and "8.88" not in text  # another trial, another gain set
    assert clips.clip_legend(shown) == [
        "# trial 0 at 1.4 Hz, h10cm",
        "VFIL (iteration 1): f_res 1.25 Hz, 89 % of the command",
        "VFILC (iteration 3): f_res 1.12 Hz, 80 % of the command",
        "non-VFIL: stopped on grasp_lost; retry 1: f_res 0.90 Hz, 64 % of the command",
    ]


def test_the_caption_of_a_trial_that_never_got_past_its_first_iteration():
    from vfilc.media import clips

    failed = [(1, a, "grasp_lost") for a in range(3)] + [(1, 3, "speed_limit")]
    table = attempts_table(failed, [(1, 0, 0.9)])
    vfil, vfilc, _ = clips.shown_attempts("wiping", "ci", table)
    assert (vfil.title, vfilc.title) == ("VFIL (iteration 1)", "VFILC (iteration 1, retry 3)")
    text = clips.clip_summary("wiping", "ci", table)
    assert (
        "VFIL (iteration 1): stopped on grasp_lost; its retries 1 to 3 stopped too (grasp_lost 2, "
        "speed_limit 1)." in text
    )
    assert (
        "VFILC (iteration 1, retry 3), the trial's last attempt, as none succeeded: stopped on "
        "speed_limit; the trial ended there, out of retries, in iteration 1 of 4." in text
    )
    assert text.endswith("Of the three attempts shown only non-VFIL succeeded.")
    faster = attempts_table([(1, 0, 1.0), (2, 0, 1.3)], [(1, 0, 1.35)])
    assert clips.clip_summary("wiping", "ci", faster).endswith(
        "VFILC's iteration 2 is faster than VFIL's (1.30 against 1.00 Hz) and closer to the "
        "1.4 Hz command, and slower than non-VFIL's (1.35 Hz)."
    )
    once = attempts_table([(1, 0, "grasp_lost")], [(1, 0, "grasp_lost")], n_iterations=1)
    assert clips.clip_summary("wiping", "ci", once).endswith(
        "VFILC shows the same attempt as VFIL: the trial never got past it."
    )


def test_the_caption_refuses_a_table_without_the_trial():
    from vfilc.media import clips

    table = attempts_table([(1, 0, 1.2)], [(1, 0, 0.9)])
    with pytest.raises(ConfigError, match="has no rows of trial wiping_non_vfil_h10cm_1.4Hz"):
        clips.clip_summary("wiping", "ci", table[table.method == "vfilc"])
    with pytest.raises(ConfigError, match=r"lacks the columns \['failure'\]"):
        clips.clip_summary("wiping", "ci", table.drop(columns="failure"))
    with pytest.raises(ConfigError, match="table must be a results table"):
        clips.clip_summary("wiping", "ci", table.to_dict())


def test_a_states_file_of_another_run_of_the_trial_is_refused():
    from vfilc.media import clips

    table = attempts_table([(1, 0, 1.2), (1, 1, "grasp_lost")], [(1, 0, 0.9)])
    ok, bad = (table[(table.method == "vfilc") & (table.trial == 0) & (table.attempt == a)
                     & (table.gain_set == "basic")].iloc[0] for a in (0, 1))  # fmt: skip
    clips.check_states({"f_ref": 1.4, "f_res": 1.2, "failure": ""}, ok, "a.npz")
    clips.check_states({"f_ref": 1.4, "f_res": None, "failure": "grasp_lost"}, bad, "b.npz")
    clips.check_states({}, ok, "old.npz")  # written before the states kept their meta
    with pytest.raises(ConfigError, match=r"a\.npz is not the attempt.*f_res 1\.3 Hz where the "
                       r"table has 1\.2 Hz.*written over it"):  # fmt: skip
        clips.check_states({"f_ref": 1.4, "f_res": 1.3, "failure": ""}, ok, "a.npz")
    with pytest.raises(ConfigError, match="failure 'none' where the table has 'grasp_lost'"):
        clips.check_states({"f_ref": 1.4, "f_res": 1.1, "failure": ""}, bad, "b.npz")
    with pytest.raises(ConfigError, match=r"f_ref 1\.5 Hz where the table has 1\.4 Hz"):
        clips.check_states({"f_ref": 1.5, "f_res": None, "failure": "grasp_lost"}, bad, "b.npz")


@pytest.mark.slow
def test_trial_clip_is_a_two_by_two_grid_with_the_legend_and_refuses_foreign_states(tmp_path):
    from vfilc.media import clips
    from vfilc.runs.experiment import states_path
    from vfilc.sim.tasks import make_task

    table = attempts_table([(1, 0, 1.25), (2, 0, 1.12)], [(1, 0, "grasp_lost"), (1, 1, 0.9)])
    shown = clips.shown_attempts("wiping", "ci", table, results_dir=tmp_path)
    for a in shown:
        env = make_task("wiping", a.spec.condition, mode="autonomous", seed=a.spec.seed)
        q = np.repeat(env.data.qpos[None], 5, axis=0)
        f_res = None if not a.row.success else float(a.row.f_res)
        meta = {"f_ref": 1.4, "f_res": f_res, "failure": "" if a.row.success else a.row.failure}
        ro = rollouts.Rollout.from_model(env.model, np.arange(5) / 25, q, fps=25, meta=meta)
        path = states_path(a.spec, int(a.row.iteration), int(a.row.attempt))
        path.parent.mkdir(parents=True, exist_ok=True)
        rollouts.save_rollout(path, ro)
    v = clips.trial_clip("wiping", "ci", table, results_dir=tmp_path, out_dir=tmp_path / "v")
    w, h = clips.TRIAL_PANEL_SIZE
    assert (v.width, v.height) == (2 * w + 4, 2 * h + 4) and v.n_frames == 5
    assert v.path.name == "wiping_1.4Hz_vfil_vfilc_nonvfil.mp4"
    poster = np.asarray(Image.open(v.poster).convert("RGB")).astype(int)
    legend = poster[h + 4 :, w + 4 :]
    assert (legend.max(axis=-1) < 100).sum() > 500  # the legend's text, dark on white
    assert np.all(legend[-h // 4 :] == 255)
    assert np.abs(poster[:h, :w] - poster[h + 4 :, :w]).mean() < 20  # scenes in three cells
    ro = rollouts.load_rollout(path)  # the non-VFIL attempt's, now from another run
    rollouts.save_rollout(path, dataclasses.replace(ro, meta={**ro.meta, "failure": ""}))
    with pytest.raises(ConfigError, match="written over it"):
        clips.trial_clip("wiping", "ci", table, results_dir=tmp_path, out_dir=tmp_path / "v")
