"""What a task's run shows, computed from its results table for the chapters' text.

Every sentence a chapter prints about its results comes from here or from
:mod:`vfilc.book.paper`, never typed: the failures and what they were
(:func:`failure_table`), how many trials reached their last iteration (:func:`reach_table`),
the error from the first to the last iteration per setting (:func:`error_table`), and the
ILC's convergence per gain set against the prediction of the measured plant slope
(:func:`convergence_table`), which ties a task's iterations to the ILC chapter's analysis.
"""

from __future__ import annotations

import math
import re
from collections import Counter

import numpy as np
import pandas as pd

from vfilc.core.config import GAIN_SETS, check_task
from vfilc.ilc.extrapolation import estimate_slope
from vfilc.ilc.law import REFERENCE_FAILURE
from vfilc.ilc.stability import classify_convergence, predict_convergence
from vfilc.runs.measures import reduction

__all__ = [
    "RATE_POINTS",
    "departure_rule",
    "findings",
    "failure_table",
    "reach_table",
    "error_table",
    "measured_slope",
    "convergence_table",
    "fmt_failures",
    "failure_term",
    "fixed_reference_noise",
    "departures",
]

_SETTING = ["method", "f_cmd", "condition"]


def fmt_failures(kinds: pd.Series | list[str], *, terms: bool = False) -> str:
    """``"speed_limit 12, grasp_lost 1"`` (most frequent first), ``"none"`` when empty; with
    ``terms`` each kind links to its glossary entry (:func:`failure_term`), for prose."""
    c = Counter(str(k) for k in kinds if k)
    name = failure_term if terms else str
    return ", ".join(f"{name(k)} {n}" for k, n in c.most_common()) or "none"


_KIND = re.compile(r"[a-z][a-z0-9_]*")


def failure_term(kind: str) -> str:
    """A failure kind as the prose writes it: a MyST ``{term}`` link to its entry in the
    glossary (which defines every kind the code can report), the reason of an
    ``unstable: <why>`` failure after it; anything that is not a kind is left as it is."""
    head, sep, why = kind.partition(":")
    return f"{{term}}`{head}`{sep}{why}" if _KIND.fullmatch(head) else kind


def failure_table(table: pd.DataFrame) -> pd.DataFrame:
    """Per method, command and condition: attempts, successes, success rate (%) and the
    failures by kind."""
    rows = []
    for key, d in table.groupby(_SETTING, sort=True):
        bad = d[~d.success.astype(bool)]
        rows.append(dict(zip(_SETTING, key, strict=True), attempts=len(d),
                         successes=int(d.success.sum()),
                         **{"success rate (%)": round(100 * d.success.mean(), 1),
                            "failures": fmt_failures(bad.failure)}))  # fmt: skip
    return pd.DataFrame(rows)


def _ended_on_reference(trial: pd.DataFrame) -> bool:
    """Whether a trial's last attempt was equation 1's reference that is not a positive
    frequency (:data:`vfilc.ilc.law.REFERENCE_FAILURE`), which ends a trial unrun."""
    last = trial.sort_values(["iteration", "attempt"]).iloc[-1]
    return (not bool(last.success)) and str(last.failure) == REFERENCE_FAILURE


def reach_table(table: pd.DataFrame) -> pd.DataFrame:
    """Per VFILC setting (command, condition, gain set): trials, how many reached their last
    iteration, and of those that stopped before it, how many stopped on a reference that
    was not positive (the others ran out of retries)."""
    vf = table[table.method == "vfilc"]
    rows = []
    for (f, c, g), d in vf.groupby(["f_cmd", "condition", "gain_set"], sort=True):
        last = int(d.n_iterations.max()) if "n_iterations" in d else int(d.iteration.max())
        per = d.groupby("trial")
        ok = {k: bool(((t.iteration == last) & t.success).any()) for k, t in per}
        on_ref = sum(_ended_on_reference(t) for k, t in per if not ok[k])
        rows.append({"f_cmd": f, "condition": c, "gain_set": g, "trials": per.ngroups,
                     "reached last iteration": sum(ok.values()),
                     "stopped on a reference": on_ref, "last iteration": last})  # fmt: skip
    return pd.DataFrame(rows)


