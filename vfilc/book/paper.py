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
  outlier when no mortar was knocked down.  Such a count still has a rate on both sides
  (``paper_rate``, ``ours_rate``): the paper's failures as a percentage of its attempts
  (failures plus the successes they came before), ours of our attempts, and its ``basis``
  gives our failures by kind.

Each of our numbers carries a 95 % bootstrap interval over trials (:func:`bootstrap_tables`):
the trials of every setting (task, method, condition, command, gain set) are drawn with
replacement, each with all its attempts, and the number is computed again on the draw; a
reduction from iteration 1 stays paired, since a trial's first and last iterations are drawn
together.  The draws come from a fixed seed, so the interval is as reproducible as the number.
Two exceptions: a success rate of 0 or 100 %, which no draw can vary, carries the exact
binomial interval over its attempts (Clopper-Pearson; :func:`vfilc.runs.measures.rate`), and
the count of successful iterations in total, which the design fixes more than the run, none,
nor a count that every draw gives alike (no failure of a kind in any trial).
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Callable, Mapping
from pathlib import Path

import numpy as np
import pandas as pd

from vfilc.runs.measures import (
    Ours,
    against_baseline,
    err_at,
    f_res_at,
    failures,
    failures_before,
    grasp_failures,
    knockdown_spill,
    na,
    paired_reduction,
    rate,
    reduction,
    sel,
    spill_per_trial,
)

__all__ = [
    "N_BOOT",
    "PAPER_CSV",
    "paper_results",
    "bootstrap_tables",
    "compare",
    "fmt_number",
    "fmt_with_interval",
    "results_table",
]


#: bootstrap draws behind every interval (``compare(n_boot=...)``), and their seed
N_BOOT: int = 400


_BOOT_SEED: int = 20260


PAPER_CSV: Path = Path(__file__).resolve().parents[1] / "assets" / "paper" / "paper_results.csv"


def paper_results() -> pd.DataFrame:
    """The paper's numbers, one row per reported figure."""
    return pd.read_csv(PAPER_CSV)


Rule = Callable[[Mapping[str, pd.DataFrame]], Ours]


def _w(fn: Callable[[pd.DataFrame], Ours], task: str) -> Rule:
    def rule(tables: Mapping[str, pd.DataFrame]) -> Ours:
        return fn(tables[task]) if task in tables else na(f"no {task} results")

    return rule


def _v(d: pd.DataFrame, *a) -> pd.DataFrame:
    return sel(d, "vfilc", *a)


def _n(d: pd.DataFrame, *a) -> pd.DataFrame:
    return sel(d, "non_vfil", *a)


