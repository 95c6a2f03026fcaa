"""The paper's reported numbers, beside the same quantities computed from our runs.

``assets/paper/paper_results.csv`` holds every figure of the paper's Results and Discussion
(read from the paper's text, Masuya, Tsuji, Sakaino, VFILC: the paper's numbers, labelled as
such).  :func:`compare` computes each of them from our results tables with the definition the
paper's text implies, and says what ours rests on (``basis``): which iterations, how many of
the trials reached them, how many attempts.  Two rules keep the comparison honest:

- "iteration 10" means the protocol's last iteration (``n_iterations`` of the table: 10 in
  the ``full`` profile), and a reduction from iteration 1 to it is *paired*: computed over
  the trials that reached it, from their own first and last iterations;
- a row our runs cannot produce is *not applicable*, with the reason, not a number: a count
  "before 400 successes" when we did not reach the paper's number of successes, a knock-down
  outlier when no mortar was knocked down.

Each of our numbers carries a 95 % bootstrap interval over trials (:func:`bootstrap_tables`):
the trials of every setting (task, method, condition, command, gain set) are drawn with
replacement, each with all its attempts, and the number is computed again on the draw; a
reduction from iteration 1 stays paired, since a trial's first and last iterations are drawn
together.  The draws come from a fixed seed, so the interval is as reproducible as the number.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

__all__ = [
    "PAPER_CSV",
    "paper_results",
    "compare",
    "abs_error_by_iteration",
    "against_baseline",
    "bootstrap_tables",
    "results_table",
    "Ours",
    "N_BOOT",
]

#: bootstrap draws behind every interval (``compare(n_boot=...)``), and their seed
N_BOOT: int = 400
_BOOT_SEED: int = 20260

PAPER_CSV: Path = Path(__file__).resolve().parent / "assets" / "paper" / "paper_results.csv"
_TRIAL = ["condition", "f_cmd", "gain_set", "trial"]


def paper_results() -> pd.DataFrame:
    """The paper's numbers, one row per reported figure."""
    return pd.read_csv(PAPER_CSV)


@dataclass(frozen=True)
class Ours:
    """One of our numbers and what it rests on (NaN with the reason when not applicable)."""

    value: float
    basis: str


def _na(reason: str) -> Ours:
    return Ours(math.nan, f"not applicable: {reason}")


def _ok(df: pd.DataFrame) -> pd.DataFrame:
    return df[df["success"].astype(bool)]


def _sel(df: pd.DataFrame, method: str, f_cmd: float | None = None, gain: str | None = None):
    out = df[df["method"] == method]
    if f_cmd is not None:
        out = out[np.isclose(out["f_cmd"], f_cmd)]
    if gain is not None:
        out = out[out["gain_set"] == gain]
    return out


def abs_error_by_iteration(df: pd.DataFrame) -> pd.Series:
    """Mean over trials of ``|f_cmd - f_res|`` per iteration, successful attempts only."""
    ok = _ok(df)
    return (ok["f_cmd"] - ok["f_res"]).abs().groupby(ok["iteration"]).mean()


def _last(df: pd.DataFrame) -> int:
    """The protocol's last iteration: ``n_iterations`` where the table has it."""
    if "n_iterations" in df and len(df):
        return int(df["n_iterations"].max())
    return int(df["iteration"].max()) if len(df) else 0


def _n_trials(df: pd.DataFrame) -> int:
    return int(df.groupby(_TRIAL).ngroups) if len(df) else 0


def _trial_errors(df: pd.DataFrame, iteration: int) -> pd.Series:
    """|f_cmd - f_res| of each trial's successful attempt at ``iteration``."""
    ok = _ok(df)
    ok = ok[ok["iteration"] == iteration]
    return (ok["f_cmd"] - ok["f_res"]).abs().groupby([ok[c] for c in _TRIAL]).mean()