def trial_endings(table: pd.DataFrame) -> dict[str, int]:
    """The trials (any method) that stopped before their last iteration, by why: ``"out of
    retries"`` (one iteration failed more often than the retry cap allows) and
    :data:`vfilc.ilc.law.REFERENCE_FAILURE` (equation 1 asked for a reference that is not a
    positive frequency)."""
    keys = ["method", "f_cmd", "condition", "gain_set", "trial"]
    stopped = table[~table.complete.astype(bool)].groupby(keys)
    on_ref = sum(_ended_on_reference(t) for _, t in stopped)
    return {"out of retries": stopped.ngroups - on_ref, REFERENCE_FAILURE: on_ref}


def error_table(table: pd.DataFrame) -> pd.DataFrame:
    """Per VFILC setting: mean |f_cmd - f_res| at iteration 1 and at the last iteration over
    the trials that reached it (paired), the same over every trial that succeeded at each
    (``... all``, with ``trials at ...``: the figure a reader takes for "all trials"), and
    the non-VFIL baseline's at the same command."""
    vf = table[table.method == "vfilc"]
    nv = table[(table.method == "non_vfil") & table.success.astype(bool)]
    rows = []
    for (f, c, g), d in vf.groupby(["f_cmd", "condition", "gain_set"], sort=True):
        last = int(d.n_iterations.max()) if "n_iterations" in d else int(d.iteration.max())
        ok = d[d.success.astype(bool)]
        e = (ok.f_cmd - ok.f_res).abs()
        e1 = e[ok.iteration == 1].groupby(ok.trial[ok.iteration == 1]).mean()
        eN = e[ok.iteration == last].groupby(ok.trial[ok.iteration == last]).mean()
        both = e1.index.intersection(eN.index)
        b = nv[(nv.f_cmd == f) & (nv.condition == c)]
        rows.append({
            "f_cmd": f, "condition": c, "gain_set": g,
            "|e| iteration 1": float(e1[both].mean()) if len(both) else math.nan,
            "|e| last iteration": float(eN[both].mean()) if len(both) else math.nan,
            "paired trials": len(both), "trials": d.trial.nunique(),
            "|e| iteration 1, all": float(e1.mean()) if len(e1) else math.nan,
            "trials at iteration 1": len(e1),
            "|e| last iteration, all": float(eN.mean()) if len(eN) else math.nan,
            "trials at last iteration": len(eN), "last iteration": last,
            "|e| non-VFIL": float((b.f_cmd - b.f_res).abs().mean()) if len(b) else math.nan,
            "non-VFIL trials": b.trial.nunique(),
        })  # fmt: skip
    out = pd.DataFrame(rows)
    if len(out):
        out["reduction (%)"] = 100 * (1 - out["|e| last iteration"] / out["|e| iteration 1"])
    return out


def measured_slope(table: pd.DataFrame, f_cmd: float, condition: str):
    """The plant's slope df_res/df_ref at a command, from every successful VFILC attempt
    there (all gain sets: their references spread around the command), by least squares
    (:func:`vfilc.ilc.extrapolation.estimate_slope`); None with fewer than three references."""
    d = table[(table.method == "vfilc") & (table.f_cmd == f_cmd) & (table.condition == condition)]
    d = d[d.success.astype(bool)]
    if d.f_ref.round(6).nunique() < 3:
        return None
    return estimate_slope(d.f_ref.to_numpy(), d.f_res.to_numpy())


def fixed_reference_noise(table: pd.DataFrame, f_cmd: float, condition: str) -> float:
    """Standard deviation of ``f_res`` at one fixed reference: VFILC's first iterations at the
    command, which every trial and gain set runs at ``f_ref = f_cmd`` (NaN with fewer than
    three).  It is the noise :func:`vfilc.ilc.stability.classify_convergence` asks for; the slope
    fit's residual is not, where the plant's response is far from a line."""
    d = table[
        (table.method == "vfilc")
        & np.isclose(table.f_cmd, f_cmd)
        & (table.condition == condition)
        & (table.iteration == 1)
    ]
    f = d[d.success.astype(bool)].f_res.to_numpy(dtype=float)
    f = f[np.isfinite(f)]
    return float(np.std(f, ddof=1)) if f.size >= 3 else math.nan


