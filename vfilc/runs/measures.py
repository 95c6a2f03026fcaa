"""The quantities a run is judged by, from its attempts table: errors per iteration, paired
reductions, VFILC against non-VFIL, success rates, failures by kind, spill.

Each returns an :class:`Ours`: the number and what it rests on (which iterations, how many
of the trials reached them, how many attempts), or *not applicable* with the reason.  The
baseline's choice (:mod:`vfilc.runs.baseline`) and the comparison with the paper
(:mod:`vfilc.book.paper`) both use them, so both judge a run by one definition.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd

__all__ = [
    "Ours",
    "na",
    "successes",
    "sel",
    "abs_error_by_iteration",
    "last_iteration",
    "n_trials",
    "trial_errors",
    "conditions",
    "err_at",
    "reduction",
    "paired_reduction",
    "against_baseline",
    "rate",
    "f_res_at",
    "spill_per_trial",
    "knockdown_spill",
    "failure_counts",
    "failures_before",
    "failures",
    "grasp_failures",
    "TRIAL",
]


TRIAL = ["condition", "f_cmd", "gain_set", "trial"]


@dataclass(frozen=True)
class Ours:
    """One of our numbers and what it rests on (NaN with the reason when not applicable).

    A count of failures "before N successes" also carries ``rate``, the percentage of our
    attempts that failed so, and ``before`` = N, so that the paper's count can be set beside
    it as a rate of the paper's attempts (count / (count + N)) even where ours cannot be a
    count before the same N successes."""

    value: float
    basis: str
    rate: float = math.nan
    before: int = 0
    #: the 95 % interval where resampling trials cannot give one (a rate of 0 or 100 %: every
    #: draw is the same); ``None``: the bootstrap's
    interval: tuple[float, float] | None = None
    #: False for a number the design fixes more than the run (a count of iterations): no
    #: interval at all
    resample: bool = True


def na(reason: str) -> Ours:
    return Ours(math.nan, f"not applicable: {reason}")


def successes(df: pd.DataFrame) -> pd.DataFrame:
    return df[df["success"].astype(bool)]


def sel(df: pd.DataFrame, method: str, f_cmd: float | None = None, gain: str | None = None):
    out = df[df["method"] == method]
    if f_cmd is not None:
        out = out[np.isclose(out["f_cmd"], f_cmd)]
    if gain is not None:
        out = out[out["gain_set"] == gain]
    return out


def abs_error_by_iteration(df: pd.DataFrame) -> pd.Series:
    """Mean over trials of ``|f_cmd - f_res|`` per iteration, successful attempts only."""
    ok = successes(df)
    return (ok["f_cmd"] - ok["f_res"]).abs().groupby(ok["iteration"]).mean()


def last_iteration(df: pd.DataFrame) -> int:
    """The protocol's last iteration: ``n_iterations`` where the table has it."""
    if "n_iterations" in df and len(df):
        return int(df["n_iterations"].max())
    return int(df["iteration"].max()) if len(df) else 0


def n_trials(df: pd.DataFrame) -> int:
    return int(df.groupby(TRIAL).ngroups) if len(df) else 0


def trial_errors(df: pd.DataFrame, iteration: int) -> pd.Series:
    """|f_cmd - f_res| of each trial's successful attempt at ``iteration``."""
    ok = successes(df)
    ok = ok[ok["iteration"] == iteration]
    return (ok["f_cmd"] - ok["f_res"]).abs().groupby([ok[c] for c in TRIAL]).mean()


def conditions(df: pd.DataFrame) -> str:
    conds = sorted(df["condition"].unique())
    return " and ".join(conds)


def err_at(df: pd.DataFrame, which: str) -> Ours:
    if df.empty:
        return na("no such trials")
    n, last = n_trials(df), last_iteration(df)
    if which in ("first", "last"):
        it = 1 if which == "first" else last
        e = trial_errors(df, it)
        if e.empty:
            return na(f"no trial succeeded at iteration {it}")
        return Ours(float(e.mean()), f"iteration {it}, {len(e)} of {n} trials ({conditions(df)})")
    if which == "max":
        e = abs_error_by_iteration(df)
        return Ours(
            float(e.max()),
            f"largest of the per-iteration means, iterations 1-{int(e.index.max())}, "
            f"{n} trials ({conditions(df)})",
        )
    if which == "after":  # iterations with feedback (2 onwards), pooled
        ok = successes(df)
        ok = ok[ok["iteration"] >= 2]
        if ok.empty:
            return na("no successful iteration after the first")
        return Ours(
            float((ok["f_cmd"] - ok["f_res"]).abs().mean()),
            f"iterations 2-{int(ok['iteration'].max())} pooled, {n_trials(ok)} of {n} trials",
        )
    raise ValueError(which)


