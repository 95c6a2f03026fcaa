"""The chapters' videos: which runs are shown, and how (:mod:`vfilc.media.video` does the drawing).

Every clip is made from states saved by the runs themselves, so no run is repeated:

- :func:`demo_clip`: the task's video demonstration (:func:`vfilc.runs.demos.video_demo`, its
  states kept by :func:`vfilc.runs.demos.generate_demos`), leader and follower in one view;
- :func:`trial_clip`: at the extrapolated command, trial 0 on the trained condition (the
  trials whose states the protocol keeps, :func:`vfilc.runs.protocol.protocol_specs`): VFIL
  (iteration 1), VFILC's last iteration and the non-VFIL baseline in a 2 x 2 grid, each with
  the real frequency it reached written on it, and a legend of how each attempt ended in the
  fourth cell.

:func:`shown_attempts` picks the three attempts from the results table and says what each
did; :func:`clip_summary` turns that into the clip's caption, so the text under a clip is
computed from the same table rows as the clip.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

import pandas as pd

from vfilc.core.config import DATA_DIR, ConfigError, Profile, check_profile, check_task

__all__ = [
    "demo_clip",
    "trial_clip",
    "shown_attempts",
    "ShownAttempt",
    "clip_legend",
    "clip_summary",
    "check_states",
    "CLIP_DIR",
    "TRIAL_CLIP_COLUMNS",
    "TRIAL_PANEL_SIZE",
]

#: Where the clips are written before a chapter publishes them (:func:`video.show_video`).
CLIP_DIR: Path = DATA_DIR / "videos"

#: The comparison clip's layout. The book's pages (sphinx-book-theme) give a cell's output
#: 676 px at a 1280 px window (measured in headless Chromium; the left and right sidebars
#: take the rest): three 400 px panels side by side (1208 px) showed at 55 % of their size,
#: their labels about 9 px high. Two columns of 392 x 300 px (788 x 604 px, the fourth cell
#: the legend) show at 86 %; the labels' size is set by the panel's height (300 px).
TRIAL_CLIP_COLUMNS: int = 2
TRIAL_PANEL_SIZE: tuple[int, int] = (392, 300)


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


def _title(name: str, row: Any) -> str:
    """``"VFILC (iteration 4)"``, ``"VFILC (iteration 1, retry 3)"``, ``"non-VFIL"``."""
    what = [] if name == "non-VFIL" else [f"iteration {int(row.iteration)}"]
    if int(row.attempt):
        what.append(f"retry {int(row.attempt)}")
    return f"{name} ({', '.join(what)})" if what else name


def _did(row: Any, f_cmd: float, *, short: bool = False) -> str:
    """What one attempt did: its real frequency against the command, or the failure."""
    if bool(row.success):
        f = float(row.f_res)
        cmd = "the command" if short else f"the {f_cmd:g} Hz command"
        return f"{'' if short else 'reached '}f_res {f:.2f} Hz, {100 * f / f_cmd:.0f} % of {cmd}"
    return f"stopped on {row.failure}"


@dataclasses.dataclass(frozen=True, eq=False)
class ShownAttempt:
    """One panel of :func:`trial_clip`: the trial (``spec``), the table row of the attempt
    shown, the panel's ``title``, what the attempt did (``outcome``) and, for a failed
    attempt, what came of its iteration after it (``after``, ``""`` if nothing)."""

    spec: Any
    row: Any
    title: str
    outcome: str
    after: str = ""
    rows: pd.DataFrame | None = None  #: the trial's rows, for :func:`clip_legend`

    @property
    def key(self) -> tuple[int, int]:
        return int(self.row.iteration), int(self.row.attempt)


def _after(row: Any, rows: pd.DataFrame, f_cmd: float, *, short: bool = False) -> str:
    """For a failed attempt, what came after it (``rows``: its trial's): the retry of its
    iteration that succeeded, or the retries that failed too; or that the trial ended with
    it, out of retries."""
    if bool(row.success):
        return ""
    it, at = int(row.iteration), int(row.attempt)
    same = rows[(rows.iteration == it) & (rows.attempt > at)]
    ok = same[same.success.astype(bool)]
    if len(ok):
        r = ok.iloc[0]
        if short:
            return f"retry {int(r.attempt)}: {_did(r, f_cmd, short=True)}"
        return f"its retry {int(r.attempt)} (not shown) {_did(r, f_cmd)}"
    if len(same):
        first, last = int(same.attempt.min()), int(same.attempt.max())
        which = f"retry {first}" if first == last else f"retries {first} to {last}"
        if short:
            return f"{which} stopped too"
        kinds = same.failure.astype(str).value_counts()
        return f"its {which} stopped too ({', '.join(f'{k} {n}' for k, n in kinds.items())})"
    end = rows.iloc[-1]
    if (int(end.iteration), int(end.attempt)) != (it, at):
        return ""
    n = int(end.n_iterations) if "n_iterations" in rows.columns else it
    if short:
        return "out of retries" + (f" in iteration {it} of {n}" if it < n else "")
    return "the trial ended there, out of retries" + (
        f", in iteration {it} of {n}" if it < n else "")  # fmt: skip


_COLUMNS = ("method", "condition", "f_cmd", "gain_set", "trial", "iteration", "attempt",
            "f_res", "success", "failure")  # fmt: skip


def shown_attempts(
    task: str,
    profile: str | Profile,
    table: pd.DataFrame,
    *,
    results_dir: Path | None = None,
) -> list[ShownAttempt]:
    """The three attempts :func:`trial_clip` shows, from the results ``table``: trial 0 at the
    highest command on the first condition, VFILC with the basic gains: its first attempt
    (VFIL, before any ILC correction), its last successful attempt (VFILC; its last attempt
    where none succeeded), and the non-VFIL baseline's first attempt."""
    from vfilc.runs.protocol import protocol_specs

    spec = check_task(task)
    prof = check_profile(profile)
    if not isinstance(table, pd.DataFrame):
        raise ConfigError(
            f"table must be a results table (a DataFrame), got {type(table).__name__}"
        )
    missing = [c for c in _COLUMNS if c not in table.columns]
    if missing:
        raise ConfigError(f"the results table lacks the columns {missing}")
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
        (vf, vrows, first, "VFIL"),
        (vf, vrows, last, "VFILC"),
        (nv, nrows, nrows.iloc[0], "non-VFIL"),
    ]
    return [
        ShownAttempt(s, r, _title(name, r), _did(r, s.f_cmd), _after(r, rs, s.f_cmd), rs)
        for s, rs, r, name in picks
    ]