def convergence_table(table: pd.DataFrame, task: str) -> pd.DataFrame:
    """Per command, condition and gain set: the measured slope (:func:`measured_slope`), the
    spectral radius of the ILC's error recursion at it and the prediction
    (:func:`vfilc.ilc.stability.predict_convergence`), the observed behaviour over the trials'
    iterations (:func:`vfilc.ilc.stability.classify_convergence`, with the noise of ``f_res`` at
    the command itself, :func:`fixed_reference_noise`, or the slope fit's residual where too
    few first iterations succeeded), and the sign flips of the error from one iteration to
    the next."""
    check_task(task)
    rows = []
    vf = table[table.method == "vfilc"]
    for (f, c), d in vf.groupby(["f_cmd", "condition"], sort=True):
        est = measured_slope(table, f, c)
        noise = fixed_reference_noise(table, f, c)
        if not math.isfinite(noise) and est is not None:
            noise = est.residual_std
        for g, dg in d.groupby("gain_set", sort=False):
            ok = dg[dg.success.astype(bool)]
            errs = ok.assign(error=ok.f_cmd - ok.f_res)[["trial", "iteration", "error"]]
            row = {"f_cmd": f, "condition": c, "gain_set": g,
                   "trials": dg.trial.nunique(),
                   "trials observed": errs.trial.nunique()}  # fmt: skip
            if est is not None:
                pred = predict_convergence(est.slope, GAIN_SETS[g], slope_se=est.stderr)
                row.update({"slope": est.slope, "slope_se": est.stderr, "rho": pred.rho,
                            "predicted": pred.verdict})  # fmt: skip
            else:
                row.update({"slope": math.nan, "slope_se": math.nan, "rho": math.nan,
                            "predicted": "no slope"})  # fmt: skip
            if len(errs) and est is not None and errs.iteration.nunique() >= 3:
                obs = classify_convergence(errs, noise)
                row.update({"observed": obs.verdict, "sign flips": obs.flip_fraction,
                            "late RMS error": obs.rms_late, "window": obs.k})  # fmt: skip
            else:
                row.update({"observed": "too few iterations", "sign flips": math.nan,
                            "late RMS error": math.nan, "window": 0})  # fmt: skip
            spread = ok[ok.iteration >= max(2, ok.iteration.max() - 2)].groupby("iteration")
            row["late spread (Hz)"] = float(spread.f_res.std().mean()) if len(ok) else math.nan
            rows.append(row)
    return pd.DataFrame(rows)


def _plus_minus(value: float, se: float) -> str:
    """``value ± se`` with as many decimals (2 to 4) as the standard error needs to show a
    non-zero digit, so that a small error does not print as "± 0.00"."""
    decimals = 2
    while decimals < 4 and math.isfinite(se) and 0 < se < 0.5 * 10.0**-decimals:
        decimals += 1
    return f"{value:.{decimals}f} ± {se:.{decimals}f}"


def _hz(x: float) -> str:
    return f"{x:.3f} Hz" if math.isfinite(x) else "n/a"


def _change(reduction: float) -> str:
    """``"a reduction of 66 %"``, or ``"the error 149 % larger"`` for a negative one."""
    if not math.isfinite(reduction):
        return ""
    return (
        f"a reduction of {reduction:.0f} %"
        if reduction >= 0
        else f"the error {-reduction:.0f} % larger"
    )