def reduction(a: float, b: float) -> float:
    """Percent reduction from ``a`` to ``b``."""
    return 100.0 * (1.0 - b / a) if a and math.isfinite(a) and math.isfinite(b) else math.nan


def paired_reduction(df: pd.DataFrame) -> Ours:
    """From iteration 1 to the last, over the trials that reached the last."""
    if df.empty:
        return na("no such trials")
    n, last = n_trials(df), last_iteration(df)
    e1, eN = trial_errors(df, 1), trial_errors(df, last)
    both = e1.index.intersection(eN.index)
    if len(both) == 0:
        return na(f"no trial succeeded at both iteration 1 and iteration {last}")
    value = reduction(float(e1[both].mean()), float(eN[both].mean()))
    basis = (f"iteration 1 to {last}, paired over the {len(both)} of {n} trials that reached "
             f"it ({conditions(df)})")  # fmt: skip
    if len(both) < max(len(e1), len(eN)):  # trials left out: the all-trial figure beside it
        unpaired = reduction(float(e1.mean()), float(eN.mean()))
        basis += (
            f"; over all trials that succeeded at each (iteration 1: {len(e1)}, iteration "
            f"{last}: {len(eN)}) {unpaired:.0f} %"
        )
    return Ours(value, basis)


def against_baseline(vf: pd.DataFrame, nv: pd.DataFrame) -> Ours:
    """VFILC's mean error at the protocol's last iteration against non-VFIL's, as a reduction
    (%): ``vf`` VFILC's attempts, ``nv`` non-VFIL's, at one command."""
    if vf.empty or nv.empty:
        return na("no such trials")
    last = last_iteration(vf)
    eN, eb = trial_errors(vf, last), trial_errors(nv, 1)
    if eN.empty and eb.empty:
        return na(f"no VFILC trial at iteration {last} and no successful non-VFIL attempt")
    if eN.empty:
        return na(f"no VFILC trial at iteration {last}")
    if eb.empty:
        return na(f"none of the {len(nv)} non-VFIL attempts succeeded")
    return Ours(
        reduction(float(eb.mean()), float(eN.mean())),
        f"VFILC iteration {last} ({len(eN)} of {n_trials(vf)} trials) against non-VFIL "
        f"({len(eb)} of {n_trials(nv)} trials)",
    )


def rate(df: pd.DataFrame) -> Ours:
    """The success rate (%) of ``df``'s attempts.  Where all succeeded or all failed, every
    resampled draw of trials gives the same rate, so the interval is the exact binomial one
    over the attempts (Clopper-Pearson, 95 %), and the basis says so."""
    if df.empty:
        return na("no such attempts")
    n, ok = len(df), int(df["success"].astype(bool).sum())
    basis = f"{ok} of {n} attempts succeeded"
    if ok not in (0, n):
        return Ours(100.0 * ok / n, basis)
    edge = 100.0 * 0.025 ** (1.0 / n)  # the exact bound where none (or all) of n failed
    interval = (edge, 100.0) if ok == n else (0.0, 100.0 - edge)
    return Ours(100.0 * ok / n, basis + "; interval: Clopper-Pearson over the attempts",
                interval=interval)  # fmt: skip


def f_res_at(df: pd.DataFrame, which: str) -> Ours:
    if df.empty:
        return na("no such trials")
    it = 1 if which == "first" else last_iteration(df)
    ok = successes(df)
    ok = ok[ok["iteration"] == it]
    if ok.empty:
        return na(f"no trial succeeded at iteration {it}")
    return Ours(
        float(ok["f_res"].mean()),
        f"iteration {it}, {n_trials(ok)} of {n_trials(df)} trials ({conditions(df)})",
    )