def _conditions(df: pd.DataFrame) -> str:
    conds = sorted(df["condition"].unique())
    return " and ".join(conds)


def _err_at(df: pd.DataFrame, which: str) -> Ours:
    if df.empty:
        return _na("no such trials")
    n, last = _n_trials(df), _last(df)
    if which in ("first", "last"):
        it = 1 if which == "first" else last
        e = _trial_errors(df, it)
        if e.empty:
            return _na(f"no trial succeeded at iteration {it}")
        return Ours(float(e.mean()), f"iteration {it}, {len(e)} of {n} trials ({_conditions(df)})")
    if which == "max":
        e = abs_error_by_iteration(df)
        return Ours(
            float(e.max()),
            f"largest of the per-iteration means, iterations 1-{int(e.index.max())}, "
            f"{n} trials ({_conditions(df)})",
        )
    if which == "after":  # iterations with feedback (2 onwards), pooled
        ok = _ok(df)
        ok = ok[ok["iteration"] >= 2]
        if ok.empty:
            return _na("no successful iteration after the first")
        return Ours(
            float((ok["f_cmd"] - ok["f_res"]).abs().mean()),
            f"iterations 2-{int(ok['iteration'].max())} pooled, {_n_trials(ok)} of {n} trials",
        )
    raise ValueError(which)


def _reduction(a: float, b: float) -> float:
    """Percent reduction from ``a`` to ``b``."""
    return 100.0 * (1.0 - b / a) if a and math.isfinite(a) and math.isfinite(b) else math.nan


def _paired_reduction(df: pd.DataFrame) -> Ours:
    """From iteration 1 to the last, over the trials that reached the last."""
    if df.empty:
        return _na("no such trials")
    n, last = _n_trials(df), _last(df)
    e1, eN = _trial_errors(df, 1), _trial_errors(df, last)
    both = e1.index.intersection(eN.index)
    if len(both) == 0:
        return _na(f"no trial succeeded at both iteration 1 and iteration {last}")
    value = _reduction(float(e1[both].mean()), float(eN[both].mean()))
    return Ours(value, f"iteration 1 to {last}, paired over the {len(both)} of {n} trials "
                       f"that reached it ({_conditions(df)})")  # fmt: skip


def against_baseline(vf: pd.DataFrame, nv: pd.DataFrame) -> Ours:
    """VFILC's mean error at the protocol's last iteration against non-VFIL's, as a reduction
    (%): ``vf`` VFILC's attempts, ``nv`` non-VFIL's, at one command."""
    if vf.empty or nv.empty:
        return _na("no such trials")
    last = _last(vf)
    eN, eb = _trial_errors(vf, last), _trial_errors(nv, 1)
    if eN.empty and eb.empty:
        return _na(f"no VFILC trial at iteration {last} and no successful non-VFIL attempt")
    if eN.empty:
        return _na(f"no VFILC trial at iteration {last}")
    if eb.empty:
        return _na(f"none of the {len(nv)} non-VFIL attempts succeeded")
    return Ours(
        _reduction(float(eb.mean()), float(eN.mean())),
        f"VFILC iteration {last} ({len(eN)} of {_n_trials(vf)} trials) against non-VFIL "
        f"({len(eb)} of {_n_trials(nv)} trials)",
    )


def _rate(df: pd.DataFrame) -> Ours:
    if df.empty:
        return _na("no such attempts")
    ok = int(df["success"].astype(bool).sum())
    return Ours(100.0 * ok / len(df), f"{ok} of {len(df)} attempts succeeded")


def _f_res_at(df: pd.DataFrame, which: str) -> Ours:
    if df.empty:
        return _na("no such trials")
    it = 1 if which == "first" else _last(df)
    ok = _ok(df)
    ok = ok[ok["iteration"] == it]
    if ok.empty:
        return _na(f"no trial succeeded at iteration {it}")
    return Ours(
        float(ok["f_res"].mean()),
        f"iteration {it}, {_n_trials(ok)} of {_n_trials(df)} trials ({_conditions(df)})",
    )


