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
4. **A measured stability map** and the book's two slopes live in
   :mod:`vfilc.book.stability_map`.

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
from vfilc.core.config import DATA_DIR, TASKS, ConfigError, check_task
from vfilc.ilc.extrapolation import (
    STAGES,
    extrapolation_summary,
    following_range,
)
from vfilc.ilc.stability import (
    classify_convergence,
    predict_convergence,
)
from vfilc.runs.beyond import cycle_periods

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


#: the curve's stages as the prose names them
_STAGE_NAMES = {"non_vfil": "non-VFIL", "vfil": "VFIL (iteration 1)", "vfilc": "VFILC"}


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
            f"* **{r.task}, {_STAGE_NAMES.get(r.stage, r.stage)}** follows the command within "
            f"5 % {span}; "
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


def _said(verdict: object) -> str:
    """A verdict code as the prose writes it: ``not_settled`` -> ``not settled``."""
    return str(verdict).replace("_", " ")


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
            f"{b.predicted}); observed {_said(a.observed)} → {_said(b.observed)}; sign flips "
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
