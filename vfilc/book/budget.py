"""What the learning chapter computes from its training-budget study
(:mod:`vfilc.runs.budget`): the curve points, whether each curve rises, and the page's text.

The question is the paper's: how far up does a model trained on slow demonstrations follow
its command?  So a curve is judged from the task's slowest demonstrated frequency upwards.
It *rises* when plain VFIL's real frequency grows with every command from there up to the
first command whose attempt failed (any kind: speed limit, grasp, no round trip, ...), over
at least two such commands; what happens past that failure is drawn but not judged.  The
failures below the slowest demonstration (VFIL's weak side, which the paper names) are
listed on their own, never left out.

The study measures more than one training of each model (``config.BUDGET_TRAININGS``): every
table here carries a ``training_seed``, the first seed being the profile's own model, the one
every later chapter runs.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping

import pandas as pd

from vfilc.book.report import failure_term
from vfilc.core.config import BUDGET_TRAININGS, ConfigError, check_task

__all__ = [
    "budget_points",
    "budget_rises",
    "budget_caption",
    "loss_title",
    "budget_lines",
    "trainings_caption",
    "trainings_lines",
]

_POINT_COLUMNS = ["task", "condition", "training_seed", "epochs", "f_cmd", "f_res", "failure"]


def budget_points(curves: Mapping[str, pd.DataFrame]) -> pd.DataFrame:
    """One row per task, condition, training, budget and command: ``f_res`` of its one
    attempt, or
    NaN and its ``failure`` ("" where it succeeded).  ``curves`` maps a task to
    :func:`vfilc.runs.budget.run_budget_curves`' table."""
    rows = []
    for task, table in curves.items():
        check_task(task)
        missing = {"epochs", "training_seed", "condition", "f_cmd", "f_res", "failure",
                   "iteration"} - set(table)  # fmt: skip
        if missing:
            raise ConfigError(f"{task}: the budget table lacks {sorted(missing)}")
        first = table[table["iteration"] == 1]
        if "attempt" in first:
            first = first[first["attempt"] == 0]
        d = first.assign(task=task, failure=first["failure"].fillna("").astype(str))
        d.loc[d["failure"] != "", "f_res"] = math.nan
        rows.append(d[_POINT_COLUMNS])
    if not rows:
        raise ConfigError("curves must hold at least one task's table")
    out = pd.concat(rows, ignore_index=True)  # tasks in the given order, each sorted
    order = {t: k for k, t in enumerate(curves)}
    out = out.assign(_k=out["task"].map(order))
    keys = ["_k", "condition", "training_seed", "epochs", "f_cmd"]
    return out.sort_values(keys, ignore_index=True).drop(columns="_k")


def budget_rises(points: pd.DataFrame) -> pd.DataFrame:
    """Per task, condition, training and budget, from the task's slowest demonstration up (see
    the
    module's text): ``first_failure`` (the lowest failed command there, NaN if none) and its
    ``failure_kind``, ``before`` (the commands from the slowest demonstration up to it),
    ``rises``, ``falls_at`` (the first of those commands where f_res fell, NaN if none),
    ``peak`` with ``peak_at`` (the fastest motion of the curve and its command), and
    ``below_band``: the failed commands below the slowest demonstration, with their kinds
    ("" if none); ``succeeded`` of ``commands``: the curve's successful attempts."""
    rows = []
    groups = points.groupby(["task", "condition", "training_seed", "epochs"], sort=False)
    for (task, cond, tseed, epochs), d in groups:
        low = min(check_task(task).demo_freqs)
        d = d.sort_values("f_cmd")
        under = d[(d["f_cmd"] < low) & (d["failure"] != "")]
        d_up = d[d["f_cmd"] >= low]
        failed = d_up[d_up["failure"] != ""]
        first = float(failed["f_cmd"].min()) if len(failed) else math.inf
        kind = str(failed.iloc[0]["failure"]) if len(failed) else ""
        judged = d_up[d_up["f_cmd"] < first]
        cmds, values = judged["f_cmd"].to_list(), judged["f_res"].to_list()
        pairs = zip(cmds[1:], values[:-1], values[1:], strict=True)
        falls = [c for c, a, b in pairs if b <= a]
        ok = d[d["failure"] == ""]
        best = ok.loc[ok["f_res"].idxmax()] if len(ok) else None
        rows.append({
            "task": task, "condition": cond, "training_seed": int(tseed), "epochs": int(epochs),
            "first_failure": first if math.isfinite(first) else math.nan,
            "failure_kind": kind, "before": len(judged),
            "rises": len(judged) >= 2 and not falls,
            "falls_at": float(falls[0]) if falls else math.nan,
            "peak": float(best["f_res"]) if best is not None else math.nan,
            "peak_at": float(best["f_cmd"]) if best is not None else math.nan,
            "below_band": ", ".join(f"{r.f_cmd:g} Hz {r.failure}" for r in under.itertuples()),
            "succeeded": len(ok), "commands": len(d),
        })  # fmt: skip
    return pd.DataFrame(rows)