def _error_line(r: pd.Series, noise: float = math.nan) -> str:
    """One setting of :func:`error_table`: the all-trial errors with their n, and the paired
    ones beside them where the pairing leaves trials out.  Where plain VFIL's error is
    within three times ``noise`` (f_res's spread at the command), a percentage of it says
    little, so the change is given in Hz instead."""
    red = r["reduction (%)"]
    n1, nN, n, last = (int(r["trials at iteration 1"]), int(r["trials at last iteration"]),
                       int(r.trials), int(r["last iteration"]))  # fmt: skip
    paired, both = _change(red), int(r["paired trials"])
    e1, eN = float(r["|e| iteration 1"]), float(r["|e| last iteration"])
    if paired and math.isfinite(noise) and e1 <= 3 * noise and math.isfinite(eN):
        paired = (
            f"a change of {eN - e1:+.3f} Hz (plain VFIL's error is within three times the "
            f"{noise:.3f} Hz spread of f_res at the command, so a percentage of it says little)"
        )
    line = f"* **{r.f_cmd:g} Hz, {r.condition}**: "
    if both == n1 == nN:
        line += (
            f"plain VFIL (iteration 1) errs by {_hz(r['|e| iteration 1'])}, VFILC's iteration "
            f"{last} by {_hz(r['|e| last iteration'])}, over the same {both} of {n} trials"
            + (f", {paired}" if paired else "")
        )
    elif nN == 0:  # nothing to pair: say so instead of printing n/a
        line += (
            f"plain VFIL (iteration 1) errs by {_hz(r['|e| iteration 1, all'])} over {n1} of "
            f"{n} trials; no trial reached VFILC's iteration {last}"
        )
    else:
        all_red = reduction(r["|e| iteration 1, all"], r["|e| last iteration, all"])
        line += (
            f"plain VFIL (iteration 1) errs by {_hz(r['|e| iteration 1, all'])} over {n1} of "
            f"{n} trials, VFILC's iteration {last} by {_hz(r['|e| last iteration, all'])} over "
            f"{nN}"
            + (f" ({_change(all_red)})" if math.isfinite(all_red) else "")
            + f"; paired over the {both} trial{'' if both == 1 else 's'} that reached both, "
            f"{_hz(r['|e| iteration 1'])} to {_hz(r['|e| last iteration'])}"
            + (f", {paired}" if paired else "")
        )
    nb = int(r["non-VFIL trials"])
    return (
        line + f"; non-VFIL errs by {_hz(r['|e| non-VFIL'])} ({nb} trial{'' if nb == 1 else 's'})."
    )


