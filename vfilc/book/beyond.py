"""What the chapter "Beyond the paper" shows, computed from its trials for its tables, figures
and text.

The trials are run (or read back from their stores) by :mod:`vfilc.runs.beyond` and
:mod:`vfilc.runs.protocol`; this module turns their tables into what chapter 10 displays, so
that the chapter only calls, displays and draws:

1. **The extrapolation curve**: the attempts of every task with the three curves
   (:func:`extrapolation_curves`, with the lowest and highest trial of each point),
   the command where the speed limit was first hit (:func:`speed_limit_at`), the figure's
   caption (:func:`curve_caption`) and where each stage follows the command
   (:func:`following_lines`).
2. **Per-cycle ILC**: the commands it runs at (:func:`per_cycle_commands`), the protocol's
   per-iteration counterparts read cycle by cycle from their saved trajectories
   (:func:`protocol_cycles`), the error per executed cycle (:func:`cycle_error_curves`) and
   the two laws side by side (:func:`per_cycle_summary`, :func:`per_cycle_lines`).
3. **A filtered D term**: the protocol's large-Kd trials beside the filtered ones
   (:func:`d_filter_trials`), and predicted against observed convergence for both
   (:func:`d_filter_summary`).
4. **A measured stability map**: every command of the curve as an operating point, its
   measured slope, the spectral radius and the prediction for each gain set, and what the
   curve's VFILC trials did (:func:`operating_points`, :func:`stability_agreement`).

Nothing here runs a trial.  It lives in the book's layer (not in :mod:`vfilc.ilc` or
:mod:`vfilc.runs.beyond`) because it uses the task chapters' measures
(:mod:`vfilc.book.report`), and because the sources of those two are part of the stored
trials' code key: a change there would make every cached trial run again.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from vfilc.book.plots import describe_counts
from vfilc.book.report import failure_term, fixed_reference_noise, fmt_failures, measured_slope
from vfilc.core.config import DATA_DIR, GAIN_SETS, TASKS, ConfigError, Gains, check_task
from vfilc.ilc.extrapolation import (
    STAGES,
    estimate_slope,
    extrapolation_summary,
    following_range,
)
from vfilc.ilc.stability import (
    classify_convergence,
    observed_decay,
    predict_convergence,
    within_interval,
)
from vfilc.runs.beyond import cycle_periods, local_slopes

__all__ = [
    "stacked",
    "trial_counts",
    "extrapolation_curves",
    "speed_limit_at",
    "curve_counts",
    "curve_caption",
    "curve_note",
    "following_lines",
    "PER_CYCLE_TASKS",
    "LAWS",
    "per_cycle_commands",
    "protocol_cycles",
    "cycle_errors",
    "cycle_error_curves",
    "per_cycle_summary",
    "per_cycle_lines",
    "d_filter_trials",
    "d_filter_summary",
    "d_filter_lines",
    "operating_points",
    "stability_agreement",
    "stability_map_caption",
    "stability_map_note",
    "slope_comparison",
    "slope_lines",
]


def stacked(tables: Mapping[str, pd.DataFrame]) -> pd.DataFrame:
    """The tables of one stage's tasks (task -> table) in one, in their order."""
    if not tables:
        raise ConfigError("tables must hold at least one task's table")
    return pd.concat(list(tables.values()), ignore_index=True)


def trial_counts(tables: Mapping[str, pd.DataFrame]) -> tuple[int, int]:
    """``(run, reused)``: the trials the stages behind ``tables`` ran and took from their
    stores (their ``trials_run`` and ``trials_reused`` attributes), summed."""
    ran = sum(int(t.attrs["trials_run"]) for t in tables.values())
    reused = sum(int(t.attrs["trials_reused"]) for t in tables.values())
    return ran, reused


# --- 1. the extrapolation curve ------------------------------------------------------------


def _stage_rows(attempts: pd.DataFrame, f_cmd: float, stage: str) -> pd.DataFrame:
    """The attempts one point of :func:`vfilc.ilc.extrapolation.extrapolation_summary` rests
    on: its command, its method, and its iteration (the last for ``vfilc``, the first else)."""
    at = attempts[attempts["f_cmd"] == f_cmd]
    run = at[at["method"] == ("non_vfil" if stage == "non_vfil" else "vfilc")]
    if stage == "vfilc":
        return run[run["iteration"] == run["n_iterations"]]
    return run[run["iteration"] == 1]


def _spread(attempts: pd.DataFrame) -> pd.DataFrame:
    """Per command and stage: the lowest and the highest ``f_res`` of the successful attempts
    the point rests on (NaN where none succeeded)."""
    rows = []
    for f_cmd in sorted(attempts["f_cmd"].unique()):
        for stage in STAGES:
            d = _stage_rows(attempts, f_cmd, stage)
            f = d.loc[d["success"].astype(bool), "f_res"]
            rows.append({"f_cmd": float(f_cmd), "stage": stage,
                         "f_res_min": float(f.min()) if len(f) else math.nan,
                         "f_res_max": float(f.max()) if len(f) else math.nan})  # fmt: skip
    return pd.DataFrame(rows)


