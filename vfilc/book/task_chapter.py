"""A task chapter (06 wiping, 07 mixing, 08 shaking): its run and what its cells show.

The three task chapters run the same protocol and show the same things: the real frequency
and the absolute error per iteration (the paper's per-task figures), the check of
equation 1, the attempts and failures, one trial up close, the videos, the findings and
the comparison with the paper.  :func:`task_chapter` runs a task's stages (demonstrations,
models, protocol: each cached) and returns a :class:`TaskChapter`, whose methods compute
each of those for a cell to display; a chapter's notebook holds its prose, its task name
and the calls.  What only one task has is here too: the mixing task's spillage
(:func:`spillage_per_trial`, :func:`spillage_figure`, :func:`spillage_summary`) and the
shaking task's grasp failures (:func:`grasp_failures`).

Every method takes its numbers from the results table alone (and the trajectories and
states the runs kept, for the close-up and the videos), so the same table gives the same
figures, captions and tables.  A figure comes back with its caption, for
:func:`vfilc.book.checks.figure` to glue under the name the chapter's Markdown places.
"""

from __future__ import annotations

import dataclasses
import time
from typing import Any

import pandas as pd

from vfilc.book.report import trial_endings
from vfilc.core.config import METHODS, TASKS, Profile, TaskSpec, check_profile, check_task
from vfilc.ilc.law import REFERENCE_FAILURE

__all__ = [
    "GRID_FIGURES",
    "TaskChapter",
    "task_chapter",
    "spillage_per_trial",
    "spillage_figure",
    "spillage_summary",
    "grasp_failures",
    "trainings_against_the_paper",
    "trainings_failures",
]

#: the paper's figure of each task's real frequencies (``"f"``) and absolute errors (``"e"``)
#: per iteration (numbers of :data:`vfilc.book.checks.PAPER_FIGURES`)
GRID_FIGURES: dict[str, dict[str, int]] = {
    "wiping": {"f": 10, "e": 11},
    "mixing": {"f": 12, "e": 13},
    "shaking": {"f": 15, "e": 16},
}

_TRIAL = ["method", "condition", "f_cmd", "gain_set", "trial"]
_SETTING = ["method", "f_cmd", "condition"]