def _spill_per_trial(df: pd.DataFrame, successes_only: bool) -> Ours:
    d = _ok(df) if successes_only else df
    if d.empty or "spillage_g" not in d:
        return _na("no attempts with a spillage measure")
    per = d.groupby(["condition", "f_cmd", "trial"])["spillage_g"].sum()
    what = "successful iterations" if successes_only else "all attempts"
    return Ours(float(per.max()), f"largest sum over a trial's {what}, {len(per)} trials")


def _knockdown_spill(df: pd.DataFrame) -> Ours:
    knocked = df[df["failure"].astype(str).str.startswith("mortar_knocked_over")]
    if knocked.empty:
        return _na("no mortar was knocked down in our runs")
    v = _spill_per_trial(df, successes_only=False)
    return Ours(v.value, v.basis + f"; {len(knocked)} knock-down(s)")


def _failures_before(df: pd.DataFrame, paper_successes: int, kind: str | None = None) -> Ours:
    """Failed attempts (of ``kind``) over our successes, when those are the paper's count."""
    successes = int(df["success"].astype(bool).sum())
    if successes != paper_successes:
        return _na(f"we ran {successes} successful iterations here, not the paper's "
                   f"{paper_successes}")  # fmt: skip
    bad = df[~df["success"].astype(bool)]
    if kind is not None:
        bad = bad[bad["failure"].astype(str).str.startswith(kind)]
    return Ours(float(len(bad)), f"before our {successes} successful iterations")


def _failures(df: pd.DataFrame, kind: str | None = None) -> Ours:
    bad = df[~df["success"].astype(bool)]
    if kind is not None:
        bad = bad[bad["failure"].astype(str).str.startswith(kind)]
    return Ours(float(len(bad)), f"of {len(df)} attempts, {int(df['success'].sum())} successful")


def _grasp_failures(df: pd.DataFrame) -> Ours:
    """The paper's "did not grasp the test tube": ``grasp_failure`` only; a tube that was held
    and then slipped out (``grasp_lost``) is counted beside it, not in it."""
    bad = df[~df["success"].astype(bool)]
    n = int((bad["failure"] == "grasp_failure").sum())
    lost = int((bad["failure"] == "grasp_lost").sum())
    return Ours(
        float(n),
        f"grasp_failure of {len(df)} attempts, {int(df['success'].sum())} successful; besides, "
        f"{lost} tubes lost after the grasp (grasp_lost)",
    )


Rule = Callable[[Mapping[str, pd.DataFrame]], Ours]


def _w(fn: Callable[[pd.DataFrame], Ours], task: str) -> Rule:
    def rule(tables: Mapping[str, pd.DataFrame]) -> Ours:
        return fn(tables[task]) if task in tables else _na(f"no {task} results")

    return rule


def _v(d: pd.DataFrame, *a) -> pd.DataFrame:
    return _sel(d, "vfilc", *a)


def _n(d: pd.DataFrame, *a) -> pd.DataFrame:
    return _sel(d, "non_vfil", *a)