def findings(task: str, table: pd.DataFrame) -> str:
    """The chapter's "what this shows" as Markdown, every number computed from ``table``."""
    check_task(task)
    err = error_table(table)
    reach = reach_table(table)
    fails = failure_table(table)
    conv = convergence_table(table, task)
    out = []
    # 1. the error, first to last iteration, basic gains
    for _, r in err[err.gain_set == "basic"].iterrows():
        out.append(_error_line(r, fixed_reference_noise(table, r.f_cmd, r.condition)))
    text = (
        "**The error over the iterations** (basic gains; the mean over every trial that "
        "succeeded at an iteration, and, where fewer trials reached the last iteration than "
        "the first, beside it the figures paired over the trials that reached both):\n\n"
        + "\n".join(out)
    )
    # 2. trials that reached their last iteration
    short = reach[reach["reached last iteration"] < reach.trials]
    if short.empty:
        text += (
            "\n\nEvery VFILC trial reached its last iteration within the retry cap "
            f"({int(reach.trials.sum())} trials)."
        )
    else:
        parts = []
        for _, r in short.iterrows():
            n_ref = int(r["stopped on a reference"])
            n_retry = int(r.trials - r["reached last iteration"]) - n_ref
            why = [f"{n_retry} ran out of retries"] if n_retry else []
            why += [f"{n_ref} stopped on a reference that was not positive"] if n_ref else []
            parts.append(
                f"{r.f_cmd:g} Hz {r.condition} {r.gain_set}: {r['reached last iteration']} of "
                f"{r.trials} ({', '.join(why)})"
            )
        text += "\n\nNot every trial reached its last iteration: " + "; ".join(parts) + "."
    # 3. failures by kind
    lines = [
        f"* {r.method} at {r.f_cmd:g} Hz, {r.condition}: {r.attempts - r.successes} of "
        f"{r.attempts} attempts failed ({r.failures})."
        for _, r in fails.iterrows()
        if r.failures != "none"
    ]
    text += ("\n\n**Failures:**\n\n" + "\n".join(lines)) if lines else "\n\nNo attempt failed."
    vf = table[table.method == "vfilc"]
    grasp = vf[vf.failure.astype(str).str.startswith("grasp")]
    if len(grasp):
        # compared within each command: pooling the commands would set the failures of one
        # beside the successes of another (issue 19); no cause is claimed
        parts = []
        for f_cmd, g in grasp.groupby("f_cmd"):
            ok = vf[(vf.f_cmd == f_cmd) & vf.success.astype(bool)]
            kinds = ", ".join(f"{k} {v}" for k, v in g.failure.astype(str).value_counts().items())
            there = f"{ok.f_ref.mean():.2f} Hz" if len(ok) else "none succeeded"
            parts.append(
                f"at {f_cmd:g} Hz, {len(g)} ({kinds}) at a mean reference of "
                f"{g.f_ref.mean():.2f} Hz, the successful attempts there at {there}"
            )
        text += "\n\nVFILC's grasp-related failures, by command: " + "; ".join(parts) + "."
    text += _trained_failures(task, vf)
    # 4. convergence against the measured slope
    lines = []
    for _, r in conv.iterrows():
        if not math.isfinite(r.slope):
            continue
        flips = r["sign flips"]
        # the trials the verdict rests on: those with a successful iteration
        k, n = int(r.get("window", 0) or 0), int(r.get("trials observed", r.trials))
        basis = (
            f" (over {n} trial{'' if n == 1 else 's'}, the first {k} iteration"
            f"{'' if k == 1 else 's'} against the last {k})"
            if k
            else ""
        )
        lines.append(
            f"* {r.f_cmd:g} Hz, {r.condition}, {r.gain_set}: slope "
            f"{_plus_minus(r.slope, r.slope_se)}, spectral radius {r.rho:.2f} "
            f"(predicted: {r.predicted}); "
            f"observed{basis}: {r.observed.replace('_', ' ')}"
            + (
                f", the error changed sign in {100 * flips:.0f} % of successive iterations"
                if math.isfinite(flips)
                else ""
            )
            + "."
        )
    if lines:
        text += (
            "\n\n**Convergence against the plant's measured slope** "
            "$s = \\mathrm{d}f^{res}/\\mathrm{d}f^{ref}$ (least squares over every "
            "successful attempt at the command; the ILC chapter's recursion converges where "
            "the spectral radius is below 1). The observed verdict is "
            "`vfilc.ilc.stability.classify_convergence`'s: the RMS error of the trials' first "
            "third of the iterations against their last third (at least one each), *diverging* "
            "where it grew by more than three times the noise of f_res at the command, "
            "*converged* where the late error is within it, else *oscillating* or *not "
            "settled* by the error's sign changes. With few trials and iterations it rests on "
            "little; the basis is given with each:\n\n" + "\n".join(lines)
        )
    return text


def _trained_failures(task: str, vf: pd.DataFrame) -> str:
    """Where VFILC failed at the trained command: per gain set, and how many of those
    attempts ran a reference below the slowest demonstration (the model's answer there is
    its own extrapolation, downwards).  Empty where nothing failed there."""
    spec = check_task(task)
    f_lo = min(spec.trial_freqs)
    at = vf[np.isclose(vf.f_cmd, f_lo)]
    bad = at[~at.success.astype(bool)]
    if bad.empty:
        return ""
    per = "; ".join(
        f"{g} {int((~a.success.astype(bool)).sum())} of {len(a)}"
        for g, a in at.groupby("gain_set", sort=False)
    )
    refs = bad.f_ref[np.isfinite(bad.f_ref.astype(float))]
    slowest = min(spec.demo_freqs)
    text = (
        f"\n\nVFILC's {len(bad)} failed attempts at the trained {f_lo:g} Hz, per gain set "
        f"(failed of attempted): {per}."
    )
    if len(refs):
        below = int((refs < slowest).sum())
        text += (
            f" Their references ran from {refs.min():.2f} to {refs.max():.2f} Hz; {below} of "
            f"the {len(refs)} that ran a reference lay below the slowest demonstration "
            f"({slowest:g} Hz)."
        )
    return text