def _epochs_list(values) -> str:
    e = sorted({int(v) for v in values})
    return ", ".join(str(v) for v in e[:-1]) + f" and {e[-1]}" if len(e) > 1 else str(e[0])


def _per_task(counts: Mapping[str, int], what: str) -> str:
    """'5 commands per curve' where every task has the same count, else 'wiping 12, ...'."""
    if len(set(counts.values())) == 1:
        return f"{next(iter(counts.values()))} {what}"
    return ", ".join(f"{t} {n}" for t, n in counts.items()) + f" {what}"


def _loss_cut(task: str) -> float | None:
    """The seconds of each demonstration of ``task`` its sequences keep (shaking's
    ``max_demo_s``), None where they keep all of it."""
    cut = check_task(task).extra.get("max_demo_s")
    return None if cut is None else float(cut)


def loss_title(task: str) -> str:
    """The title of ``task``'s loss panel in the budget figure: the task, and the part of
    each demonstration its losses are measured on where that is not all of it."""
    cut = _loss_cut(task)
    return task if cut is None else f"{task} (first {cut:g} s of each demo)"


def budget_caption(points: pd.DataFrame, held_out: Mapping[str, int]) -> str:
    """The study figure's caption, from what it draws: the budgets, the commands per
    curve and the held-out demonstrations behind each task's held-out loss
    (``held_out``: task -> count)."""
    n_cmd = {t: int(d.f_cmd.nunique()) for t, d in points.groupby("task", sort=False)}
    held = ", ".join(f"{t} {n}" for t, n in held_out.items())
    cuts = ", ".join(f"{t}'s first {c:g} s" for t in held_out if (c := _loss_cut(t)) is not None)
    return (
        f"The training budget: the models after {_epochs_list(points['epochs'])} epochs of "
        "each task's training (the last is the model every later chapter runs). Top row: "
        "the loss of every epoch while "
        "training (thin lines, with the training's input and label noise) and, at each "
        "budget (markers joined by lines), the next-step loss without noise on each "
        "demonstration at its first resampling offset"
        f"{f' ({cuts})' if cuts else ''}: filled, on held-out demonstrations of operators "
        f"no model saw ({held}); hollow, on the "
        "training demonstrations; blue the VFIL model, grey the chosen non-VFIL baseline. "
        "Other rows: plain VFIL (one autonomous iteration, label = command, no ILC) of each "
        "budget's VFIL model, real frequency against the command on each condition "
        f"({_per_task(n_cmd, 'commands per curve')}), one line per budget from light "
        "(fewest epochs) to dark (most), one attempt per point with the same "
        "seed at every budget; a line joins successive successful commands only, a cross at "
        "0 Hz is a failed attempt, the grey band the demonstrated frequencies, the dotted "
        "line $f^{res} = f^{cmd}$. There is no counterpart in the paper."
    )


def _change(a: float, b: float) -> str:
    """How ``b`` compares with ``a``: 'fell by 12 %', 'rose by 3 %', 'stayed within 0.5 %'."""
    p = 100 * (a - b) / a
    if abs(p) < 0.5:
        return "stayed within 0.5 %"
    return f"fell by {p:.0f} %" if p > 0 else f"rose by {-p:.0f} %"