_RULES: dict[tuple[str, str, str], Rule] = {
    (
        "wiping",
        "0.6 Hz VFILC basic gains",
        "mean abs frequency error every iteration (upper bound)",
    ): _w(lambda d: _err_at(_v(d, 0.6, "basic"), "max"), "wiping"),  # noqa: E501
    ("wiping", "1.4 Hz VFILC basic gains", "mean abs frequency error iteration 1"): _w(
        lambda d: _err_at(_v(d, 1.4, "basic"), "first"), "wiping"
    ),  # noqa: E501
    ("wiping", "1.4 Hz VFILC basic gains", "mean abs frequency error iteration 10"): _w(
        lambda d: _err_at(_v(d, 1.4, "basic"), "last"), "wiping"
    ),  # noqa: E501
    ("wiping", "1.4 Hz VFILC basic gains", "error reduction iteration 1 to 10"): _w(
        lambda d: _paired_reduction(_v(d, 1.4, "basic")), "wiping"
    ),  # noqa: E501
    ("wiping", "1.4 Hz", "error reduction VFILC iteration 10 vs non-VFIL"): _w(
        lambda d: against_baseline(_v(d, 1.4, "basic"), _n(d, 1.4)), "wiping"
    ),  # noqa: E501
    ("wiping", "all VFILC", "success rate"): _w(lambda d: _rate(_v(d)), "wiping"),
    ("wiping", "1.4 Hz VFILC", "failed iterations (speed limit) before 400 successes"): _w(
        lambda d: _failures_before(_v(d, 1.4), 400, "speed_limit"), "wiping"
    ),  # noqa: E501
    ("wiping", "0.6 Hz VFILC", "failed iterations before 400 successes"): _w(
        lambda d: _failures_before(_v(d, 0.6), 400), "wiping"
    ),  # noqa: E501
    ("wiping", "non-VFIL", "failed iterations"): _w(lambda d: _failures(_n(d)), "wiping"),
    ("mixing", "0.5 Hz VFILC", "initial motion frequency (approx)"): _w(
        lambda d: _f_res_at(_v(d, 0.5), "first"), "mixing"
    ),  # noqa: E501
    ("mixing", "0.5 Hz VFILC", "mean abs frequency error before ILC"): _w(
        lambda d: _err_at(_v(d, 0.5), "first"), "mixing"
    ),  # noqa: E501
    ("mixing", "0.5 Hz VFILC", "mean abs frequency error after ILC"): _w(
        lambda d: _err_at(_v(d, 0.5), "after"), "mixing"
    ),  # noqa: E501
    ("mixing", "0.5 Hz VFILC", "error reduction through ILC"): _w(
        lambda d: _mixing_reduction(_v(d, 0.5)), "mixing"
    ),  # noqa: E501
    ("mixing", "1.0 Hz VFILC", "mean abs frequency error (upper bound)"): _w(
        lambda d: _err_at(_v(d, 1.0), "max"), "mixing"
    ),  # noqa: E501
    ("mixing", "1.0 Hz non-VFIL", "mean abs frequency error"): _w(
        lambda d: _err_at(_n(d, 1.0), "first"), "mixing"
    ),  # noqa: E501
    ("mixing", "salt and sugar non-VFIL", "max spillage per trial"): _w(
        lambda d: _spill_per_trial(_n(d)[lambda x: x.condition == "salt_sugar"], False), "mixing"
    ),  # noqa: E501
    (
        "mixing",
        "salt and sugar VFILC",
        "max cumulative spillage per trial (one knock-down outlier)",
    ): _w(lambda d: _knockdown_spill(_v(d)[lambda x: x.condition == "salt_sugar"]), "mixing"),  # noqa: E501
    ("mixing", "salt and sugar VFILC", "max spillage per trial excluding outlier"): _w(
        lambda d: _spill_per_trial(_v(d)[lambda x: x.condition == "salt_sugar"], True), "mixing"
    ),  # noqa: E501
    ("mixing", "VFILC", "success rate"): _w(lambda d: _rate(_v(d)), "mixing"),
    ("mixing", "non-VFIL", "success rate"): _w(lambda d: _rate(_n(d)), "mixing"),
    ("mixing", "VFILC", "failed iterations before 200 successes"): _w(
        lambda d: _failures_before(_v(d), 200), "mixing"
    ),  # noqa: E501
    ("mixing", "non-VFIL", "failed iterations before 10 successes"): _w(
        lambda d: _failures_before(_n(d), 10), "mixing"
    ),  # noqa: E501
    ("shaking", "2.0 Hz VFILC", "mean shaking frequency iteration 1"): _w(
        lambda d: _f_res_at(_v(d, 2.0), "first"), "shaking"
    ),  # noqa: E501
    ("shaking", "2.0 Hz VFILC", "mean shaking frequency iteration 10"): _w(
        lambda d: _f_res_at(_v(d, 2.0), "last"), "shaking"
    ),  # noqa: E501
    ("shaking", "2.0 Hz VFILC", "mean abs frequency error iteration 1"): _w(
        lambda d: _err_at(_v(d, 2.0), "first"), "shaking"
    ),  # noqa: E501
    ("shaking", "2.0 Hz VFILC", "mean abs frequency error iteration 10"): _w(
        lambda d: _err_at(_v(d, 2.0), "last"), "shaking"
    ),  # noqa: E501
    ("shaking", "2.0 Hz VFILC", "error reduction iteration 1 to 10"): _w(
        lambda d: _paired_reduction(_v(d, 2.0)), "shaking"
    ),  # noqa: E501
    ("shaking", "2.0 Hz", "error reduction VFILC vs non-VFIL"): _w(
        lambda d: against_baseline(_v(d, 2.0), _n(d, 2.0)), "shaking"
    ),  # noqa: E501
    ("shaking", "VFILC", "success rate"): _w(lambda d: _rate(_v(d)), "shaking"),
    ("shaking", "non-VFIL", "success rate"): _w(lambda d: _rate(_n(d)), "shaking"),
    ("shaking", "VFILC", "grasp failures"): _w(lambda d: _grasp_failures(_v(d)), "shaking"),
    ("shaking", "non-VFIL", "grasp failures"): _w(lambda d: _grasp_failures(_n(d)), "shaking"),
    ("all", "VFILC", "successful iterations in total"): lambda tables: _total(tables),
}