@dataclasses.dataclass(frozen=True, eq=False)
class TaskChapter:
    """One task's results table and what its chapter shows of it."""

    task: str
    profile: Profile
    table: pd.DataFrame  #: one row per attempt, as :func:`vfilc.runs.protocol.run_protocol`'s
    seconds: float | None = None  #: wall time of the protocol's stage, for the summary line
    #: the models the protocol ran (``{"vfilc": ..., "non_vfil": ...}``), for :meth:`trainings`
    models: dict[str, str] | None = None

    @property
    def spec(self) -> TaskSpec:
        return TASKS[self.task]

    @property
    def vfilc(self) -> pd.DataFrame:
        """The VFILC attempts."""
        return self.table[self.table.method == "vfilc"]

    @property
    def non_vfil(self) -> pd.DataFrame:
        """The non-VFIL baseline's attempts."""
        return self.table[self.table.method == "non_vfil"]

    # --- the run --------------------------------------------------------------------

    def summary(self) -> str:
        """Two lines: the attempts, successes and trials, and what the protocol's stage ran
        and reused (its ``trials_run`` and ``trials_reused``)."""
        from vfilc.core.cache import describe_reuse

        t = self.table
        return (
            f"{len(t)} attempts ({int(t.success.sum())} successful) in "
            f"{t.groupby(_TRIAL).ngroups} trials\n"
            + describe_reuse(
                t.attrs["trials_run"], t.attrs["trials_reused"], "trials", "run", self.seconds
            )
        )

    # --- per iteration (the paper's figures) ------------------------------------------

    def _grid(self, kind: str) -> Any:
        from vfilc.book.plots import (
            counts_note,
            figure_grid,
            legend,
            note,
            plot_abs_error_per_iteration,
            plot_baseline,
            plot_frequency_per_iteration,
            point_counts,
        )

        spec, vf, nv = self.spec, self.vfilc, self.non_vfil
        draw = plot_frequency_per_iteration if kind == "f" else plot_abs_error_per_iteration
        fig, axes = figure_grid(len(spec.trial_freqs), len(spec.conditions), row_height=3.0)
        for r, f_cmd in enumerate(spec.trial_freqs):
            for c, cond in enumerate(spec.conditions):
                ax = axes[r, c]
                d = vf[(vf.f_cmd == f_cmd) & (vf.condition == cond)]
                b = nv[(nv.f_cmd == f_cmd) & (nv.condition == cond)]
                if d.success.any():
                    draw(ax, d, by="gain_set", order=spec.gain_sets, title=f"{f_cmd} Hz, {cond}")
                else:
                    ax.set_title(f"{f_cmd} Hz, {cond}: no successful VFILC iteration")
                if kind == "f":
                    ax.axhline(f_cmd, color="red", ls="--", lw=1.2, zorder=0)
                plot_baseline(ax, b, "f_res" if kind == "f" else "abs_error")
                legend(ax, fontsize=8, ncol=2)
        note(fig, f"VFILC: {counts_note(point_counts(vf, 'gain_set'))}")
        return fig

    def _grid_caption(self, kind: str) -> str:
        from vfilc.book.plots import counts_caption

        spec, vf, nv = self.spec, self.vfilc, self.non_vfil
        base = int(nv.groupby(["condition", "f_cmd"]).trial.nunique().max())
        what = "Real motion frequency" if kind == "f" else "Absolute frequency error"
        cmds = " and ".join(f"{f:g}" for f in spec.trial_freqs)
        command = ", the command as the red dashes" if kind == "f" else ""
        colours = ", one colour per gain set" if len(spec.gain_sets) > 1 else ""
        return (
            f"{what} per iteration in the {self.task} task at {cmds} Hz (rows) with "
            f"{' and '.join(spec.conditions)} (columns){colours}: VFILC (its first "
            "iteration is plain VFIL) with bars from the lowest to the highest trial, "
            f"{counts_caption(vf, 'gain_set')}; the non-VFIL baseline "
            f"({base} trials per setting) as the grey dotted line (mean) and band (lowest to "
            f"highest){command}. "
            f"Cf. the paper's Fig. {GRID_FIGURES[self.task][kind]}."
        )

    def frequency_figure(self) -> tuple[Any, str]:
        """The real frequency per iteration, one panel per command (rows) and condition
        (columns), and its caption (cf. the paper's Figs. 10, 12, 15)."""
        return self._grid("f"), self._grid_caption("f")

    def error_figure(self) -> tuple[Any, str]:
        """The absolute frequency error per iteration, panels as
        :meth:`frequency_figure`'s, and its caption (cf. the paper's Figs. 11, 13, 16)."""
        return self._grid("e"), self._grid_caption("e")

    # --- equation 1, successes and failures ---------------------------------------------

    def equation_check(self) -> str:
        """Markdown: that every recorded reference follows equation 1, or the first 20 that
        do not (:func:`vfilc.runs.experiment.ilc_violations`)."""
        from vfilc.runs.experiment import ilc_violations

        problems = ilc_violations(self.table)
        if not problems:
            return "Every recorded $f^{ref}$ follows equation 1."
        return "**Deviations from equation 1:**\n\n" + "\n".join(f"* {p}" for p in problems[:20])

    def attempts(self) -> pd.DataFrame:
        """Per method, command and condition: attempts, successes and the success rate (%)."""
        counts = self.table.groupby(_SETTING).agg(
            attempts=("success", "size"), successes=("success", "sum")
        )
        counts["success rate (%)"] = (100 * counts.successes / counts.attempts).round(1)
        return counts

    def failures(self) -> pd.DataFrame:
        """The failed attempts per method, command, condition and failure (column
        ``attempts``); empty when none failed."""
        t = self.table
        fails = t[~t.success].groupby([*_SETTING, "failure"]).size()
        return fails.rename("attempts").to_frame()

    def incomplete_trials(self) -> int:
        """The trials that stopped before their last iteration, whatever stopped them."""
        return sum(trial_endings(self.table).values())

    def endings_line(self) -> str:
        """One line: how many trials stopped before their last iteration, and why."""
        ends = trial_endings(self.table)
        n = sum(ends.values())
        if not n:
            return "Every trial reached its last iteration."
        why = [f"{ends['out of retries']} ran out of retries"] if ends["out of retries"] else []
        k = ends[REFERENCE_FAILURE]
        why += [f"{k} stopped on a reference that was not positive"] if k else []
        return f"Trials that stopped before their last iteration: {n} ({', '.join(why)})."

    # --- one trial up close, and the videos --------------------------------------------

    def one_trial(self, results_dir: Any = None) -> tuple[Any, str]:
        """The measuring joint in trial 0 at the highest command on the first condition: the
        first and the last attempt of VFILC (basic gains) and of non-VFIL, read from the
        trajectories under ``results_dir`` (default the data folder's ``results``); and its
        caption."""
        from pathlib import Path

        import matplotlib.pyplot as plt

        from vfilc.book.plots import legend
        from vfilc.core import config

        spec, table, task = self.spec, self.table, self.task
        f_hi = max(spec.trial_freqs)
        cond = spec.conditions[0]
        root = Path(results_dir) if results_dir is not None else config.DATA_DIR / "results"
        traj_dir = root / "trajectories" / task
        col = f"follower_{spec.measure_joint}_q"
        fig, ax = plt.subplots(figsize=(10, 3.2), constrained_layout=True)
        for method in METHODS:
            gain = "basic" if method == "vfilc" else "none"
            rows = table[
                (table.method == method)
                & (table.f_cmd == f_hi)
                & (table.condition == cond)
                & (table.trial == 0)
                & (table.gain_set == gain)
            ]
            if rows.empty:
                continue
            name = f"{task}_{method}_{cond}_{f_hi:g}Hz_{gain}_t0"
            traj = pd.read_parquet(traj_dir / f"{name}.parquet")
            for _, r in rows.iloc[[0, -1]].drop_duplicates(["iteration", "attempt"]).iterrows():
                t = traj[(traj.iteration == r.iteration) & (traj.attempt == r.attempt)]
                what = f"f_res {r.f_res:.2f} Hz" if r.success else r.failure
                label = f"{method} iteration {r.iteration} attempt {r.attempt}: {what}"
                ax.plot(t.t, t[col], label=label)
        ax.set_xlabel("time (s)")
        ax.set_ylabel(f"{spec.measure_joint} angle (rad)")
        ax.set_title(f"{f_hi} Hz, {cond}")
        legend(ax, fontsize=8)
        caption = (
            f"The measuring joint {spec.measure_joint} in trial 0 at {f_hi:g} Hz with {cond}: "
            "the first and the last attempt of VFILC with the basic gains and the non-VFIL "
            "attempt; the legend gives each one's real frequency or its failure. A failed "
            "attempt ends where its failure was detected. There is no counterpart in the paper."
        )
        return fig, caption

    def videos(self) -> list[tuple[Any, str]]:
        """The chapter's two clips with their captions: a demonstration, and one trial's
        plain VFIL, last VFILC iteration and non-VFIL baseline (rendered from kept states),
        its caption saying what each of the three attempts did (from the table)."""
        from vfilc.media.clips import clip_summary, demo_clip, trial_clip
        from vfilc.runs.demos import video_demo

        task, name = self.task, self.profile.name
        shown = video_demo(task, name)
        demo = demo_clip(task, name)
        demo_caption = (
            f"A demonstration of the {task} task ({shown.condition}, metronome "
            f"{shown.frequency:g} Hz): the operator moves the leader, the follower does the task."
        )
        trials = trial_clip(task, name, self.table)
        return [(demo, demo_caption), (trials, clip_summary(task, name, self.table))]

    # --- what it shows, and the paper -------------------------------------------------

    def findings(self) -> str:
        """Markdown: what this run shows (:func:`vfilc.book.report.findings`)."""
        from vfilc.book.report import findings

        return findings(self.task, self.table)

    def against_the_paper(self) -> tuple[pd.DataFrame, str]:
        """This task's rows of the paper's results beside ours (rounded to 3 decimals), and
        Markdown on where ours depart from them (:func:`vfilc.book.report.departures`)."""
        from vfilc.book.paper import compare
        from vfilc.book.report import departures

        cmp = compare({self.task: self.table})
        shown = ["setting", "metric", "paper", "ours", "ci_low", "ci_high", "unit", "basis"]
        return cmp[cmp.task == self.task][shown].round(3), departures(self.task, cmp, self.table)

    # --- another training of the VFIL model ------------------------------------------------

    def trainings(self, *, workers: int = 2, address: str | None = None) -> dict[int, pd.DataFrame]:
        """The protocol once per training of the VFIL model (``config.BUDGET_TRAININGS``, the
        learning chapter's): ``training seed -> results table``.  This chapter's own table
        stands for its model's seed; each other training runs
        :func:`vfilc.runs.protocol.run_protocol_training` with the same baseline and trial
        seeds (its model from the cache where the learning chapter trained it)."""
        from vfilc.core.config import BUDGET_TRAININGS, ConfigError
        from vfilc.learning.training import train_seeds, training_seed
        from vfilc.runs.protocol import run_protocol_training

        if self.models is None:
            raise ConfigError(
                "this chapter holds no models (it was not made by task_chapter): nothing to "
                "train again"
            )
        own = training_seed(self.models["vfilc"])
        trained = train_seeds(self.profile, BUDGET_TRAININGS, (self.task,), workers=workers,
                              address=address, progress=False)  # fmt: skip
        out = {}
        for s in BUDGET_TRAININGS:
            if s == own:
                out[s] = self.table.assign(training_seed=s)
                continue
            models = {**self.models, "vfilc": str(trained[(self.task, s)])}
            out[s] = run_protocol_training(self.task, self.profile, models, workers=workers,
                                           address=address, progress=False)  # fmt: skip
        return out