def _faster(a: float, b: float) -> str:
    return "faster than" if a > b else "slower than" if a < b else "as fast as"


def _comparison(vfil: ShownAttempt, vfilc: ShownAttempt, non: ShownAttempt) -> str:
    """How VFILC's attempt shown compares with VFIL's and non-VFIL's."""
    f_cmd = float(vfilc.spec.f_cmd)
    if vfil.key == vfilc.key:
        return "VFILC shows the same attempt as VFIL: the trial never got past it."
    if not bool(vfilc.row.success):
        ok = [a.title for a in (vfil, non) if bool(a.row.success)]
        return f"Of the three attempts shown only {' and '.join(ok)} succeeded." if ok else (
            "None of the three attempts shown succeeded.")  # fmt: skip
    a = float(vfilc.row.f_res)
    it = f"VFILC's iteration {int(vfilc.row.iteration)}"
    out = []
    if bool(vfil.row.success):
        b = float(vfil.row.f_res)
        near = "closer to" if abs(a - f_cmd) < abs(b - f_cmd) else "no closer to"
        out.append(
            f"{it} is {_faster(a, b)} VFIL's ({a:.2f} against {b:.2f} Hz) and {near} the "
            f"{f_cmd:g} Hz command"
        )
    else:
        out.append(f"{it} succeeded where VFIL's attempt stopped on {vfil.row.failure}")
    if bool(non.row.success):
        c = float(non.row.f_res)
        out.append(f"{_faster(a, c)} non-VFIL's ({c:.2f} Hz)")
    return ", and ".join(out) + "."


def clip_legend(shown: list[ShownAttempt]) -> list[str]:
    """The legend of :func:`trial_clip`'s spare cell: the trial, then each panel's title and
    what its attempt did, in short (:func:`vfilc.media.render.legend_cell` paragraphs)."""
    s = shown[0].spec
    lines = [f"# trial {s.trial} at {s.f_cmd:g} Hz, {s.condition}"]
    for a in shown:
        f = a.spec.f_cmd
        after = "" if a.rows is None else _after(a.row, a.rows, f, short=True)
        lines.append(f"{a.title}: {_did(a.row, f, short=True)}" + (f"; {after}" if after else ""))
    return lines