_HZ_KIND = re.compile(r"(?<= Hz )([a-z][a-z0-9_]*)")


def _not_rising(x) -> str:
    """Why the curve of one ``budget_rises`` row does not rise."""
    if x.succeeded == 0:
        return f"{x.condition} fails at every command"
    if x.falls_at == x.falls_at:
        return f"{x.condition} falls at {x.falls_at:g} Hz"
    return f"{x.condition} fails first at {x.first_failure:g} Hz, {failure_term(x.failure_kind)}"


def _fastest(x, low: float) -> str:
    """The fastest motion of one ``budget_rises`` row and its first failure."""
    if x.succeeded == 0:
        return f"{x.condition} fails at every command"
    return f"{x.condition} {x.peak:.2f} Hz at a {x.peak_at:g} Hz command" + (
        f", first failure from {low:g} Hz up at {x.first_failure:g} Hz "
        f"({failure_term(x.failure_kind)})"
        if x.first_failure == x.first_failure
        else f", no failure from {low:g} Hz up"
    )


def _training_line(task: str, r: pd.DataFrame, lo: pd.DataFrame, head: str) -> str:
    """One training's line of :func:`budget_lines`."""
    lo = lo.sort_values("epochs")
    e = lo["epochs"].to_list()
    h = lo["held_out"].to_list()
    t = lo["training"].to_list()
    if not e:
        raise ConfigError(f"{head}: no held-out loss to report")
    text = (
        f"- **{head}**: the VFIL model's held-out loss went from {h[0]:.4f} after {e[0]} "
        f"epochs to {h[-1]:.4f} after {e[-1]}"
    )
    if len(e) > 1:
        text += (
            f"; over the last {e[-1] - e[-2]} epochs it {_change(h[-2], h[-1])} "
            f"(on the training demonstrations it {_change(t[-2], t[-1])})"
        )
    parts = []
    for epochs, g in r.groupby("epochs"):
        down = [_not_rising(x) for x in g[~g["rises"]].itertuples()]
        s = f"{int(g['rises'].sum())} of {len(g)} after {epochs} epochs"
        parts.append(s + (f" ({'; '.join(down)})" if down else ""))
    low = min(check_task(task).demo_freqs)
    text += (
        f". Conditions on which plain VFIL's curve rises from the slowest demonstration "
        f"({low:g} Hz) up to its first failure (or the grid's end): " + ", ".join(parts) + "."
    )
    # below_band reads "0.3 Hz no_round_trip_15s, ...": each kind links to the glossary
    under = [f"{x.condition} after {x.epochs} epochs: "
             + _HZ_KIND.sub(lambda m: failure_term(m.group(1)), x.below_band)
             for x in r[r["below_band"] != ""].itertuples()]  # fmt: skip
    text += (
        f" Failures below {low:g} Hz: " + "; ".join(under) + "."
        if under
        else f" No attempt below {low:g} Hz failed."
    )
    last = r[r["epochs"] == r["epochs"].max()]
    peaks = "; ".join(_fastest(x, low) for x in last.itertuples())
    n_last = int(last["epochs"].iloc[0])
    return text + f" The fastest motion of the {n_last}-epoch model: {peaks}."


def budget_lines(
    rises: pd.DataFrame, losses: Mapping[str, pd.DataFrame], own: int = BUDGET_TRAININGS[0]
) -> str:
    """What the study shows, computed: per task and training, the held-out loss from the
    first to the last budget and between the last two, and at every budget on how many
    conditions the curve rises to its first failure (and where the others fall or fail).
    ``losses`` maps a task to :func:`vfilc.runs.budget.budget_losses`' VFIL table; ``own``
    is the training seed of the model the later chapters run."""
    lines = []
    for task, r_task in rises.groupby("task", sort=False):
        lo_task = losses[task]
        for tseed, r in r_task.groupby("training_seed"):
            head = f"{task}, training seed {tseed}" + (
                " (the model the chapters run)" if tseed == own else ""
            )
            lo = lo_task[lo_task["training_seed"] == tseed]
            lines.append(_training_line(str(task), r, lo, head))
    return "\n".join(lines)