def trainings_against_the_paper(task: str, tables: dict[int, pd.DataFrame]) -> pd.DataFrame:
    """The paper's rows of ``task`` beside ours for every training (``tables``: training seed
    -> results table, :meth:`TaskChapter.trainings`), one row per paper row and training:
    ``setting``, ``metric``, ``paper``, ``training seed``, ``ours [95 %]`` (with its bootstrap
    interval) and what ours ``rests on``."""
    from vfilc.book.paper import compare, fmt_number, fmt_with_interval

    name = check_task(task).name
    rows = []
    for s, table in tables.items():
        cmp = compare({name: table})
        for k, r in enumerate(cmp[cmp.task == name].itertuples()):
            rows.append({
                "_k": k, "setting": r.setting, "metric": r.metric,
                "paper": fmt_number(float(r.paper), r.unit), "training seed": int(s),
                "ours [95 %]": fmt_with_interval(r.ours, r.ci_low, r.ci_high, r.unit),
                "rests on": r.basis,
            })  # fmt: skip
    out = pd.DataFrame(rows)
    return out.sort_values(["_k", "training seed"], kind="stable", ignore_index=True).drop(
        columns="_k"
    )


def trainings_failures(tables: dict[int, pd.DataFrame]) -> pd.DataFrame:
    """Per training and command, the VFILC attempts of every gain set: how many ran and
    failed, the failures by kind, and how many trials reached their last iteration."""
    from vfilc.runs.measures import failure_counts

    rows = []
    for s, table in tables.items():
        vf = table[table.method == "vfilc"]
        for f_cmd, d in vf.groupby("f_cmd"):
            n, failed, _, kinds = failure_counts(d)
            ok = d[d.success.astype(bool)]
            reached = ok.groupby(_TRIAL).iteration.max()
            last = d.groupby(_TRIAL).n_iterations.max()
            rows.append({"training seed": int(s), "command (Hz)": float(f_cmd),
                         "attempts": n, "failed": failed, "failures by kind": kinds,
                         "trials": int(d.groupby(_TRIAL).ngroups),
                         "reached the last iteration": int(
                             (reached.reindex(last.index) == last).sum())})  # fmt: skip
    return pd.DataFrame(rows)