def check_states(meta: dict, row: Any, path: Path | str) -> None:
    """Refuse a states file whose attempt is not the table ``row`` it is to show: its
    ``meta`` (written by :func:`vfilc.runs.experiment.run_trial`) must give the row's
    reference, outcome and real frequency.  The file of a trial is named by the trial alone,
    so another run of it into the same folder overwrites it (the protocol's second training
    did, until it got a folder of its own); a clip of that run would contradict its caption,
    computed from the table."""
    if not meta:
        return  # a file without meta (written before run_trial kept it): nothing to check
    want_fail = "" if bool(row.success) else str(row.failure)
    got_fail = str(meta.get("failure") or "")
    wrong = []
    if got_fail != want_fail:
        wrong.append(f"failure {got_fail or 'none'!r} where the table has {want_fail or 'none'!r}")
    for key in ("f_ref", "f_res"):
        want, got = getattr(row, key, None), meta.get(key)
        if want is None or got is None or not math.isfinite(float(want)):
            continue
        if not math.isclose(float(got), float(want), rel_tol=1e-9, abs_tol=1e-12):
            wrong.append(f"{key} {float(got):.6g} Hz where the table has {float(want):.6g} Hz")
    if wrong:
        raise ConfigError(
            f"states file {path} is not the attempt of the results table (iteration "
            f"{int(row.iteration)}, attempt {int(row.attempt)}): {'; '.join(wrong)}. Another "
            "run of the same trial into the same folder has written over it (a data folder of "
            "a run before the second training's trajectories had a folder of their own does "
            "so); a clip of it would contradict the caption, which is computed from the table"
        )


def trial_clip(
    task: str,
    profile: str | Profile,
    table: pd.DataFrame,
    *,
    results_dir: Path | None = None,
    out_dir: Path = CLIP_DIR,
    start: float = 5.0,
    seconds: float = 10.0,
    columns: int | None = TRIAL_CLIP_COLUMNS,
    size: tuple[int, int] = TRIAL_PANEL_SIZE,
):
    """VFIL's first iteration, VFILC's last and non-VFIL at the extrapolated command
    (:func:`shown_attempts`: trial 0, trained condition, basic gains), from ``start`` s into
    the iterations, in a grid of ``columns`` (None: side by side) with a legend of what each
    attempt did in a spare cell."""
    from vfilc.media.render import Panel, render_video, task_camera
    from vfilc.runs.experiment import states_path
    from vfilc.sim.rollout import load_rollout
    from vfilc.sim.tasks import make_task

    spec = check_task(task)
    shown = shown_attempts(spec.name, profile, table, results_dir=results_dir)
    panels = []
    for a in shown:
        s, r = a.spec, a.row
        env = make_task(spec.name, s.condition, mode="autonomous", seed=s.seed)
        path = states_path(s, int(r.iteration), int(r.attempt))
        ro = load_rollout(path, env.model)
        check_states(ro.meta, r, path)
        end = "" if bool(r.success) else f"stopped: {r.failure}"
        panels.append(Panel(env, ro, a.title, task_camera(env), _attempt_note(r, s.f_cmd),
                            end_note=end))  # fmt: skip
    f_cmd = shown[0].spec.f_cmd
    out = Path(out_dir) / f"{spec.name}_{f_cmd:g}Hz_vfil_vfilc_nonvfil.mp4"
    out.parent.mkdir(parents=True, exist_ok=True)
    longest = max(p.rollout.duration for p in panels)
    begin = min(start, max(0.0, longest - 1.0))
    spare = columns is not None and len(panels) % columns
    return render_video(panels, out, size=size, start=begin,
                        duration=min(seconds, longest - begin), columns=columns,
                        legend=clip_legend(shown) if spare else ())  # fmt: skip


def clip_summary(
    task: str,
    profile: str | Profile,
    table: pd.DataFrame,
    *,
    results_dir: Path | None = None,
) -> str:
    """The caption of :func:`trial_clip`: which trial it shows and, from the results table,
    what each panel's attempt did and how VFILC's compares with VFIL's and non-VFIL's."""
    vfil, vfilc, non = shown_attempts(task, profile, table, results_dir=results_dir)
    s = vfil.spec
    parts = [
        f"The {s.task} task, trial {s.trial} at {s.f_cmd:g} Hz on {s.condition}, VFILC with the "
        "basic gains; VFIL is the trial's first attempt (the learned model alone, before the "
        "ILC corrects its reference)."
    ]
    which = ("its last successful attempt" if bool(vfilc.row.success)
             else "the trial's last attempt, as none succeeded")  # fmt: skip
    for a, intro in ((vfil, ""), (vfilc, which), (non, "")):
        text = f"{a.title}" + (f", {intro}" if intro else "") + f": {a.outcome}"
        parts.append(text + (f"; {a.after}" if a.after else "") + ".")
    parts.append(_comparison(vfil, vfilc, non))
    return " ".join(p for p in parts if p)
