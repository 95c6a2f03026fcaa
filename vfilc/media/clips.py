"""The chapters' videos: which runs are shown, and how (:mod:`vfilc.media.video` does the drawing).

Every clip is made from states saved by the runs themselves, so no run is repeated:

- :func:`demo_clip`: the task's video demonstration (:func:`vfilc.runs.demos.video_demo`, its
  states kept by :func:`vfilc.runs.demos.generate_demos`), leader and follower in one view;
- :func:`trial_clip`: at the extrapolated command, trial 0 on the trained condition (the
  trials whose states the protocol keeps, :func:`vfilc.runs.protocol.protocol_specs`): VFIL
  (iteration 1) beside VFILC's last iteration and the non-VFIL baseline, each with the real
  frequency it reached written on it.
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from vfilc.core.config import DATA_DIR, TASKS, ConfigError, Profile, check_profile, check_task

__all__ = ["demo_clip", "trial_clip", "clip_summary", "CLIP_DIR"]

#: Where the clips are written before a chapter publishes them (:func:`video.show_video`).
CLIP_DIR: Path = DATA_DIR / "videos"


def _attempt_note(row: pd.Series, f_cmd: float) -> str:
    if bool(row.success):
        return f"f_res {row.f_res:.2f} Hz (command {f_cmd:g} Hz)"
    return f"failed: {row.failure} (command {f_cmd:g} Hz)"


def demo_clip(
    task: str,
    profile: str | Profile,
    *,
    demos_dir: Path | None = None,
    out_dir: Path = CLIP_DIR,
    seconds: float = 10.0,
):
    """The task's video demonstration, from a little before its periodic motion on."""
    from vfilc.media.render import Panel, arm_labels, bilateral_camera, render_video
    from vfilc.runs.demos import states_file, video_demo
    from vfilc.sim.rollout import load_rollout
    from vfilc.sim.tasks import make_task

    spec = check_task(task)
    prof = check_profile(profile)
    ds = video_demo(spec.name, prof)
    folder = (demos_dir or DATA_DIR / "demos") / spec.name
    env = make_task(spec.name, ds.condition, mode="demo", seed=ds.seed)
    ro = load_rollout(states_file(folder, ds), env.model)
    start = max(0.0, env.operator_trajectory(ds.frequency, ds.seed).periodic_start - 3.0)
    measured = ro.meta.get("measured_hz")
    note = f"metronome {ds.frequency:g} Hz" + (
        f", measured {measured:.2f} Hz" if measured is not None else ""
    )
    panel = Panel(env, ro, f"demonstration, {ds.condition}", bilateral_camera(env), note,
                  arm_labels(env))  # fmt: skip
    out = Path(out_dir) / f"{spec.name}_demonstration.mp4"
    out.parent.mkdir(parents=True, exist_ok=True)
    return render_video([panel], out, size=(640, 360), start=start,
                        duration=min(seconds, ro.duration - start))  # fmt: skip


def trial_clip(
    task: str,
    profile: str | Profile,
    table: pd.DataFrame,
    *,
    results_dir: Path | None = None,
    out_dir: Path = CLIP_DIR,
    start: float = 5.0,
    seconds: float = 10.0,
):
    """VFIL's first iteration, VFILC's last and non-VFIL at the extrapolated command, side by
    side (trial 0, trained condition, basic gains), from ``start`` s into the iterations."""
    from vfilc.media.render import Panel, render_video, task_camera
    from vfilc.runs.experiment import states_path
    from vfilc.runs.protocol import protocol_specs
    from vfilc.sim.rollout import load_rollout
    from vfilc.sim.tasks import make_task

    spec = check_task(task)
    prof = check_profile(profile)
    root = results_dir if results_dir is not None else DATA_DIR / "results"
    traj_dir = str(root / "trajectories" / spec.name)
    models = {"vfilc": "-", "non_vfil": "-"}
    shown = [s for s in protocol_specs(spec.name, prof, models, trajectory_dir=traj_dir)
             if s.record_states]  # fmt: skip
    vf = next(s for s in shown if s.method == "vfilc")
    nv = next(s for s in shown if s.method == "non_vfil")

    def rows(s):
        g = s.gain_set if s.method == "vfilc" else "none"
        same = (table.method == s.method) & (table.condition == s.condition)
        same &= (table.f_cmd == s.f_cmd) & (table.gain_set == g) & (table.trial == s.trial)
        sel = table[same]
        if sel.empty:
            raise ConfigError(f"the results table has no rows of trial {s.name}")
        return sel.sort_values(["iteration", "attempt"])

    vrows, nrows = rows(vf), rows(nv)
    first = vrows.iloc[0]
    ok = vrows[vrows.success.astype(bool)]
    last = ok.iloc[-1] if len(ok) else vrows.iloc[-1]
    picks = [
        (vf, first, "VFIL (iteration 1)"),
        (vf, last, f"VFILC (iteration {int(last.iteration)})"),
        (nv, nrows.iloc[0], "non-VFIL"),
    ]
    panels = []
    for s, r, title in picks:
        env = make_task(spec.name, s.condition, mode="autonomous", seed=s.seed)
        ro = load_rollout(states_path(s, int(r.iteration), int(r.attempt)), env.model)
        end = "" if bool(r.success) else f"stopped: {r.failure}"
        panels.append(Panel(env, ro, title, task_camera(env), _attempt_note(r, s.f_cmd),
                            end_note=end))  # fmt: skip
    out = Path(out_dir) / f"{spec.name}_{vf.f_cmd:g}Hz_vfil_vfilc_nonvfil.mp4"
    out.parent.mkdir(parents=True, exist_ok=True)
    longest = max(p.rollout.duration for p in panels)
    begin = min(start, max(0.0, longest - 1.0))
    return render_video(panels, out, start=begin, duration=min(seconds, longest - begin))


def clip_summary(task: str) -> str:
    """One line naming what the task's clips show (for the chapters' text)."""
    spec = TASKS[check_task(task).name]
    f = max(spec.trial_freqs)
    return (
        f"trial 0 at {f:g} Hz on {spec.conditions[0]}: VFIL (iteration 1), VFILC's last "
        "successful attempt, or its last attempt where none succeeded (basic gains), and the "
        "non-VFIL baseline"
    )