def _mixing_reduction(df: pd.DataFrame) -> Ours:
    """The paper's mixing figure: iteration 1 against iterations 2 onwards, pooled."""
    a, b = _err_at(df, "first"), _err_at(df, "after")
    if not (math.isfinite(a.value) and math.isfinite(b.value)):
        return _na("no successful iteration before or after the ILC's first correction")
    return Ours(_reduction(a.value, b.value), f"{a.basis} against {b.basis}")


def _total(tables: Mapping[str, pd.DataFrame]) -> Ours:
    if not tables:
        return _na("no results")
    n = sum(int(_v(t)["success"].sum()) for t in tables.values())
    return Ours(float(n), f"over the {len(tables)} tasks' VFILC trials we ran")


_SETTING = ["method", "condition", "f_cmd", "gain_set"]
#: the columns the rules read (a draw copies only these)
_USED = [*_SETTING, "trial", "iteration", "attempt", "n_iterations", "f_res", "success",
         "failure", "spillage_g"]  # fmt: skip


def bootstrap_tables(
    tables: Mapping[str, pd.DataFrame], n_boot: int, seed: int = _BOOT_SEED
) -> list[dict[str, pd.DataFrame]]:
    """``n_boot`` resamplings of ``tables`` over trials, drawn within each setting.

    A trial (its every attempt) is the unit: each setting's ``n`` trials are replaced by
    ``n`` drawn with replacement, renumbered ``0..n-1`` so that a trial drawn twice counts
    twice.  Deterministic for a given ``seed`` (numpy's PCG64: integers only).
    """
    rng = np.random.default_rng(seed)
    tables = {
        task: t[[c for c in _USED if c in t]].reset_index(drop=True) for task, t in tables.items()
    }
    # per task: per setting, per trial, the row positions of the trial's attempts
    groups: dict[str, list[list[np.ndarray]]] = {}
    for task, t in tables.items():
        settings = []
        for _, s in t.groupby(_SETTING, sort=True, dropna=False) if len(t) else []:
            trials = s.groupby("trial", sort=True).indices  # trial -> positions within s
            settings.append([np.asarray(s.index[ix]) for _, ix in sorted(trials.items())])
        groups[task] = settings
    out = []
    for _ in range(n_boot):
        draw = {}
        for task, t in tables.items():
            parts, labels = [], []
            for trials in groups[task]:
                pick = rng.integers(0, len(trials), size=len(trials))
                for new, k in enumerate(pick):
                    parts.append(trials[k])
                    labels.append(np.full(len(trials[k]), new))
            if not parts:
                draw[task] = t
                continue
            rows = np.concatenate(parts)
            d = t.iloc[rows].copy()
            d["trial"] = np.concatenate(labels)
            draw[task] = d.reset_index(drop=True)
        out.append(draw)
    return out