def _training_reading(x, low: float) -> str:
    """One training's curve of one condition, for :func:`trainings_lines`: whether it rises
    (or where it falls, or that it fails first), its fastest motion and its first failure."""
    seed = f"seed {x.training_seed}"
    if x.succeeded == 0:
        return f"{seed} fails at every command"
    fastest = f"fastest {x.peak:.2f} Hz at a {x.peak_at:g} Hz command"
    failure = (
        f"first failure from {low:g} Hz up at {x.first_failure:g} Hz "
        f"({failure_term(x.failure_kind)})"
        if x.first_failure == x.first_failure
        else f"no failure from {low:g} Hz up"
    )
    if x.rises:
        return f"{seed} rises, {fastest}, {failure}"
    if x.falls_at == x.falls_at:
        return f"{seed} falls at {x.falls_at:g} Hz, {fastest}, {failure}"
    before = (
        f"no successful command from {low:g} Hz up before it"
        if x.before == 0
        else "one successful command before it"
    )
    return (
        f"{seed} does not rise: it fails first at {x.first_failure:g} Hz "
        f"({failure_term(x.failure_kind)}), {before}; {fastest}"
    )


def trainings_lines(rises: pd.DataFrame) -> str:
    """Whether the trainings agree, computed at each task's largest budget: per condition,
    whether each training's curve rises, its fastest motion and its first failure from the
    slowest demonstration up; then on how many conditions all trainings agree on rising, and
    on how many on the first failure."""
    lines, agree, same_failure, total = [], 0, 0, 0
    for task, r_task in rises.groupby("task", sort=False):
        last = r_task[r_task["epochs"] == r_task["epochs"].max()]
        seeds = sorted(int(v) for v in last["training_seed"].unique())
        if len(seeds) < 2:
            raise ConfigError(f"{task}: the study holds one training ({seeds}); nothing to compare")
        low = min(check_task(task).demo_freqs)
        parts = []
        for cond, g in last.groupby("condition", sort=False):
            g = g.sort_values("training_seed")
            total += 1
            agree += g["rises"].nunique() == 1
            same_failure += g["first_failure"].fillna(-1.0).nunique() == 1  # NaN: none
            each = "; ".join(_training_reading(x, low) for x in g.itertuples())
            parts.append(f"{cond}: {each}")
        seeds_s = ", ".join(str(v) for v in seeds)
        lines.append(
            f"- **{task}** after {int(last['epochs'].iloc[0])} epochs, training seeds "
            f"{seeds_s}: " + ". ".join(parts) + "."
        )
    lines.append(
        f"At the largest budget the trainings agree on whether the curve rises on {agree} of "
        f"{total} conditions, and on its first failure from the slowest demonstration up (the "
        f"command, or that there is none) on {same_failure} of {total}."
    )
    return "\n".join(lines)


def trainings_caption(points: pd.DataFrame) -> str:
    """The caption of the trainings figure, from what it draws."""
    seeds = sorted(int(v) for v in points["training_seed"].unique())
    seeds_s = ", ".join(str(v) for v in seeds[:-1]) + f" and {seeds[-1]}"
    e = _epochs_list(points.groupby("task")["epochs"].max())
    return (
        f"The study's {len(seeds)} trainings of each task's VFIL model (training seeds "
        f"{seeds_s}; seed {seeds[0]} is the model every later chapter runs), on the same "
        "demonstrations and the same schedule. Top row: the next-step loss at each budget on "
        "the held-out demonstrations (filled) and on the training demonstrations (hollow), "
        "one colour per training. Other rows: plain VFIL of each training's model after all "
        f"its epochs ({e}), real frequency against the command, one attempt per point, "
        "every training meeting the same seed at a command; a line joins successive "
        "successful commands only, a cross at 0 Hz is a failed attempt, the grey band the "
        "demonstrated frequencies, the dotted line $f^{res} = f^{cmd}$. There is no "
        "counterpart in the paper."
    )