_RULES: dict[tuple[str, str, str], Rule] = {
    (
        "wiping",
        "0.6 Hz VFILC basic gains",
        "mean abs frequency error every iteration (upper bound)",
    ): _w(lambda d: err_at(_v(d, 0.6, "basic"), "max"), "wiping"),  # noqa: E501
    ("wiping", "1.4 Hz VFILC basic gains", "mean abs frequency error iteration 1"): _w(
        lambda d: err_at(_v(d, 1.4, "basic"), "first"), "wiping"
    ),  # noqa: E501
    ("wiping", "1.4 Hz VFILC basic gains", "mean abs frequency error iteration 10"): _w(
        lambda d: err_at(_v(d, 1.4, "basic"), "last"), "wiping"
    ),  # noqa: E501
    ("wiping", "1.4 Hz VFILC basic gains", "error reduction iteration 1 to 10"): _w(
        lambda d: paired_reduction(_v(d, 1.4, "basic")), "wiping"
    ),  # noqa: E501
    ("wiping", "1.4 Hz", "error reduction VFILC iteration 10 vs non-VFIL"): _w(
        lambda d: against_baseline(_v(d, 1.4, "basic"), _n(d, 1.4)), "wiping"
    ),  # noqa: E501
    ("wiping", "all VFILC", "success rate"): _w(lambda d: rate(_v(d)), "wiping"),
    ("wiping", "1.4 Hz VFILC", "failed iterations (speed limit) before 400 successes"): _w(
        lambda d: failures_before(_v(d, 1.4), 400, "speed_limit"), "wiping"
    ),  # noqa: E501
    ("wiping", "0.6 Hz VFILC", "failed iterations before 400 successes"): _w(
        lambda d: failures_before(_v(d, 0.6), 400), "wiping"
    ),  # noqa: E501
    ("wiping", "non-VFIL", "failed iterations"): _w(lambda d: failures(_n(d)), "wiping"),
    ("mixing", "0.5 Hz VFILC", "initial motion frequency (approx)"): _w(
        lambda d: f_res_at(_v(d, 0.5), "first"), "mixing"
    ),  # noqa: E501
    ("mixing", "0.5 Hz VFILC", "mean abs frequency error before ILC"): _w(
        lambda d: err_at(_v(d, 0.5), "first"), "mixing"
    ),  # noqa: E501
    ("mixing", "0.5 Hz VFILC", "mean abs frequency error after ILC"): _w(
        lambda d: err_at(_v(d, 0.5), "after"), "mixing"
    ),  # noqa: E501
    ("mixing", "0.5 Hz VFILC", "error reduction through ILC"): _w(
        lambda d: _mixing_reduction(_v(d, 0.5)), "mixing"
    ),  # noqa: E501
    ("mixing", "1.0 Hz VFILC", "mean abs frequency error (upper bound)"): _w(
        lambda d: err_at(_v(d, 1.0), "max"), "mixing"
    ),  # noqa: E501
    ("mixing", "1.0 Hz non-VFIL", "mean abs frequency error"): _w(
        lambda d: err_at(_n(d, 1.0), "first"), "mixing"
    ),  # noqa: E501
    ("mixing", "salt and sugar non-VFIL", "max spillage per trial"): _w(
        lambda d: spill_per_trial(_n(d)[lambda x: x.condition == "salt_sugar"], False), "mixing"
    ),  # noqa: E501
    (
        "mixing",
        "salt and sugar VFILC",
        "max cumulative spillage per trial (one knock-down outlier)",
    ): _w(lambda d: knockdown_spill(_v(d)[lambda x: x.condition == "salt_sugar"]), "mixing"),  # noqa: E501
    ("mixing", "salt and sugar VFILC", "max spillage per trial excluding outlier"): _w(
        lambda d: spill_per_trial(_v(d)[lambda x: x.condition == "salt_sugar"], True), "mixing"
    ),  # noqa: E501
    ("mixing", "VFILC", "success rate"): _w(lambda d: rate(_v(d)), "mixing"),
    ("mixing", "non-VFIL", "success rate"): _w(lambda d: rate(_n(d)), "mixing"),
    ("mixing", "VFILC", "failed iterations before 200 successes"): _w(
        lambda d: failures_before(_v(d), 200), "mixing"
    ),  # noqa: E501
    ("mixing", "non-VFIL", "failed iterations before 10 successes"): _w(
        lambda d: failures_before(_n(d), 10), "mixing"
    ),  # noqa: E501
    ("shaking", "2.0 Hz VFILC", "mean shaking frequency iteration 1"): _w(
        lambda d: f_res_at(_v(d, 2.0), "first"), "shaking"
    ),  # noqa: E501
    ("shaking", "2.0 Hz VFILC", "mean shaking frequency iteration 10"): _w(
        lambda d: f_res_at(_v(d, 2.0), "last"), "shaking"
    ),  # noqa: E501
    ("shaking", "2.0 Hz VFILC", "mean abs frequency error iteration 1"): _w(
        lambda d: err_at(_v(d, 2.0), "first"), "shaking"
    ),  # noqa: E501
    ("shaking", "2.0 Hz VFILC", "mean abs frequency error iteration 10"): _w(
        lambda d: err_at(_v(d, 2.0), "last"), "shaking"
    ),  # noqa: E501
    ("shaking", "2.0 Hz VFILC", "error reduction iteration 1 to 10"): _w(
        lambda d: paired_reduction(_v(d, 2.0)), "shaking"
    ),  # noqa: E501
    ("shaking", "2.0 Hz", "error reduction VFILC vs non-VFIL"): _w(
        lambda d: against_baseline(_v(d, 2.0), _n(d, 2.0)), "shaking"
    ),  # noqa: E501
    ("shaking", "VFILC", "success rate"): _w(lambda d: rate(_v(d)), "shaking"),
    ("shaking", "non-VFIL", "success rate"): _w(lambda d: rate(_n(d)), "shaking"),
    ("shaking", "VFILC", "grasp failures"): _w(lambda d: grasp_failures(_v(d)), "shaking"),
    ("shaking", "non-VFIL", "grasp failures"): _w(lambda d: grasp_failures(_n(d)), "shaking"),
    ("all", "VFILC", "successful iterations in total"): lambda tables: _total(tables),
}


def _mixing_reduction(df: pd.DataFrame) -> Ours:
    """The paper's mixing figure: iteration 1 against iterations 2 onwards, pooled."""
    a, b = err_at(df, "first"), err_at(df, "after")
    if not (math.isfinite(a.value) and math.isfinite(b.value)):
        return na("no successful iteration before or after the ILC's first correction")
    return Ours(reduction(a.value, b.value), f"{a.basis} against {b.basis}")


def _total(tables: Mapping[str, pd.DataFrame]) -> Ours:
    if not tables:
        return na("no results")
    n = sum(int(_v(t)["success"].sum()) for t in tables.values())
    # how many iterations succeed is mostly the design's (trials x iterations): no interval
    return Ours(float(n), f"over the {len(tables)} tasks' VFILC trials we ran", resample=False)


_SETTING = ["method", "condition", "f_cmd", "gain_set"]


#: the columns the rules read (a draw copies only these)
_USED = [*_SETTING, "trial", "iteration", "attempt", "n_iterations", "f_res", "success",
         "failure", "spillage_g"]  # fmt: skip