def task_chapter(
    task: str, profile: str | Profile, *, workers: int = 2, address: str | None = None
) -> TaskChapter:
    """Run a task chapter's stages and return its :class:`TaskChapter`.

    The demonstrations, the models (VFILC and the non-VFIL baseline chosen at the
    demonstrated frequencies) and the protocol's trials, each from the cache where it holds
    them, on ``workers`` processes or the Dask cluster at ``address``; no progress bars.
    """
    from vfilc.runs.baseline import task_models
    from vfilc.runs.demos import generate_demos
    from vfilc.runs.protocol import run_protocol

    prof = check_profile(profile)
    name = check_task(task).name
    generate_demos(name, prof.name, progress=False)
    models = task_models(name, prof, workers=workers, address=address, progress=False)
    t0 = time.perf_counter()
    table = run_protocol(name, prof, models, workers=workers, address=address, progress=False)
    return TaskChapter(name, prof, table, time.perf_counter() - t0, dict(models))


# --- what only one task shows -------------------------------------------------------------

_SPILLED = "spilled per trial (g)"


def spillage_per_trial(table: pd.DataFrame) -> pd.DataFrame:
    """Mixing: the powder spilled per trial (the sum over its attempts), one row per method,
    condition, command and trial."""
    return (
        table.groupby(["method", "condition", "f_cmd", "trial"])["spillage_g"]
        .sum()
        .rename(_SPILLED)
        .reset_index()
    )