#: Tasks whose paper reports no failure of any other kind than those it counts (wiping:
#: "No other types of failures were observed", Results/Wiping); :func:`departures` lists
#: ours of other kinds at the extrapolated command as a departure.
NO_OTHER_FAILURES: dict[str, str] = {"wiping": "speed_limit"}


def _plain(v: float, unit: str) -> str:
    if not math.isfinite(v):
        return "n/a"
    if unit == "count":
        return f"{v:.0f}"
    return f"{v:.0f} %" if unit == "%" else f"{v:.3g} {unit}"


def _points(ours: float, paper: float) -> str:
    d = ours - paper
    return f"{abs(d):.1f} points {'above' if d > 0 else 'below'}"


#: a rate or percentage departs from the paper's when more than this many points off it
RATE_POINTS: float = 10.0

#: any other number departs when off the paper's by more than this share of it ...
RELATIVE: float = 0.25

#: ... or of these, for a paper's value near zero (per unit; 1 for any other unit)
FLOOR: dict[str, float] = {"Hz": 0.02}


def departure_rule() -> str:
    """The rule :func:`departures` lists a row by, as the page states it."""
    floors = ", ".join(f"{v:g} {u}" for u, v in FLOOR.items())
    return (
        f"a rate or percentage (a success rate, an error reduction) more than "
        f"{RATE_POINTS:g} points from the paper's; a count of failures the paper gives "
        "before a number of successes, as the share of the attempts that failed so, by the "
        f"same {RATE_POINTS:g} points; any other number off by more than "
        f"{100 * RELATIVE:.0f} % of the paper's value, or of {floors} (1 in any other unit) "
        "where the paper's is smaller, and a value the paper gives as an upper bound only "
        "when ours lies above it by that much; and every row of ours that cannot be computed"
    )


def _interval(r) -> str:
    lo, hi = getattr(r, "ci_low", math.nan), getattr(r, "ci_high", math.nan)
    if not (math.isfinite(lo) and math.isfinite(hi)):
        return ""
    return f" [{lo:.0f}, {hi:.0f}]" if r.unit == "%" else f" [{lo:.3g}, {hi:.3g}]"


def _departure(r) -> str | None:
    """The line for one row of :func:`vfilc.book.paper.compare`, None where it does not
    depart (:func:`departure_rule`)."""
    p, o = float(r.paper), float(r.ours)
    pr, orr = float(getattr(r, "paper_rate", math.nan)), float(getattr(r, "ours_rate", math.nan))
    head = f"* {r.setting}, {r.metric}: paper {_plain(p, r.unit)}"  # fmt: skip
    if math.isfinite(pr) and math.isfinite(orr):  # a count before N successes, as rates
        if abs(orr - pr) <= RATE_POINTS:
            return None
        return (
            f"{head}, {pr:.0f} % of its attempts; ours {orr:.0f} % of our attempts, "
            f"{_points(orr, pr)} ({r.basis})."
        )
    if not math.isfinite(o):
        return f"{head}, ours n/a ({r.basis})."
    if r.unit == "%":
        if abs(o - p) <= RATE_POINTS:
            return None
        gap = f", {_points(o, p)}"
    else:
        tol = RELATIVE * max(abs(p), FLOOR.get(r.unit, 1.0))
        # the paper's "below p": ours departs only above it
        off = o - p if "(upper bound)" in str(r.metric) else abs(o - p)
        if off <= tol:
            return None
        gap = ""
    return f"{head}, ours {_plain(o, r.unit)}{_interval(r)}{gap} ({r.basis})."