def _interval(values: list[float]) -> tuple[float, float]:
    v = np.asarray([x for x in values if math.isfinite(x)], dtype=float)
    if len(v) < max(20, len(values) // 2):  # mostly not computable on a draw: no interval
        return math.nan, math.nan
    lo, hi = np.percentile(v, [2.5, 97.5])
    return float(lo), float(hi)


def compare(tables: Mapping[str, pd.DataFrame], n_boot: int = N_BOOT) -> pd.DataFrame:
    """Every row of the paper's results with ``ours`` computed from ``tables`` (task ->
    table), its 95 % bootstrap interval over trials (``ci_low``, ``ci_high``; NaN where a
    draw cannot compute it, and ``n_boot=0`` skips them) and ``basis``: what ours rests on,
    or why it is not applicable."""
    paper = paper_results()
    draws = bootstrap_tables(tables, n_boot) if n_boot else []
    ours, basis, lows, highs = [], [], [], []
    for row in paper.itertuples():
        rule = _RULES.get((row.task, row.setting, row.metric))
        if rule is None:
            ours.append(math.nan)
            basis.append("no rule")
            lows.append(math.nan)
            highs.append(math.nan)
            continue
        o = rule(tables)
        ours.append(o.value)
        basis.append(o.basis)
        lo, hi = (
            _interval([rule(d).value for d in draws])
            if draws and math.isfinite(o.value)
            else (math.nan, math.nan)
        )
        lows.append(lo)
        highs.append(hi)
    out = paper.rename(columns={"value": "paper"}).copy()
    out.insert(out.columns.get_loc("paper") + 1, "ours", ours)
    out["ci_low"] = lows
    out["ci_high"] = highs
    out["basis"] = basis
    return out


def _fmt(v: float, unit: str) -> str:
    if not math.isfinite(v):
        return "n/a"
    return f"{v:.0f} %" if unit == "%" else f"{v:.3g} {unit}"


def _with_interval(v: float, lo: float, hi: float, unit: str) -> str:
    if not math.isfinite(v):
        return "n/a"
    if not (math.isfinite(lo) and math.isfinite(hi)):
        return _fmt(v, unit)
    if unit == "%":
        return f"{v:.0f} % [{lo:.0f}, {hi:.0f}]"
    return f"{v:.3g} [{lo:.3g}, {hi:.3g}] {unit}"


def results_table(head: pd.DataFrame) -> str:
    """Rows of :func:`compare` as the Markdown headline table: the paper's number, ours
    with its 95 % interval in brackets, and what ours rests on (the summary chapter's and
    the README's table, so that the two cannot drift apart)."""
    rows = [
        "| task | setting | quantity | paper | ours [95 % interval] | ours rests on |",
        "|---|---|---|---|---|---|",
    ]
    for r in head.itertuples():
        lo = getattr(r, "ci_low", math.nan)
        hi = getattr(r, "ci_high", math.nan)
        rows.append(
            f"| {r.task} | {r.setting} | {r.metric} | {_fmt(r.paper, r.unit)} | "
            f"{_with_interval(r.ours, lo, hi, r.unit)} | {r.basis} |"
        )
    return "\n".join(rows) + "\n"