def spill_per_trial(df: pd.DataFrame, successes_only: bool) -> Ours:
    d = successes(df) if successes_only else df
    if d.empty or "spillage_g" not in d:
        return na("no attempts with a spillage measure")
    per = d.groupby(["condition", "f_cmd", "trial"])["spillage_g"].sum()
    what = "successful iterations" if successes_only else "attempts"
    return Ours(float(per.max()), f"largest sum over all of a trial's {what}, {len(per)} trials")


def knockdown_spill(df: pd.DataFrame) -> Ours:
    knocked = df[df["failure"].astype(str).str.startswith("mortar_knocked_over")]
    if knocked.empty:
        return na("no mortar was knocked down in our runs")
    v = spill_per_trial(df, successes_only=False)
    return Ours(v.value, v.basis + f"; {len(knocked)} knock-down(s)")


def _by_kind(failed: pd.Series) -> str:
    """``"grasp_lost 17, speed_limit 1"`` (most frequent first), ``"none"`` when empty."""
    return ", ".join(f"{k} {n}" for k, n in failed.astype(str).value_counts().items()) or "none"


def failure_counts(df: pd.DataFrame, kind: str | None = None) -> tuple[int, int, int, str]:
    """``(attempts, failed of kind, failed otherwise, those others by kind)`` in ``df``; with
    ``kind`` None every failure is of the kind and the last names them all by kind."""
    bad = df[~df["success"].astype(bool)]["failure"].astype(str)
    hit = bad.str.startswith(kind) if kind is not None else pd.Series(True, index=bad.index)
    return len(df), int(hit.sum()), int((~hit).sum()), _by_kind(bad[~hit] if kind else bad)


def _pct(n: int, of: int) -> str:
    return f"{100.0 * n / of:.0f} %" if of else "n/a"


def failures_before(df: pd.DataFrame, paper_successes: int, kind: str | None = None) -> Ours:
    """Failed attempts (of ``kind``) over our successes, when those are the paper's count.

    Where we ran another number of successful iterations the count is not applicable, but
    what it would count is still given: our failures of ``kind`` and of every other kind,
    each a count and a percentage of the attempts (``rate``, beside which
    :func:`vfilc.book.paper.compare` sets the paper's count as a rate of its attempts)."""
    successes = int(df["success"].astype(bool).sum())
    attempts, hit, other, kinds = failure_counts(df, kind)
    rate = 100.0 * hit / attempts if attempts else math.nan
    if kind is not None:
        kinds = f" ({kinds})" if other else ""
        counted = (
            f"{hit} {kind} and {other} other failures{kinds} in {attempts} attempts "
            f"({_pct(hit, attempts)} and {_pct(other, attempts)})"
        )
    else:
        kinds = f" ({kinds})" if hit else ""
        counted = f"{hit} failures{kinds} in {attempts} attempts ({_pct(hit, attempts)})"
    if successes != paper_successes:
        return Ours(
            math.nan,
            f"not applicable as a count: we ran {successes} successful iterations here, not the "
            f"paper's {paper_successes}; ours: {counted}",
            rate=rate,
            before=paper_successes,
        )
    return Ours(float(hit), f"before our {successes} successful iterations: {counted}",
                rate=rate, before=paper_successes)  # fmt: skip


def failures(df: pd.DataFrame, kind: str | None = None) -> Ours:
    bad = df[~df["success"].astype(bool)]
    if kind is not None:
        bad = bad[bad["failure"].astype(str).str.startswith(kind)]
    return Ours(float(len(bad)), f"of {len(df)} attempts, {int(df['success'].sum())} successful "
                                 f"(failed: {_by_kind(bad['failure'])})")  # fmt: skip


def grasp_failures(df: pd.DataFrame) -> Ours:
    """The paper's "did not grasp the test tube": ``grasp_failure`` only; a tube that was held
    and then slipped out (``grasp_lost``) is counted beside it, not in it."""
    bad = df[~df["success"].astype(bool)]
    n = int((bad["failure"] == "grasp_failure").sum())
    lost = int((bad["failure"] == "grasp_lost").sum())
    return Ours(
        float(n),
        f"grasp_failure of {len(df)} attempts, {int(df['success'].sum())} successful; besides, "
        f"{lost} {'tube' if lost == 1 else 'tubes'} lost after the grasp (grasp_lost)",
    )
