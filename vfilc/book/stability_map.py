"""Chapter 10's measured stability map and the book's two slopes, computed from its trials.

* **The map's operating points**: every command of the extrapolation curve, its slope
  measured on VFIL's curve, the spectral radius and the prediction for each gain set, and
  what the curve's VFILC trials did, with the error's measured decay per iteration set
  beside rho (:func:`operating_points`, :func:`stability_agreement`), and the figure's
  caption and note (:func:`stability_map_caption`, :func:`stability_map_note`).
* **The two slopes**: the task chapters' slope at each protocol command beside this
  chapter's, with their spans and standard errors (:func:`slope_comparison`,
  :func:`slope_lines`).

Like :mod:`vfilc.book.beyond`, it runs no trial: the tables come from
:mod:`vfilc.runs.beyond` and :mod:`vfilc.runs.protocol`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np
import pandas as pd

from vfilc.book.report import measured_slope
from vfilc.core.config import GAIN_SETS, ConfigError, Gains
from vfilc.ilc.extrapolation import estimate_slope
from vfilc.ilc.stability import (
    classify_convergence,
    observed_decay,
    predict_convergence,
    within_interval,
)
from vfilc.runs.beyond import local_slopes

__all__ = [
    "operating_points",
    "stability_agreement",
    "stability_map_caption",
    "stability_map_note",
    "slope_comparison",
    "slope_lines",
]


# --- the operating points ----------------------------------------------------------------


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