def _setting_rng(seed: int, task: str, setting: tuple) -> np.random.Generator:
    """The generator of one setting's draws: seeded by ``seed``, the task and the setting's
    values, so a setting draws the same trials whichever other tasks or settings are in the
    tables (the summary's row and the task chapter's give the same interval)."""
    parts = [task]
    for v in setting:
        if isinstance(v, (float, np.floating)):
            parts.append("nan" if math.isnan(v) else repr(float(v)))
        else:
            parts.append(str(v))
    text = "|".join(parts)
    words = np.frombuffer(hashlib.sha256(text.encode()).digest(), dtype="<u4")
    return np.random.default_rng([seed, *(int(w) for w in words)])


def bootstrap_tables(
    tables: Mapping[str, pd.DataFrame], n_boot: int, seed: int = _BOOT_SEED
) -> list[dict[str, pd.DataFrame]]:
    """``n_boot`` resamplings of ``tables`` over trials, drawn within each setting.

    A trial (its every attempt) is the unit: each setting's ``n`` trials are replaced by
    ``n`` drawn with replacement, renumbered ``0..n-1`` so that a trial drawn twice counts
    twice.  Each setting has its own generator (:func:`_setting_rng`: ``seed``, task and
    setting), so its draws do not depend on what else is in ``tables``.  Deterministic for a
    given ``seed`` (numpy's PCG64: integers only).
    """
    tables = {
        task: t[[c for c in _USED if c in t]].reset_index(drop=True) for task, t in tables.items()
    }
    # per task: per setting, per trial, the row positions of the trial's attempts, and the
    # setting's n_boot draws of trial indices
    groups: dict[str, list[tuple[list[np.ndarray], np.ndarray]]] = {}
    for task, t in tables.items():
        settings = []
        for key, s in t.groupby(_SETTING, sort=True, dropna=False) if len(t) else []:
            trials = s.groupby("trial", sort=True).indices  # trial -> positions within s
            rows = [np.asarray(s.index[ix]) for _, ix in sorted(trials.items())]
            picks = _setting_rng(seed, task, key).integers(0, len(rows), size=(n_boot, len(rows)))
            settings.append((rows, picks))
        groups[task] = settings
    out = []
    for b in range(n_boot):
        draw = {}
        for task, t in tables.items():
            parts, labels = [], []
            for trials, picks in groups[task]:
                for new, k in enumerate(picks[b]):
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
    or why it is not applicable; for a count of failures "before N successes", ``paper_rate``
    and ``ours_rate``, each the failures as a percentage of the attempts (NaN elsewhere)."""
    paper = paper_results()
    draws = bootstrap_tables(tables, n_boot) if n_boot else []
    ours, basis, lows, highs, paper_rate, ours_rate = [], [], [], [], [], []
    for row in paper.itertuples():
        rule = _RULES.get((row.task, row.setting, row.metric))
        if rule is None:
            ours.append(math.nan)
            basis.append("no rule")
            lows.append(math.nan)
            highs.append(math.nan)
            paper_rate.append(math.nan)
            ours_rate.append(math.nan)
            continue
        o = rule(tables)
        ours.append(o.value)
        basis.append(o.basis)
        # a count "before N successes": the paper's as a rate of its N + count attempts
        p = float(row.value)
        paper_rate.append(100.0 * p / (p + o.before) if o.before and p >= 0 else math.nan)
        ours_rate.append(o.rate if o.before else math.nan)
        if o.interval is not None and draws:
            lo, hi = o.interval
        elif draws and o.resample and math.isfinite(o.value):
            lo, hi = _interval([rule(d).value for d in draws])
            if row.unit == "count" and lo == hi:  # every draw the same count: no interval
                lo, hi = math.nan, math.nan
        else:
            lo, hi = math.nan, math.nan
        lows.append(lo)
        highs.append(hi)
    out = paper.rename(columns={"value": "paper"}).copy()
    out.insert(out.columns.get_loc("paper") + 1, "ours", ours)
    out["ci_low"] = lows
    out["ci_high"] = highs
    out["basis"] = basis
    out["paper_rate"] = paper_rate
    out["ours_rate"] = ours_rate
    return out


def fmt_number(v: float, unit: str) -> str:
    """One number of :func:`compare` as the tables print it: a percentage and a count
    whole ("81 %", "1200"), anything else to three significant digits with its unit, "n/a"
    where it is missing."""
    if not math.isfinite(v):
        return "n/a"
    if unit == "count":
        return f"{v:.0f}"
    return f"{v:.0f} %" if unit == "%" else f"{v:.3g} {unit}"


def fmt_with_interval(v: float, lo: float, hi: float, unit: str) -> str:
    """:func:`fmt_number` with the 95 % interval in brackets, where there is one."""
    if not math.isfinite(v):
        return "n/a"
    if not (math.isfinite(lo) and math.isfinite(hi)):
        return fmt_number(v, unit)
    if unit == "%":
        return f"{v:.0f} % [{lo:.0f}, {hi:.0f}]"
    if unit == "count":
        return f"{v:.0f} [{lo:.0f}, {hi:.0f}]"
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
            f"| {r.task} | {r.setting} | {r.metric} | {fmt_number(r.paper, r.unit)} | "
            f"{fmt_with_interval(r.ours, lo, hi, r.unit)} | {r.basis} |"
        )
    return "\n".join(rows) + "\n"