def extrapolation_curves(tables: Mapping[str, pd.DataFrame]) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Every task's extrapolation attempts in one table, and its curves.

    ``tables`` maps a task to the attempts of :func:`vfilc.runs.beyond.run_extrapolation`.
    Returns ``(attempts, curve)``: the attempts with a ``task`` column, and per task, command
    and stage the row of :func:`vfilc.ilc.extrapolation.extrapolation_summary` with ``task``
    and, for the figure's bars, ``f_res_min`` and ``f_res_max`` of the successful trials.
    """
    attempts, curves = [], []
    for task, att in tables.items():
        check_task(task)
        attempts.append(att.assign(task=task))
        curve = extrapolation_summary(att).assign(task=task)
        curves.append(curve.merge(_spread(att), on=["f_cmd", "stage"], how="left"))
    if not attempts:
        raise ConfigError("tables must hold at least one task's attempts")
    return pd.concat(attempts, ignore_index=True), pd.concat(curves, ignore_index=True)


def speed_limit_at(attempts: pd.DataFrame) -> float:
    """The lowest command at which any of ``attempts`` hit the speed limit (inf if none): any
    method and any iteration, VFILC's middle ones included, which no curve draws but where a
    trial can spend its retries and stop."""
    hit = attempts[attempts["failure"].fillna("").astype(str) == "speed_limit"]
    return float(hit["f_cmd"].min()) if len(hit) else math.inf


def curve_counts(curve: pd.DataFrame) -> pd.DataFrame:
    """One row per point the curve figure draws (a stage at a command with a successful
    trial): ``n``, the trials it rests on, and ``ran``, the trials run there."""
    drawn = curve[curve["successes"] > 0]
    return pd.DataFrame({"n": drawn["successes"].astype(int), "ran": drawn["n_trials"].astype(int)})


def _undrawn(curve: pd.DataFrame) -> tuple[int, int]:
    """The stages and commands the curve figure draws no point at: where every attempt
    failed, and where no trial reached."""
    failed = int(((curve["successes"] == 0) & (curve["attempts"] > 0)).sum())
    return failed, int((curve["attempts"] == 0).sum())


def curve_note(curve: pd.DataFrame) -> str:
    """What the curve figure writes under its panels (:func:`vfilc.book.plots.note`): the
    counts :func:`curve_caption` states of its points."""
    from vfilc.book.plots import counts_note

    failed, unreached = _undrawn(curve)
    text = counts_note(curve_counts(curve))
    if failed + unreached:
        text += (
            f"; none at {failed + unreached} of the {len(curve)} stages and commands "
            f"({failed} all failed, {unreached} not reached)"
        )
    return text


def curve_caption(curve: pd.DataFrame, attempts: pd.DataFrame, iterations: int) -> str:
    """The extrapolation figure's caption, from what it draws (:func:`extrapolation_curves`'
    attempts and curve) and VFILC's last iteration ``iterations``: what the bars are, how many
    trials each point rests on, which settings have no point, and where a red line is drawn
    (:func:`speed_limit_at`)."""
    tasks = list(dict.fromkeys(curve["task"]))
    n_cmd = ", ".join(f"{t} {curve[curve.task == t].f_cmd.nunique()} commands" for t in tasks)
    failed, unreached = _undrawn(curve)
    why = []
    if failed:
        why.append(f"{failed} where every attempt failed, a success rate of 0 below")
    if unreached:
        why.append(
            f"{unreached} that no trial reached, every trial having stopped at an earlier "
            "iteration, with no success rate either"
        )
    missing = (
        f"; no point is drawn where no trial succeeded at a stage and command "
        f"({failed + unreached} of the {len(curve)}: {', and '.join(why)})"
        if why
        else ""
    )
    hits = {t: speed_limit_at(attempts[attempts.task == t]) for t in tasks}
    hits = {t: f for t, f in hits.items() if math.isfinite(f)}
    if hits:
        at = ", ".join(f"{t} {f:g} Hz" for t, f in hits.items())
        shown = "The demonstrated band is shaded, the dotted diagonal is the command, and a red "
        shown += "dashed line marks the lowest command at which an attempt, at any iteration, "
        shown += f"hit the speed limit ({at})"
    else:
        shown = "The demonstrated band is shaded and the dotted diagonal is the command; no "
        shown += "attempt hit the speed limit"
    return (
        "Top: the real frequency against the command for non-VFIL, plain VFIL (VFILC's first "
        f"iteration) and VFILC's iteration {iterations} (basic gains) on each task's trained "
        f"condition ({n_cmd}), with bars from the lowest to the highest trial: "
        f"{describe_counts(curve_counts(curve), at='its command and stage')}{missing}. "
        f"{shown}. Bottom: the success rate of the same attempts. There is no counterpart in "
        "the paper, which ran two commands per task."
    )


def _hz_list(freqs: list[float]) -> str:
    """``"0.3 Hz"``, ``"0.3 and 0.5 Hz"``, ``"0.3, 0.5 and 2 Hz"``."""
    parts = [f"{f:g}" for f in freqs]
    text = parts[0] if len(parts) == 1 else ", ".join(parts[:-1]) + " and " + parts[-1]
    return f"{text} Hz"


def following_lines(curve: pd.DataFrame, attempts: pd.DataFrame | None = None) -> str:
    """Markdown, one item per task and stage: the commands where the stage follows the
    command within 5 % (:func:`vfilc.ilc.extrapolation.following_range`), and what failed;
    where no trial reached the stage at a command, the failures that stopped the trials
    there, from ``attempts`` (:func:`extrapolation_curves`')."""
    tasks = list(dict.fromkeys(curve["task"]))
    follow = pd.concat(
        [following_range(curve[curve.task == t]).assign(task=t) for t in tasks], ignore_index=True
    )
    lines = []
    for _, r in follow.iterrows():
        d = curve[(curve.task == r.task) & (curve.stage == r.stage)]
        kinds = [
            k.split(":")[0]
            for f in d["failures"]
            if f
            for k in f.split(",")
            for _ in range(int(k.split(":")[1]))
        ]
        fails = fmt_failures(kinds, terms=True)
        if not np.isfinite(r.lowest):
            span = f"at no command (0 of {len(d)} commands)"
        else:
            run = (
                f"at {r.lowest:g} Hz"
                if r.lowest == r.highest
                else (f"from {r.lowest:g} to {r.highest:g} Hz")
            )
            # the longest run of neighbouring commands, and the count over the whole grid
            span = (
                f"{run} (its longest run of neighbouring commands), at {r.followed} of "
                f"{len(d)} commands in all"
            )
        unreached = sorted(float(f) for f in d.loc[d["attempts"] == 0, "f_cmd"])
        stopped = ""
        if unreached and attempts is None:
            stopped = (
                f"; at {_hz_list(unreached)} no trial reached this stage (each stopped at an "
                "earlier iteration)"
            )
        elif unreached:
            at = attempts[(attempts.task == r.task) & (attempts.method == "vfilc")]
            each = []
            for f in unreached:
                bad = at[np.isclose(at.f_cmd, f) & ~at.success.astype(bool)]
                each.append(f"{f:g} Hz: {fmt_failures(bad.failure, terms=True)}")
            stopped = (
                f"; at {_hz_list(unreached)} no trial reached this stage; the failures that "
                f"stopped them at earlier iterations: {'; '.join(each)}"
            )
        lines.append(
            f"* **{r.task}, {r.stage}** follows the command within 5 % {span}; "
            f"failed attempts at this stage: {fails}{stopped}."
        )
    return "\n".join(lines)


# --- 2. per-cycle ILC ------------------------------------------------------------------------

#: the tasks whose extrapolated command the per-cycle law is tried at
PER_CYCLE_TASKS: tuple[str, ...] = ("wiping", "shaking")

#: the two laws compared, as the figure and the table name them
LAWS: tuple[str, str] = ("per iteration (eq. 1)", "per cycle")


def per_cycle_commands() -> dict[str, float]:
    """Task -> the command its per-cycle trials run at: its extrapolated command, as
    :func:`vfilc.runs.beyond.run_per_cycle` has it."""
    return {t: max(TASKS[t].trial_freqs) for t in PER_CYCLE_TASKS}


def _counterparts(table: pd.DataFrame, f_cmd: float, n_trials: int) -> pd.DataFrame:
    """The protocol's VFILC trials (basic gains) at ``f_cmd`` with the per-cycle trials'
    trial numbers."""
    return table[
        (table.method == "vfilc")
        & (table.gain_set == "basic")
        & (table.f_cmd == f_cmd)
        & (table.trial < n_trials)
    ]


def protocol_cycles(
    protocol: Mapping[str, pd.DataFrame],
    commands: Mapping[str, float],
    n_trials: int,
    root: Path | None = None,
) -> pd.DataFrame:
    """The motion cycles of the per-cycle trials' per-iteration counterparts: the protocol's
    VFILC trials (basic gains) at the same commands, conditions and trial numbers, read
    offline from their saved trajectories (:func:`vfilc.runs.beyond.cycle_periods`).

    ``protocol`` maps a task to its protocol table; ``root`` is the results folder the
    trajectories were saved under (``data/results`` by default, as the protocol's).  One row
    per cycle, with ``task, condition, trial, f_cmd``.
    """
    traj_root = (root if root is not None else DATA_DIR / "results") / "trajectories"
    out = []
    for task, f_cmd in commands.items():
        tab = _counterparts(protocol[task], f_cmd, n_trials)
        for (cond, trial), rows in tab.groupby(["condition", "trial"]):
            name = f"{task}_vfilc_{cond}_{f_cmd:g}Hz_basic_t{trial}"
            tr = pd.read_parquet(traj_root / task / f"{name}.parquet")
            c = cycle_periods(tr, rows, task)
            if len(c):
                out.append(c.assign(task=task, condition=cond, trial=trial, f_cmd=f_cmd))
    if not out:
        raise ConfigError("no saved trajectory of the per-cycle trials' counterparts has a cycle")
    return pd.concat(out, ignore_index=True)


def cycle_errors(cycles: pd.DataFrame, keys: list[str]) -> pd.DataFrame:
    """``|f_cmd - f_cycle|`` (``abs_error``) against the cycles executed in the trial so far
    (``n``), the cycles taken in the order of ``keys`` within each trial."""
    d = cycles.sort_values(keys)
    d = d.assign(n=d.groupby(["task", "condition", "trial"]).cumcount() + 1)
    return d.assign(abs_error=(d.f_cmd - d.f_cycle).abs())


def cycle_error_curves(
    per_cycle: pd.DataFrame,
    per_iteration: pd.DataFrame,
    tasks: Sequence[str] = PER_CYCLE_TASKS,
) -> dict[str, dict[str, pd.DataFrame]]:
    """Task -> law (:data:`LAWS`) -> the mean error of the n-th executed cycle over the trials
    (``mean`` and ``count`` by ``n``), kept where at least half as many cycles as at the
    best-covered ``n`` are behind it.

    ``per_cycle``: the rows of :func:`vfilc.runs.beyond.run_per_cycle` (its ``kind = "cycle"``
    rows are used); ``per_iteration``: :func:`protocol_cycles`.  A task without cycles gets
    empty curves.
    """
    errs = {
        LAWS[0]: cycle_errors(per_iteration, ["iteration", "attempt", "cycle"]),
        LAWS[1]: cycle_errors(per_cycle[per_cycle.kind == "cycle"], ["iteration", "attempt", "t"]),
    }
    out: dict[str, dict[str, pd.DataFrame]] = {}
    for task in tasks:
        out[task] = {}
        for law, d in errs.items():
            st = d[d.task == task].groupby("n").abs_error.agg(["mean", "count"])
            out[task][law] = st[st["count"] >= max(1, st["count"].max() // 2)]
    return out


def per_cycle_summary(
    per_cycle: pd.DataFrame,
    protocol: Mapping[str, pd.DataFrame],
    commands: Mapping[str, float],
    n_trials: int,
    n_iterations: int,
) -> pd.DataFrame:
    """Per task, condition and law: attempts, success rate, the mean ``|f_cmd - f_res|`` of
    the successful attempts at iteration 1 and at iteration ``n_iterations``, and the
    failures; the per-iteration law is the protocol's trials of :func:`protocol_cycles` up
    to ``n_iterations``, the per-cycle one :func:`vfilc.runs.beyond.run_per_cycle`'s
    attempts.  Condition by condition, so that the two laws' means are over the same
    surface or volume (pooled, one law's could rest on one condition only)."""
    rows = []
    att = per_cycle[per_cycle.kind == "attempt"]
    for task, f_cmd in commands.items():
        a = att[att.task == task]
        p = _counterparts(protocol[task], f_cmd, n_trials)
        p = p[p.iteration <= n_iterations]
        for cond in sorted(set(a.condition) | set(p.condition)):
            for label, d in ((LAWS[0], p[p.condition == cond]), (LAWS[1], a[a.condition == cond])):
                ok = d[d.success.astype(bool)]
                e = (ok.f_cmd - ok.f_res).abs().groupby(ok.iteration).mean()
                rows.append(
                    {
                        "task": task,
                        "condition": cond,
                        "law": label,
                        "attempts": len(d),
                        "success rate (%)": round(100 * d.success.astype(bool).mean(), 1),
                        "|f_cmd - f_res| iteration 1": e.get(1, np.nan),
                        "successes at iteration 1": int((ok.iteration == 1).sum()),
                        f"|f_cmd - f_res| iteration {n_iterations}": e.get(n_iterations, np.nan),
                        f"successes at iteration {n_iterations}": int(
                            (ok.iteration == n_iterations).sum()
                        ),
                        "failures": fmt_failures(d.failure[~d.success.astype(bool)]),
                    }
                )
    return pd.DataFrame(rows)


def _linked_failures(text: str) -> str:
    """A :func:`fmt_failures` string (``"grasp_lost 4, speed_limit 1"``) with each kind
    linked to its glossary entry, for prose."""
    if text == "none":
        return text
    parts = []
    for item in text.split(", "):
        kind, _, n = item.rpartition(" ")
        parts.append(f"{failure_term(kind)} {n}" if kind else item)
    return ", ".join(parts)


def _law_errors(r: pd.DataFrame, col: str, n_col: str, which: str, *, short: bool = False) -> str:
    """The two laws' mean error in ``col`` of one task's :func:`per_cycle_summary` rows, over
    the successes counted in ``n_col``; ``short`` for a second iteration after the first."""
    cycle, plain = float(r.loc[LAWS[1], col]), float(r.loc[LAWS[0], col])
    n_c, n_p = (int(r.loc[law, n_col]) for law in (LAWS[1], LAWS[0]))
    if math.isfinite(cycle) and math.isfinite(plain):
        if short:
            return f"in {which} by {cycle:.3f} Hz against {plain:.3f} Hz (over {n_c} and {n_p})"
        return (
            f"in {which} the per-cycle law's real frequency erred by {cycle:.3f} Hz against "
            f"{plain:.3f} Hz for equation 1's (means over {n_c} and {n_p} successful "
            "attempts, of trials that need not be the same)"
        )
    said = [  # a law without a success there has no error to give
        f"{owner} erred by {v:.3f} Hz" if math.isfinite(v) else f"no {law} attempt succeeded"
        for owner, law, v in (
            ("the per-cycle law", "per-cycle", cycle),
            ("equation 1", "per-iteration", plain),
        )
    ]
    return f"in {which} {said[0]}, and {said[1]}"


def per_cycle_lines(summary: pd.DataFrame) -> str:
    """Markdown, one item per task and condition of :func:`per_cycle_summary`: each law's
    error in the first and in the last iteration, the success rates and the failures by
    kind."""
    lines = []
    cols = summary.columns[summary.columns.str.startswith("|f_cmd - f_res| iteration ")]
    last_col = max(cols, key=lambda c: int(c.rsplit(" ", 1)[1]))
    n_last = int(last_col.rsplit(" ", 1)[1])
    for (task, cond), r in summary.groupby(["task", "condition"], sort=False):
        r = r.set_index("law")
        c1 = "|f_cmd - f_res| iteration 1"
        said = [_law_errors(r, c1, "successes at iteration 1", "iteration 1")]
        first_full = bool(np.isfinite(r[c1].astype(float)).all())  # then the next one is short
        if n_last > 1:
            said.append(
                _law_errors(
                    r,
                    last_col,
                    f"successes at iteration {n_last}",
                    f"iteration {n_last}",
                    short=first_full,
                )
            )
        fails = (
            f"failures: per-cycle {_linked_failures(str(r.loc[LAWS[1], 'failures']))}, "
            f"per-iteration {_linked_failures(str(r.loc[LAWS[0], 'failures']))}"
        )
        rates = [
            f"{float(v):.0f} %" if math.isfinite(float(v)) else "n/a (no attempt)"
            for v in (r.loc[LAWS[1], "success rate (%)"], r.loc[LAWS[0], "success rate (%)"])
        ]
        lines.append(
            f"* **{task}, {cond}**: {'; '.join(said)}. Success rates {rates[0]} per cycle and "
            f"{rates[1]} per iteration; {fails}."
        )
    return "\n".join(lines)


# --- 3. a filtered D term ---------------------------------------------------------------------


def d_filter_trials(wiping: pd.DataFrame, filtered: pd.DataFrame, pole: float) -> pd.DataFrame:
    """The wiping protocol's large-Kd VFILC trials (``filter = "off"``) and the same trials
    with the D term filtered (:func:`vfilc.runs.beyond.run_d_filter`, ``filter = "a = <pole>"``)
    in one table."""
    off = wiping[(wiping.method == "vfilc") & (wiping.gain_set == "large_kd")]
    return pd.concat(
        [off.assign(filter="off"), filtered.assign(filter=f"a = {pole}")], ignore_index=True
    )


def d_filter_summary(trials: pd.DataFrame, wiping: pd.DataFrame, pole: float) -> pd.DataFrame:
    """Per command, condition and filter of :func:`d_filter_trials`: the plant's slope there
    (:func:`vfilc.book.report.measured_slope`, from every successful attempt of the wiping
    protocol's gain sets), the spectral radius and the prediction for the large-Kd gains with
    the filter or without, the observed convergence (with the noise of ``f_res`` at the
    command, :func:`vfilc.book.report.fixed_reference_noise`, or the slope fit's residual),
    the sign flips, the spread of ``f_res`` over the last three iterations and the success
    rate."""
    rows = []
    for (f_cmd, filt), d in trials.groupby(["f_cmd", "filter"], sort=False):
        for cond, dc in d.groupby("condition"):
            ok = dc[dc.success.astype(bool)]
            errs = ok.assign(error=ok.f_cmd - ok.f_res)[["trial", "iteration", "error"]]
            est = measured_slope(wiping, f_cmd, cond)
            a = None if filt == "off" else pole
            pred = (
                predict_convergence(est.slope, "large_kd", slope_se=est.stderr, d_filter=a)
                if est
                else None
            )
            enough = len(errs) and errs.iteration.nunique() >= 3 and est is not None
            noise = fixed_reference_noise(wiping, f_cmd, cond)  # f_res's spread at the command
            if enough and not np.isfinite(noise):
                noise = est.residual_std
            obs = classify_convergence(errs, noise) if enough else None
            late = ok[ok.iteration >= ok.iteration.max() - 2]
            rows.append(
                {
                    "f_cmd": f_cmd,
                    "condition": cond,
                    "D filter": filt,
                    "slope": est.slope if est else np.nan,
                    "rho": pred.rho if pred else np.nan,
                    "predicted": pred.verdict if pred else "no slope",
                    "observed": obs.verdict if obs else "too few iterations",
                    "sign flips (%)": 100 * obs.flip_fraction if obs else np.nan,
                    "late spread (Hz)": late.groupby("iteration").f_res.std().mean(),
                    "success rate (%)": 100 * dc.success.astype(bool).mean(),
                }
            )
    return pd.DataFrame(rows)


def _pair(a: pd.Series, b: pd.Series, col: str, fmt: str) -> str:
    """``"1.39 → 0.71"``: ``col`` of row ``a`` and of row ``b`` (n/a where NaN)."""
    show = [format(float(v), fmt) if math.isfinite(float(v)) else "n/a" for v in (a[col], b[col])]
    return f"{show[0]} → {show[1]}"


def d_filter_lines(summary: pd.DataFrame) -> str:
    """Markdown: what :func:`d_filter_summary` shows, setting by setting, without the filter
    and with it (rho and the prediction, the observed convergence, the sign flips and the
    success rate), and how many settings the filter moved from a predicted divergence to a
    predicted convergence, and from a diverging or oscillating observation to a converged
    one."""
    off = summary[summary["D filter"] == "off"].set_index(["f_cmd", "condition"])
    on = summary[summary["D filter"] != "off"]
    if on.empty or off.empty:
        return "The filtered trials and the protocol's share no setting to compare."
    label = str(on["D filter"].iloc[0])
    on = on.set_index(["f_cmd", "condition"])
    both = [k for k in off.index if k in on.index]
    items, fixed_pred, was_div, fixed_obs, was_bad = [], 0, 0, 0, 0
    for k in both:
        a, b = off.loc[k], on.loc[k]

        items.append(
            f"- {k[0]:g} Hz, {k[1]}: rho {_pair(a, b, 'rho', '.2f')} (predicted {a.predicted} → "
            f"{b.predicted}); observed {a.observed} → {b.observed}; sign flips "
            f"{_pair(a, b, 'sign flips (%)', '.0f')} %; "
            f"success {_pair(a, b, 'success rate (%)', '.0f')} %."
        )
        if a.predicted == "diverges":
            was_div += 1
            fixed_pred += b.predicted == "converges"
        if a.observed in ("diverging", "oscillating"):
            was_bad += 1
            fixed_obs += b.observed == "converged"
    head = (
        f"Without the filter and with it ({label}), setting by setting of the table above "
        "(both rows take the protocol's slope at the command: the filter acts in the ILC, not "
        "on the plant):"
    )
    tail = (
        f"The filter moved the prediction from *diverges* to *converges* at {fixed_pred} of "
        f"the {was_div} settings predicted to diverge without it, and the observation from "
        f"diverging or oscillating to *converged* at {fixed_obs} of the {was_bad} settings "
        "observed so."
    )
    return head + "\n\n" + "\n".join(items) + "\n\n" + tail


# --- 4. the measured stability map ----------------------------------------------------------


def _curve_slopes(att: pd.DataFrame) -> tuple[pd.DataFrame, pd.DataFrame]:
    """One task's successful VFILC attempts on the curve, and VFIL's local slope at the grid
    command nearest the reference where each command's trials settled (the mean ``f_ref`` of
    the last iteration's successes; :func:`vfilc.runs.beyond.local_slopes`)."""
    vf = att[(att.method == "vfilc") & att.success.astype(bool)]
    settled = vf[vf.iteration == vf.iteration.max()].groupby("f_cmd").f_ref.mean().to_dict()
    return vf, local_slopes(att, at=settled)


def operating_points(
    attempts: pd.DataFrame,
    gain_sets: Mapping[str, Gains] = GAIN_SETS,
    *,
    observed: str = "basic",
) -> pd.DataFrame:
    """Every command of the extrapolation curve as an operating point of the ILC, one row per
    task, command and gain set.

    The slope is VFIL's (the VFILC trials' first iteration) at the grid command nearest the
    reference where the VFILC trials settled (the mean ``f_ref`` of their last iteration's
    successes) and its neighbours (:func:`vfilc.runs.beyond.local_slopes`).  For each gain set
    of ``gain_sets``: the spectral radius at that slope and the prediction allowing for two
    standard errors of it (:func:`vfilc.ilc.stability.predict_convergence`).  ``observed`` is
    the gain set the curve's trials ran (its rows alone carry what they did,
    :func:`vfilc.ilc.stability.classify_convergence` over their iterations with the slope
    fit's residual as the noise; NaN on the other rows, and where fewer than three iterations
    succeeded), and the error's measured decay per iteration with its interval over trials
    (``decay``, ``decay_low``, ``decay_high``: :func:`vfilc.ilc.stability.observed_decay`),
    the number to set beside ``rho``.

    ``attempts``: :func:`extrapolation_curves`'s, with its ``task`` column.
    """
    if observed not in gain_sets:
        raise ConfigError(f"observed: {observed!r} is not one of the gain sets {list(gain_sets)}")
    rows = []
    for task in dict.fromkeys(attempts["task"]):
        att = attempts[attempts.task == task]
        vf, sl = _curve_slopes(att)
        for _, r in sl.iterrows():
            d = vf[vf.f_cmd == r.f_cmd]
            errs = d.assign(error=d.f_cmd - d.f_res)[["trial", "iteration", "error"]]
            obs = classify_convergence(errs, r.noise_hz) if errs.iteration.nunique() >= 3 else None
            dec = observed_decay(errs, r.noise_hz) if len(errs) else None
            for g, gains in gain_sets.items():
                mine = dec is not None and g == observed
                pred = predict_convergence(r.slope, gains, slope_se=r.slope_se)
                rows.append(
                    {
                        "task": task,
                        "f_cmd": r.f_cmd,
                        "gain set": g,
                        "slope": r.slope,
                        "slope_se": r.slope_se,
                        "rho": pred.rho,
                        "predicted": pred.verdict,
                        "observed": obs.verdict if (obs and g == observed) else np.nan,
                        "decay": dec.rate if mine else np.nan,
                        "decay_low": dec.low if mine else np.nan,
                        "decay_high": dec.high if mine else np.nan,
                    }
                )
    return pd.DataFrame(rows)


def _map_counts(
    points: pd.DataFrame, s_range: tuple[float, float], curve: pd.DataFrame
) -> list[tuple[str, int, int, int]]:
    """Per task of the stability map: its points with a slope, its commands on the curve,
    and its points outside the slope axis ``s_range``."""
    lo, hi = s_range
    rows = []
    for task in dict.fromkeys(points["task"]):
        d = points[points.task == task]
        fin = d[np.isfinite(d.slope.astype(float))]
        outside = int(((fin.slope < lo) | (fin.slope > hi)).sum())
        n_cmd = int(curve.loc[curve.task == task, "f_cmd"].nunique())
        rows.append((task, len(fin), n_cmd, outside))
    return rows


def stability_map_note(
    points: pd.DataFrame, s_range: tuple[float, float], curve: pd.DataFrame
) -> str:
    """What the stability map writes under its panels (:func:`vfilc.book.plots.note`): the
    counts :func:`stability_map_caption` states, per task."""
    rows = _map_counts(points, s_range, curve)
    text = "commands with a slope: " + ", ".join(f"{t} {d} of {n}" for t, d, n, _ in rows)
    off = sum(o for *_, o in rows)
    return text + (f"; {off} off the slope axis" if off else "")


def stability_map_caption(
    points: pd.DataFrame, s_range: tuple[float, float], curve: pd.DataFrame, observed: str
) -> str:
    """The stability-map figure's caption, from the points it draws (:func:`operating_points`'
    rows of one gain set), its slope axis ``s_range``, the extrapolation ``curve`` they come
    from and the gain set ``observed`` the trials ran: how many of each task's commands have
    a point, and which lie off the axis (drawn at its edge)."""
    lo, hi = s_range
    parts, off = [], []
    for task, drawn, n_cmd, _ in _map_counts(points, s_range, curve):
        fin = points[(points.task == task) & np.isfinite(points.slope.astype(float))]
        off += [f"{task} {r.f_cmd:g} Hz at s = {r.slope:.2f}"
                for r in fin.itertuples() if r.slope < lo or r.slope > hi]  # fmt: skip
        cmds = "command" if n_cmd == 1 else "commands"
        parts.append(f"{task} {drawn} of its {n_cmd} {cmds}")
    tail = (
        f" Outside the slope axis ({lo:g} to {hi:g}), drawn as an arrow head at its edge: "
        + "; ".join(off)
        + "."
        if off
        else ""
    )
    return (
        "The spectral radius rho of the ILC's error recursion (colour) over the plant's slope "
        "and a gain scale c for each gain set (black: rho = 1). The commands of the "
        "extrapolation curve where a local slope of VFIL could be measured are drawn at their "
        "true coordinates, c = 1 and that slope, with two standard errors of it; each task "
        f"has its own marker ({'; '.join(parts)}). On the {observed} panel, the gain set the "
        "curve's trials ran, a filled marker converged and an open one did not; on the "
        "other panels the same slopes are crosses, with no verdict, since no trial ran "
        f"those gains.{tail} There is no counterpart in the paper; cf. the ILC chapter's "
        "map on the stand-in plant."
    )


def _lie(n: int) -> str:
    """``"1 lies"``, ``"3 lie"``."""
    return f"{n} lies" if n == 1 else f"{n} lie"


def stability_agreement(points: pd.DataFrame, gain_set: str = "basic") -> str:
    """One paragraph on :func:`operating_points`: with ``gain_set``, how many operating points
    have an observation, how many a definite prediction, on how many the two agree, and how
    many lie within two standard errors of the stability limit."""
    b = points[(points["gain set"] == gain_set) & points.observed.notna()]
    scored = b[b.predicted != "uncertain"]
    agree = ((scored.predicted == "converges") == (scored.observed == "converged")).sum()
    text = (
        f"With the {gain_set} gains, {len(b)} operating points have an observation; "
        f"{len(scored)} of them a definite prediction, and prediction and observation agree on "
        f"{agree}. {_lie(int((b.predicted == 'uncertain').sum()))} within two standard errors of "
        "the stability limit (predicted *uncertain*)."
    )
    if "decay" not in points.columns:
        return text
    g = points[points["gain set"] == gain_set]
    meas = g[np.isfinite(g.decay.astype(float))]
    if meas.empty:
        return text + " At no point could the error's decay per iteration be measured."
    each = []
    for r in meas.itertuples():
        iv = f" [{r.decay_low:.2f}, {r.decay_high:.2f}]" if math.isfinite(r.decay_low) else ""
        each.append(f"{r.task} {r.f_cmd:g} Hz {r.decay:.2f}{iv} against {r.rho:.2f}")
    with_iv = meas[np.isfinite(meas.decay_low.astype(float))]
    inside = int(within_interval(with_iv.rho, with_iv.decay_low, with_iv.decay_high).sum())
    tested = (
        f"; at {len(with_iv)} of them the trials give an interval, and rho lies inside it at "
        f"{inside}"
        if len(with_iv)
        else "; no point rests on the two or more trials an interval needs"
    )
    return (
        text + " Tested against the theory's own number, the spectral radius rho: the error's "
        "decay per iteration (a line through log |error| over the iterations, errors above "
        f"twice the plant's noise) was measured at {len(meas)} "
        f"{'point' if len(meas) == 1 else 'points'}{tested}. Measured"
        + (" [95 % interval over trials]" if len(with_iv) else "")
        + " against rho: "
        + "; ".join(each)
        + "."
    )


# --- the two slopes of the book ----------------------------------------------------------


def slope_comparison(attempts: pd.DataFrame, protocol: Mapping[str, pd.DataFrame]) -> pd.DataFrame:
    """The plant's slope ``df_res/df_ref`` as the task chapters measure it beside this
    chapter's, at every command of the protocol on the curve's condition.

    * ``slope_protocol``: :func:`vfilc.book.report.measured_slope`, one line through every
      successful VFILC attempt at the command (each at the reference the ILC gave it), so
      over the references the ILC visited (``ref_lo`` to ``ref_hi``, ``n_protocol``
      attempts);
    * ``slope_curve``: VFIL's local slope on the curve (:func:`operating_points`' slope), over
      the grid commands ``cmd_lo`` to ``cmd_hi`` around the reference where the curve's
      trials settled;
    * ``slope_curve_span``: VFIL's curve fitted over the protocol's span instead (its
      first iterations at the grid commands from ``ref_lo`` to ``ref_hi``; NaN with fewer
      than two such commands);
    * ``agree``: whether the two slopes differ by at most two standard errors of their
      difference (``sqrt(se_protocol**2 + se_curve**2)``); NaN where one is missing;
    * ``no_curve_slope``: why the curve has no local slope there ("" where it has one).

    ``attempts``: :func:`extrapolation_curves`' attempts; ``protocol``: each task's protocol
    table (:func:`vfilc.runs.protocol.run_protocol`).
    """
    rows = []
    for task in dict.fromkeys(attempts["task"]):
        if task not in protocol:
            continue
        att = attempts[attempts.task == task]
        vf, sl = _curve_slopes(att)
        first = vf[vf.iteration == 1]
        table = protocol[task]
        for cond in dict.fromkeys(att.condition):
            at_cond = table[(table.method == "vfilc") & (table.condition == cond)]
            for f in sorted(at_cond.f_cmd.unique()):
                ok = at_cond[(at_cond.f_cmd == f) & at_cond.success.astype(bool)]
                est = measured_slope(table, f, cond)
                lo, hi = (
                    (float(ok.f_ref.min()), float(ok.f_ref.max())) if len(ok) else (np.nan,) * 2
                )
                loc = sl[np.isclose(sl.f_cmd, f)]
                inside = first[(first.f_cmd >= lo - 1e-9) & (first.f_cmd <= hi + 1e-9)]
                over = (
                    estimate_slope(inside.f_cmd.to_numpy(), inside.f_res.to_numpy())
                    if inside.f_cmd.nunique() >= 2 and len(inside) >= 3
                    else None
                )
                row = {
                    "task": task,
                    "f_cmd": float(f),
                    "condition": cond,
                    "slope_protocol": est.slope if est else np.nan,
                    "se_protocol": est.stderr if est else np.nan,
                    "ref_lo": lo,
                    "ref_hi": hi,
                    "n_protocol": len(ok),
                    "slope_curve": float(loc.slope.iloc[0]) if len(loc) else np.nan,
                    "se_curve": float(loc.slope_se.iloc[0]) if len(loc) else np.nan,
                    "cmd_lo": float(loc.span_lo.iloc[0]) if len(loc) else np.nan,
                    "cmd_hi": float(loc.span_hi.iloc[0]) if len(loc) else np.nan,
                    "slope_curve_span": over.slope if over else np.nan,
                    "se_curve_span": over.stderr if over else np.nan,
                }
                if len(loc):
                    row["no_curve_slope"] = ""
                elif not np.isclose(first.f_cmd, f).any():
                    row["no_curve_slope"] = "VFIL's first iteration on the curve failed there"
                else:
                    row["no_curve_slope"] = "too few curve points near where its trials settled"
                diff = abs(row["slope_protocol"] - row["slope_curve"])
                se = math.hypot(row["se_protocol"], row["se_curve"])
                row["agree"] = bool(diff <= 2 * se) if math.isfinite(diff + se) else np.nan
                rows.append(row)
    return pd.DataFrame(rows)


def _slope(v: float, se: float) -> str:
    """A slope with its standard error to two significant figures, the slope to as many
    decimals (at least two): ``0.910 ± 0.011``; a fit through its points exactly says so."""
    if not math.isfinite(se):
        return f"{v:.2f}"
    if se < 1e-12:
        return f"{v:.2f} (the points on a line)"
    d = max(2, 1 - math.floor(math.log10(se)))
    return f"{v:.{d}f} ± {se:.{d}f}"


def slope_lines(cmp: pd.DataFrame) -> str:
    """What :func:`slope_comparison` shows, in words: both definitions, each command's two
    slopes with their spans, and at how many commands they agree."""
    intro = (
        "Two measurements of the same slope df_res/df_ref appear in this book. The task "
        "chapters fit one line through every successful VFILC attempt at a command, each at "
        "the reference the ILC gave it, so their span is the references the ILC visited. "
        "This chapter fits VFIL's curve (first iterations, one per grid command) at the grid "
        "command nearest where the trials settled and its neighbours, so its span is the "
        "grid's spacing around that point. Where the response is not a line, two spans give "
        "two slopes."
    )
    if cmp.empty:
        return intro + " No command of the protocol lies on the curve's condition."
    each, both = [], 0
    for r in cmp.itertuples():
        head = f"{r.task} {r.f_cmd:g} Hz ({r.condition}): "
        if math.isfinite(r.slope_protocol):
            prot = (
                f"task chapter {_slope(r.slope_protocol, r.se_protocol)} over references "
                f"{r.ref_lo:.2f}–{r.ref_hi:.2f} Hz ({r.n_protocol} attempts)"
            )
        else:
            prot = "task chapter: fewer than three references, no slope"
        if math.isfinite(r.slope_curve):
            here = (
                f"this chapter {_slope(r.slope_curve, r.se_curve)} over commands "
                f"{r.cmd_lo:g}–{r.cmd_hi:g} Hz"
            )
        else:
            here = f"this chapter: no local slope ({r.no_curve_slope})"
        span = (
            f"; the curve over the task chapter's span gives "
            f"{_slope(r.slope_curve_span, r.se_curve_span)}"
            if math.isfinite(r.slope_curve_span)
            else ""
        )
        verdict = ""
        if isinstance(r.agree, bool | np.bool_):
            both += 1
            verdict = (
                " (within two standard errors of their difference)"
                if r.agree
                else " (apart by more than two standard errors of their difference)"
            )
        each.append(f"{head}{prot}; {here}{span}{verdict}")
    agree = int((cmp.agree == True).sum())  # noqa: E712 (NaN is neither)
    tail = (
        f" Where both exist ({both} of {len(cmp)} commands), they agree within two standard "
        f"errors at {agree}."
        if both
        else " At no command do both exist."
    )
    return intro + "\n\n" + "\n".join(f"- {e}." for e in each) + "\n\n" + tail.strip()