def departures(task: str, cmp: pd.DataFrame, table: pd.DataFrame) -> str:
    """Where this run departs from the paper, and what in the run explains it, as Markdown.

    ``cmp`` is :func:`vfilc.book.paper.compare`'s table.  Which rows are listed is printed
    with the list (:func:`departure_rule`).  Rates and percentages are judged in points, by
    :data:`RATE_POINTS` = 10: a share of the paper's value would let a success rate of 90 %
    fall to 70 % (the failures tripled) unlisted while a reduction near zero departed at
    any noise.  Ten points lies well past chance for a rate over the attempts a task runs (a
    binomial standard error at 85 % is 2 points over 300 attempts and 5 points over 50; the
    bootstrap interval in the table beside it says how wide ours is), and one attempt in ten
    is a difference a reader of a robot experiment would not call the same result.  A
    count the paper gives "before N successes", which ours is not unless we
    ran N, is set beside ours as the rate of failed attempts on both sides, the paper's
    count over its count plus N.  Other numbers (Hz, g, counts) are judged by their share
    of the paper's value, :data:`RELATIVE`, with a floor (:data:`FLOOR`) for values near
    zero.  The explanations below the list are computed from ``table``: the fastest motion
    the plant made at the extrapolated command, the references the ILC asked for there,
    and the failures."""
    spec = check_task(task)
    rows = cmp[(cmp.task == spec.name) & np.isfinite(cmp.paper.astype(float))]
    out = [line for r in rows.itertuples() if (line := _departure(r)) is not None]
    rest = len(rows) - len(out)
    within = f"; the other {rest} {'lies' if rest == 1 else 'lie'} within these bounds"
    text = (
        f"**Where this run departs from the paper.** Listed: {departure_rule()}. "
        f"{len(out)} of the task's {len(rows)} rows are listed{within if rest else ''}"
    )
    f_hi = max(spec.trial_freqs)
    listed_other = False
    if spec.name in NO_OTHER_FAILURES:
        kind = NO_OTHER_FAILURES[spec.name]
        at = table[(table.method == "vfilc") & np.isclose(table.f_cmd, f_hi)]
        other = at[~at.success.astype(bool) & (at.failure.astype(str) != kind)]
        if len(other):
            out.append(
                f"* VFILC at {f_hi:g} Hz, failures other than {failure_term(kind)} ones, which the "
                f"comparison table has no row for: the paper observed none; ours "
                f"{len(other)} of {len(at)} attempts, {100 * len(other) / len(at):.0f} % "
                f"(by kind: {fmt_failures(other.failure, terms=True)})."
            )
            listed_other = True
            text += "; one more line, last, compares a count the paper gives only in words"
    text += ".\n\n" + ("\n".join(out) if out else "* nowhere.")
    vf = table[(table.method == "vfilc") & np.isclose(table.f_cmd, f_hi)]
    ok = vf[vf.success.astype(bool)]
    why = []
    if len(ok):
        # iteration 1 runs at the command with the trial's seed, whatever the gains: the gain
        # sets repeat the same runs, so each (condition, trial, attempt) counts once
        runs = ok[ok.iteration == 1].drop_duplicates(["condition", "trial", "attempt"])
        first = runs.f_res
        near = ok[(ok.f_ref >= f_hi) & (ok.f_ref <= 2.0 * f_hi)]
        top = near.loc[near.f_res.idxmax()] if len(near) else None
        why.append(
            f"At {f_hi:g} Hz plain VFIL (iteration 1) moved at {first.mean():.3f} Hz on average "
            f"({len(first)} distinct successful runs, {first.min():.3f} to {first.max():.3f} "
            + (
                "Hz; every gain set's first iteration is the same run)."
                if ok.gain_set.nunique() > 1
                else "Hz)."
            )
        )
        if top is not None and top.f_res < f_hi:
            why.append(
                f"No successful attempt with a reference at or above the command (up to twice "
                f"it; the {len(near)} such attempts had references from {near.f_ref.min():.3f} "
                f"to {near.f_ref.max():.3f} Hz) reached the command: the fastest moved at "
                f"{top.f_res:.3f} Hz (reference {top.f_ref:.3f} Hz)."
            )
            past = near[near.f_ref > top.f_ref]
            if len(past) >= 3 and past.f_res.median() < top.f_res - 0.05:
                why.append(
                    f"The {len(past)} successful attempts with a higher reference in that range "
                    f"moved at a median {past.f_res.median():.3f} Hz: past its fastest motion "
                    "the plant slows as the reference rises, so equation 1, whose summed error "
                    "only grows there, keeps raising the reference and the motion breaks up."
                )
        hi_ref = vf.f_ref[np.isfinite(vf.f_ref)]
        span = (f"{hi_ref.min():.3f}", f"{hi_ref.max():.3f}")
        said = top is not None and top.f_res < f_hi  # the line above gave near's range
        if not (said and span == (f"{near.f_ref.min():.3f}", f"{near.f_ref.max():.3f}")):
            why.append(
                f"The references the ILC asked for there ranged from {span[0]} to {span[1]} Hz."
            )
        wild = ok[ok.f_res > 2.0 * f_hi]
        if len(wild):
            n, before = len(wild), int((wild.iteration < wild.n_iterations).sum())
            was = "successful attempt was" if n == 1 else "successful attempts were"
            lowered = "so equation 1 set the next reference far below the command"
            if n > 1:
                after = f"{before} of them came before their trial's last iteration, {lowered}"
            elif before:
                after = f"it came before its trial's last iteration, {lowered}"
            else:
                after = "it was its trial's last iteration"
            from vfilc.core.config import WORKING_SHARE_MIN
            from vfilc.sim.tasks import WipingEnv

            pressed = (
                ", with the eraser pressing the surface in at least "
                f"{100 * WORKING_SHARE_MIN:.0f} % of a round trip"
                if spec.name == WipingEnv.task and WipingEnv.MOTION_WHILE_WORKING
                else ""
            )
            why.append(
                f"{n} {was} measured above {2 * f_hi:g} Hz (up to {wild.f_res.max():.2f} Hz, "
                "more than twice the fastest command): the task's criterion counted their "
                f"motion of the measuring joint as its periodic motion{pressed}, and "
                f"{'it is' if n == 1 else 'they are'} kept as measured; {after}."
            )
    if "spillage_g" in table.columns:
        per = table.groupby(["method", "condition", "f_cmd", "trial"]).spillage_g.sum()
        mean = per.groupby(level=[0, 1, 2]).mean()
        each = "; ".join(f"{m} {c} {f:g} Hz {v:.2f} g" for (m, c, f), v in mean.items())
        n_it = int(table.loc[table.method == "vfilc", "iteration"].max())
        why.append(
            f"Spilled per trial on average: {each}. The scene is reset between iterations, so "
            "a trial's spill is the sum of its attempts' own, over this run's "
            f"{n_it} iteration{'' if n_it == 1 else 's'}; the paper's trials ran 10 and "
            "recovered the powder only at a trial's end or once 20 g had left the mortar "
            "(a departure of ours: {doc}`../deviations`, *Spilled grains are put back*)."
        )
    nv_ok = table[(table.method == "non_vfil") & table.success.astype(bool)]
    if len(nv_ok):
        g = nv_ok.groupby("f_cmd").f_res
        each = "; ".join(
            f"label {f:g} Hz: {m:.3f} Hz ({n} attempt{'' if n == 1 else 's'})"
            for f, m, n in zip(g.mean().index, g.mean(), g.size(), strict=True)
        )
        why.append(
            f"The non-VFIL baseline, told the command as its label, moved at (mean of its "
            f"successful attempts) {each}."
        )
    nv = table[(table.method == "non_vfil") & np.isclose(table.f_cmd, f_hi)]
    if len(nv) and not nv.success.astype(bool).any():
        why.append(
            f"The non-VFIL baseline failed every one of its {len(nv)} attempts at {f_hi:g} Hz "
            f"({fmt_failures(nv.failure, terms=True)}): given a label it never saw, its motion "
            "never started, so no error against it can be computed there."
        )
    failed = vf[~vf.success.astype(bool)]
    if len(failed) and not listed_other:  # else the list above has counted them by kind
        kinds = fmt_failures(failed.failure, terms=True)
        why.append(
            f"VFILC's failed attempts at {f_hi:g} Hz: {kinds} (of {len(vf)}); "
            f"{failure_term(REFERENCE_FAILURE)} counts an iteration that was not run, and the "
            "success rates above include it as a failed attempt."
            if (failed.failure == REFERENCE_FAILURE).any()
            else f"VFILC's failed attempts at {f_hi:g} Hz: {kinds} (of {len(vf)})."
        )
    if why:
        text += "\n\n**What else the run shows there:** " + " ".join(why)
    return text