def spillage_figure(sp: pd.DataFrame) -> tuple[Any, str]:
    """Mixing: one dot per trial of :func:`spillage_per_trial` and a bar at their mean, per
    method, condition and command; and its caption (cf. the paper's Fig. 14)."""
    import matplotlib.pyplot as plt
    import numpy as np

    groups = sp.groupby(["method", "condition", "f_cmd"], sort=True)
    fig, ax = plt.subplots(figsize=(9, 3.2), constrained_layout=True)
    names = {"vfilc": "VFILC", "non_vfil": "non-VFIL"}
    ticks = []
    for k, ((method, cond, f_cmd), g) in enumerate(groups):
        color = "#1f77b4" if method == "vfilc" else "#7f7f7f"
        x = k + np.linspace(-0.15, 0.15, len(g)) if len(g) > 1 else np.array([k])
        ax.scatter(x, g[_SPILLED], color=color, s=18, zorder=3)
        ax.hlines(g[_SPILLED].mean(), k - 0.3, k + 0.3, color=color, lw=2)
        ticks.append(f"{names[method]}\n{cond}\n{f_cmd:g} Hz")
    ax.set_xticks(range(len(ticks)), ticks, fontsize=8)
    ax.set_ylabel(_SPILLED)
    ax.set_ylim(bottom=min(0.0, float(sp[_SPILLED].min())))
    ax.set_title(f"{len(sp)} trials", fontsize=9)
    caption = (
        "Powder spilled out of the mortar per trial (the sum over its attempts; one dot per "
        f"trial, {len(sp)} trials, the bar their mean) for each method, condition and command "
        "(VFILC blue, non-VFIL grey). Cf. the paper's Fig. 14, which shows spilling on the "
        "real mortar in photographs."
    )
    return fig, caption


def spillage_summary(sp: pd.DataFrame) -> pd.DataFrame:
    """Mixing: the mean and the largest spillage per trial, per method, condition and
    command (grams, two decimals)."""
    return sp.groupby(["method", "condition", "f_cmd"])[_SPILLED].agg(["mean", "max"]).round(2)


def grasp_failures(table: pd.DataFrame) -> pd.DataFrame:
    """Shaking: the attempts that failed at or after the grasp (``grasp_failure``,
    ``grasp_lost``) per method, command, condition and failure (column ``attempts``)."""
    g = table[table.failure.str.startswith("grasp")]
    return g.groupby([*_SETTING, "failure"]).size().rename("attempts").to_frame()
