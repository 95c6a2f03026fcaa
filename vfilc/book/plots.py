"""The paper's figure kinds, drawn from tidy results tables.

Every function takes a pandas table with one row per attempt (columns
``iteration``, ``f_res``, ``f_cmd``, ``success`` and ``trial`` at least) and
an Axes to draw on; failed attempts are left out of the per-iteration
statistics, as they are left out of the ILC.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from matplotlib.axes import Axes

__all__ = [
    "COLORS",
    "per_iteration_stats",
    "point_counts",
    "counts_caption",
    "describe_counts",
    "counts_note",
    "note",
    "plot_frequency_per_iteration",
    "plot_abs_error_per_iteration",
    "figure_grid",
    "plot_baseline",
    "legend",
    "STAGE_LABELS",
    "plot_extrapolation_curve",
    "plot_success_rate",
    "plot_stability_map",
    "LAW_COLORS",
    "plot_cycle_errors",
    "POINT_STYLE",
    "plot_operating_points",
    "budget_colors",
    "plot_budget_losses",
    "plot_budget_curves",
    "training_colors",
    "plot_training_losses",
]

#: one colour per group (gain set or method), stable across chapters
COLORS: dict[str, str] = {
    "basic": "#1f77b4",
    "large_kp": "#ff7f0e",
    "large_ki": "#2ca02c",
    "large_kd": "#9467bd",
    "vfilc": "#1f77b4",
    "non_vfil": "#7f7f7f",
    "vfil": "#17becf",
    "per_cycle": "#d62728",
}


def per_iteration_stats(df: pd.DataFrame, value: str = "f_res") -> pd.DataFrame:
    """Mean, std, lowest, highest and count of ``value`` over trials, per iteration,
    successes only.

    ``value`` may be ``"abs_error"``, computed as ``|f_cmd - f_res|``.
    """
    ok = df[df["success"]].copy()
    if value == "abs_error":
        ok["abs_error"] = (ok["f_cmd"] - ok["f_res"]).abs()
    g = ok.groupby("iteration")[value]
    return pd.DataFrame(
        {"mean": g.mean(), "std": g.std(ddof=0), "min": g.min(), "max": g.max(), "n": g.count()}
    )


def _groups(df: pd.DataFrame, by: str | None) -> list[tuple[str, pd.DataFrame]]:
    if by is None:
        return [("", df)]
    return [(str(k), d) for k, d in df.groupby(by, sort=False)]


def _ran(d: pd.DataFrame) -> int:
    """The trials a group ran (one condition's trial numbers apart from another's)."""
    return int(d.groupby([c for c in ("condition", "trial") if c in d]).ngroups)


def point_counts(
    df: pd.DataFrame, by: str | None = None, panel: Sequence[str] = ("f_cmd", "condition")
) -> pd.DataFrame:
    """One row per point a per-iteration figure draws (panel, group, iteration): ``n``, the
    successful trials its mean rests on, and ``ran``, the trials its setting ran."""
    keys = [c for c in panel if c in df]
    rows = []
    for pk, dp in df.groupby(keys, sort=True) if keys else [((), df)]:
        for name, d in _groups(dp, by):
            ran = _ran(d)
            for it, n in per_iteration_stats(d)["n"].items():
                rows.append({"panel": pk, "group": name, "iteration": int(it), "n": int(n),
                             "ran": ran})  # fmt: skip
    return pd.DataFrame(rows, columns=["panel", "group", "iteration", "n", "ran"])


def counts_caption(
    df: pd.DataFrame, by: str | None = None, panel: Sequence[str] = ("f_cmd", "condition")
) -> str:
    """What the points of a per-iteration figure rest on, computed from ``df`` for its
    caption: how many trials each setting ran, how many points rest on fewer (their number
    is printed beside them) and how many on a single trial (drawn hollow, without a bar)."""
    return describe_counts(point_counts(df, by, panel))


def describe_counts(pc: pd.DataFrame, *, at: str = "its iteration") -> str:
    """The caption's account of a figure's points from their counts ``pc`` (one row per
    point drawn, with ``n``, the trials it rests on, and ``ran``, the trials its setting
    ran): :func:`counts_caption`'s text, for any figure drawn by :func:`_spread_points`;
    ``at`` is what a point stands for ("its iteration", "its command and stage")."""
    if pc.empty:
        return "no point has a successful attempt behind it"
    lo, hi = int(pc.ran.min()), int(pc.ran.max())
    if lo == hi == 1:  # no mean, no spread: say what a point is
        return (
            f"each point the single trial its setting ran, at {at} where it succeeded; "
            f"all {len(pc)} drawn hollow and without a bar"
        )
    ran = f"{lo}" if lo == hi else f"{lo} to {hi}"
    fewer, one = int((pc.n < pc.ran).sum()), int((pc.n == 1).sum())
    text = f"each point the mean over the trials that succeeded at {at}, of the {ran} "
    text += "trials its setting ran"
    if fewer:
        text += f"; {fewer} of the {len(pc)} points rest on fewer, their number beside them"
    else:
        text += f"; all {len(pc)} points rest on all of them"
    if one:
        text += (
            f", and {one} on a single trial, drawn hollow and without a bar"
            if one < len(pc)
            else ", a single trial each, drawn hollow and without a bar"
        )
    return text


def counts_note(pc: pd.DataFrame) -> str:
    """The figure's own account of its points from their counts ``pc`` (as
    :func:`describe_counts`'s): how many it draws, how many rest on fewer trials than their
    setting ran and how many on one; the caption's counts, written on the figure
    (:func:`note`) so that the caption states nothing the figure does not show."""
    if pc.empty:
        return "no point drawn"
    lo, hi = int(pc.ran.min()), int(pc.ran.max())
    ran = f"{lo}" if lo == hi else f"{lo} to {hi}"
    fewer, one = int((pc.n < pc.ran).sum()), int((pc.n == 1).sum())
    text = f"{len(pc)} points"
    if fewer:
        text += f"; {fewer} on fewer trials than their setting's {ran} (n beside them)"
    else:
        text += (
            ", each on the single trial of its setting"
            if lo == hi == 1
            else f", each on all {ran} trials of its setting"
        )
    if one:
        text += f"; {one} on a single trial (hollow)"
    return text


def note(fig: plt.Figure, text: str) -> None:
    """Write ``text`` small under the figure's panels (its ``supxlabel``): counts and
    settings its caption states and no panel shows."""
    fig.supxlabel(text, fontsize=8, color="0.3")


def _spread_points(
    ax: Axes,
    x: Sequence[float],
    st: pd.DataFrame,
    ran: int | Sequence[int],
    color: str | None,
    label: str | None,
) -> None:
    """Means at ``x`` with bars from the lowest to the highest trial (``st``: ``mean``,
    ``min``, ``max``, ``n``), a hollow marker where a point rests on one trial and its ``n``
    beside it where fewer than ``ran`` trials are behind it.  A point with ``n = 0`` (NaN
    mean) is a gap in the line and nothing else."""
    x = np.asarray(x, dtype=float)
    mean = st["mean"].to_numpy(dtype=float)
    top = st["max"].to_numpy(dtype=float)
    n = st["n"].to_numpy()
    ran = np.broadcast_to(np.asarray(ran), n.shape)
    # the spread the mean rests on: the lowest to the highest trial (never below zero
    # for an error, unlike a standard deviation), and n where fewer trials than the
    # setting ran succeeded at that point
    ax.errorbar(
        x,
        mean,
        yerr=[mean - st["min"].to_numpy(dtype=float), top - mean],
        marker="o",
        ms=4,
        capsize=2,
        lw=1.2,
        color=color,
        label=label,
    )
    # a point on one trial has no spread to show: drawn hollow, so that a missing bar
    # does not read as agreeing trials
    one = n == 1
    if one.any():
        ax.plot(x[one], mean[one], "o", ms=6, mfc="white", mec=color, zorder=3)
    for xi, ni, ri, yi in zip(x, n, ran, top, strict=True):
        if 0 < int(ni) < int(ri):
            ax.annotate(f"{int(ni)}", (xi, yi), fontsize=6, color=color, xytext=(0, 2),
                        textcoords="offset points", ha="center", va="bottom")  # fmt: skip


def _draw(
    ax: Axes, df: pd.DataFrame, value: str, by: str | None, order: Sequence[str] | None
) -> None:
    groups = _groups(df, by)
    if order is not None:
        rank = {k: i for i, k in enumerate(order)}
        groups.sort(key=lambda kv: rank.get(kv[0], len(rank)))
    width = 0.5
    for gi, (name, d) in enumerate(groups):
        st = per_iteration_stats(d, value)
        shift = (gi - (len(groups) - 1) / 2) * width / max(1, len(groups))
        _spread_points(ax, st.index + shift, st, _ran(d), COLORS.get(name), name or None)
    ax.set_xlabel("iteration")
    iters = sorted(df["iteration"].unique())
    if iters:
        ax.set_xticks(iters)


def plot_frequency_per_iteration(
    ax: Axes,
    df: pd.DataFrame,
    *,
    by: str | None = None,
    order: Sequence[str] | None = None,
    title: str | None = None,
) -> Axes:
    """Real motion frequency per iteration (mean, lowest to highest trial), command as red
    dashes; a small number beside a point is how many trials it rests on, where fewer."""
    _draw(ax, df, "f_res", by, order)
    for f_cmd in sorted(df["f_cmd"].unique()):
        ax.axhline(f_cmd, color="red", ls="--", lw=1.2, zorder=0)
    ax.set_ylabel("real frequency $f^{res}$ (Hz)")
    if title:
        ax.set_title(title)
    return ax


def plot_abs_error_per_iteration(
    ax: Axes,
    df: pd.DataFrame,
    *,
    by: str | None = None,
    order: Sequence[str] | None = None,
    title: str | None = None,
) -> Axes:
    """Absolute frequency error ``|f_cmd - f_res|`` per iteration (mean, lowest to highest
    trial; a small number: the trials it rests on, where fewer than ran)."""
    _draw(ax, df, "abs_error", by, order)
    ax.set_ylabel("$|f^{cmd} - f^{res}|$ (Hz)")
    ax.set_ylim(bottom=0.0)
    if title:
        ax.set_title(title)
    return ax


def figure_grid(nrows: int, ncols: int, *, width: float = 11.0, row_height: float = 3.0):
    """A figure with a grid of axes sized for the book's column width."""
    fig, axes = plt.subplots(
        nrows, ncols, figsize=(width, row_height * nrows), squeeze=False, constrained_layout=True
    )
    return fig, np.asarray(axes)


def plot_baseline(
    ax: Axes, df: pd.DataFrame, value: str = "f_res", *, label: str = "non-VFIL"
) -> Axes:
    """A one-iteration baseline (non-VFIL) as a grey band across the iteration axis.

    The line is the mean over its successful trials, the band their lowest to highest;
    nothing is drawn if none succeeded.
    """
    ok = df[df["success"]]
    if ok.empty:
        return ax
    v = (ok["f_cmd"] - ok["f_res"]).abs() if value == "abs_error" else ok["f_res"]
    mean, vmin, vmax = float(v.mean()), float(v.min()), float(v.max())
    lo, hi = ax.get_ylim()
    ax.axhline(mean, color=COLORS["non_vfil"], ls=":", lw=1.5, label=label)
    ax.axhspan(vmin, vmax, color=COLORS["non_vfil"], alpha=0.15, lw=0)
    # a panel whose limits were fixed before (an error axis from 0) still shows the band
    pad = 0.05 * max(hi - lo, vmax - vmin, abs(mean), 1e-9)
    ax.set_ylim(min(lo, vmin - pad), max(hi, vmax + pad))
    return ax


def legend(ax: Axes, **kwargs: object) -> None:
    """A legend, if anything on ``ax`` has a label (no warning on an empty panel)."""
    handles, labels = ax.get_legend_handles_labels()
    if handles:
        ax.legend(handles, labels, **kwargs)


# --- beyond the paper ------------------------------------------------------------

#: how the three curves of :func:`vfilc.ilc.extrapolation.extrapolation_summary` are named in
#: figures
STAGE_LABELS: dict[str, str] = {
    "non_vfil": "non-VFIL",
    "vfil": "VFIL (iteration 1)",
    "vfilc": "VFILC (last iteration)",
}


def plot_extrapolation_curve(
    ax: Axes,
    summary: pd.DataFrame,
    *,
    band: tuple[float, float] | None = None,
    speed_limit: float | None = None,
    title: str | None = None,
) -> Axes:
    """Real frequency against the command, one curve per stage: the mean over the trials that
    succeeded there, with bars from the lowest to the highest trial, a hollow marker where one
    trial is behind a point and the number of trials beside it where fewer than ran.

    ``summary`` is :func:`vfilc.book.beyond.extrapolation_curves`'s curve of one task (the
    rows of :func:`vfilc.ilc.extrapolation.extrapolation_summary` with ``f_res_min`` and
    ``f_res_max``); a stage with no success at a command is a gap in its line.  ``band``
    shades the demonstrated frequencies; ``speed_limit`` marks the lowest command at which
    the speed limit was hit (nothing is drawn for ``inf`` or ``None``).
    """
    missing = {"f_res_min", "f_res_max"} - set(summary.columns)
    if missing:
        raise ValueError(f"summary lacks {sorted(missing)}: give it vfilc.book.beyond's curve")
    lo = float(summary["f_cmd"].min())
    hi = float(summary["f_cmd"].max())
    ax.plot([lo, hi], [lo, hi], color="0.6", ls=":", lw=1, label="$f^{res} = f^{cmd}$")
    if band is not None:
        ax.axvspan(*band, color="0.85", lw=0, zorder=0, label="demonstrated")
    if speed_limit is not None and np.isfinite(speed_limit):
        ax.axvline(speed_limit, color="red", ls="--", lw=1, label="speed limit hit")
    for k, (stage, label) in enumerate(STAGE_LABELS.items()):
        d = summary[summary["stage"] == stage].sort_values("f_cmd")
        shift = (k - 1) * 0.006 * (hi - lo)
        cols = {"mean": "f_res_mean", "min": "f_res_min", "max": "f_res_max", "n": "successes"}
        st = pd.DataFrame({key: d[col].to_numpy() for key, col in cols.items()})
        _spread_points(ax, d["f_cmd"] + shift, st, d["n_trials"].to_numpy(), COLORS[stage], label)
    ax.set_xlabel("command $f^{cmd}$ (Hz)")
    ax.set_ylabel("real frequency $f^{res}$ (Hz)")
    if title:
        ax.set_title(title)
    return ax


def plot_success_rate(ax: Axes, summary: pd.DataFrame, *, title: str | None = None) -> Axes:
    """Success rate (successful over attempted iterations) against the command, per stage."""
    for stage, label in STAGE_LABELS.items():
        d = summary[summary["stage"] == stage].sort_values("f_cmd")
        ax.plot(
            d["f_cmd"], 100 * d["success_rate"], marker="o", ms=4, color=COLORS[stage], label=label
        )
    ax.set_xlabel("command $f^{cmd}$ (Hz)")
    ax.set_ylabel("success rate (%)")
    ax.set_ylim(-5, 105)
    if title:
        ax.set_title(title)
    return ax


def plot_stability_map(ax: Axes, smap: pd.DataFrame, *, vmax: float = 1.6):
    """Spectral radius over (slope, gain scale) from :func:`vfilc.ilc.stability.stability_map`.

    Filled contours of ``rho`` (clipped at ``vmax``) and the line ``rho = 1``
    in black; returns the contour set for a colour bar.
    """
    piv = smap.pivot(index="scale", columns="slope", values="rho").sort_index()
    s = piv.columns.to_numpy(dtype=float)
    c = piv.index.to_numpy(dtype=float)
    rho = np.clip(piv.to_numpy(dtype=float), 0.0, vmax)
    cs = ax.contourf(s, c, rho, levels=np.linspace(0.0, vmax, 17), cmap="viridis")
    ax.contour(s, c, rho, levels=[1.0], colors="k", linewidths=1.5)
    ax.set_xlabel("plant slope $s$")
    ax.set_ylabel("gain scale $c$")
    return cs


#: the per-cycle figure's laws (:data:`vfilc.book.beyond.LAWS`) and their colours
LAW_COLORS: dict[str, str] = {
    "per iteration (eq. 1)": COLORS["vfilc"],
    "per cycle": COLORS["per_cycle"],
}


def plot_cycle_errors(
    ax: Axes, curves: Mapping[str, pd.DataFrame], *, title: str | None = None
) -> Axes:
    """The mean error of the n-th executed motion cycle, one line per law
    (:func:`vfilc.book.beyond.cycle_error_curves` of one task: law -> ``mean`` by ``n``)."""
    for law, st in curves.items():
        ax.plot(st.index, st["mean"], color=LAW_COLORS.get(law), lw=1.2, label=law)
    ax.set_xlabel("cycles executed in the trial")
    ax.set_ylabel("mean $|f^{cmd} - 1/T_k|$ (Hz)")
    if title:
        ax.set_title(title)
    return ax


#: how each task's operating points are drawn on the stability map: marker, colour and the
#: gain scale c they are drawn at (apart, so that the tasks' points do not hide each other)
POINT_STYLE: dict[str, tuple[str, str]] = {
    "wiping": ("o", "#e41a1c"),
    "mixing": ("s", "#ff7f00"),
    "shaking": ("^", "#e7298a"),
}


def plot_operating_points(
    ax: Axes,
    points: pd.DataFrame,
    *,
    observed: bool = True,
    s_range: tuple[float, float] | None = None,
) -> Axes:
    """Operating points on a stability map (:func:`plot_stability_map`) at their true
    coordinates: the measured slope, and c = 1 (the gains as run), with two standard errors
    of the slope; a white dashed line at c = 1; each task by its marker and colour
    (:data:`POINT_STYLE`).

    ``observed``: the panel of the gain set the trials ran, whose points are filled where
    the trials converged and open where not.  On another gain set's panel (``False``) the
    same slopes are drawn as crosses, with no verdict: no trial ran those gains there.
    ``s_range``: the slope axis; a point outside it is drawn at the axis' edge as an arrow
    head with its slope written beside it.

    ``points``: rows of :func:`vfilc.book.stability_map.operating_points` (``task, slope, slope_se,
    observed``), one gain set's.
    """
    ax.axhline(1.0, color="w", ls="--", lw=1)
    lo, hi = s_range if s_range is not None else (-math.inf, math.inf)
    for task, d in points.groupby("task", sort=False):
        marker, color = POINT_STYLE[task]
        d = d[np.isfinite(d.slope.astype(float))]
        inside = d[(d.slope >= lo) & (d.slope <= hi)]
        conv = (inside.observed == "converged").to_numpy()
        styles = (
            ((conv, marker, color), (~conv, marker, "none"))
            if observed
            else ((np.ones(len(inside), bool), "x", color),)
        )
        labelled = False
        for mask, mk, face in styles:
            if not mask.any():
                continue
            ax.errorbar(
                inside.slope[mask],
                np.ones(int(mask.sum())),
                xerr=2 * inside.slope_se[mask],
                fmt=mk,
                mfc=face,
                mec=color,
                ecolor=color,
                ms=5,
                lw=0.8,
                label=None if labelled else task,
            )
            labelled = True
        for s_out in d.slope[(d.slope < lo) | (d.slope > hi)]:
            at, head, ha = (lo, "<", "left") if s_out < lo else (hi, ">", "right")
            ax.plot([at], [1.0], head, color=color, ms=7, clip_on=False)
            ax.annotate(f"{task} s = {s_out:.2f}", (at, 1.0), xytext=(0, 6),
                        textcoords="offset points", ha=ha, fontsize=6, color=color)  # fmt: skip
    return ax


def plot_scaling(ax: Axes, table: pd.DataFrame) -> Axes:
    """Wall time of the benchmark sweeps of :func:`vfilc.runs.scaling.measure_scaling`: one worker
    against the number of trials (with the line through the origin and the mean cost per
    trial), and the largest sweep on two workers and on the Dask cluster."""
    one = table[table["workers"] == 1].sort_values("trials")
    per = float((one["wall_s"] / one["trials"]).mean())
    n_max = float(table["trials"].max())
    ax.plot([0, n_max], [0, per * n_max], color="0.6", ls="--", lw=1,
            label=f"linear: {per:.1f} s per trial")  # fmt: skip
    ax.plot(one["trials"], one["wall_s"], "o-", color="#1f77b4", label="1 worker")
    for (name, g), marker in zip(table[table["workers"] > 1].groupby("executor"), "s^D",
                                 strict=False):  # fmt: skip
        r = g.iloc[0]
        ax.plot([r["trials"]], [r["wall_s"]], marker, ms=8,
                label=f"{name}: {r['speedup']:.2f}x")  # fmt: skip
    ax.set_xlabel("benchmark trials in the sweep")
    ax.set_ylabel("wall time (s)")
    ax.set_xlim(0, n_max * 1.08)
    ax.set_ylim(0, None)
    ax.legend(fontsize=8)
    return ax


# --- the learning chapter's training budget -----------------------------------------


def budget_colors(epochs: Sequence[int]) -> dict[int, tuple]:
    """One colour per budget, light to dark as the epochs grow (the last, the model the
    chapters run, darkest)."""
    e = sorted({int(v) for v in epochs})
    cmap = plt.get_cmap("viridis")
    return {v: cmap(0.85 - 0.85 * k / max(len(e) - 1, 1)) for k, v in enumerate(e)}


def plot_budget_losses(
    ax: Axes,
    epoch_losses: Mapping[str, pd.DataFrame],
    budget_losses: Mapping[str, pd.DataFrame],
    *,
    title: str | None = None,
) -> Axes:
    """Loss against epochs, per method: the training loss of every epoch (a line, from a
    model's ``losses.parquet``) and, at each budget, the held-out (filled) and the training
    demonstrations' (hollow) next-step loss (:func:`vfilc.runs.budget.budget_losses`)."""
    for method, losses in epoch_losses.items():
        c = COLORS[method]
        name = "VFIL" if method == "vfilc" else "non-VFIL"
        ax.semilogy(losses["epoch"], losses["loss"], color=c, lw=1,
                    label=f"{name}, loss per epoch")  # fmt: skip
        _budget_markers(ax, budget_losses[method], c, name)
    return _loss_axes(ax, title)


def _budget_markers(ax: Axes, b: pd.DataFrame, color: object, name: str) -> None:
    """One training's next-step losses at its budgets: held-out (filled), training (hollow)."""
    ax.semilogy(b["epochs"], b["held_out"], "o-", color=color, ms=5,
                label=f"{name}, held-out demos")  # fmt: skip
    ax.semilogy(b["epochs"], b["training"], "o--", color=color, ms=5, mfc="none", lw=0.8,
                label=f"{name}, training demos")  # fmt: skip


def _loss_axes(ax: Axes, title: str | None) -> Axes:
    ax.set_xlabel("epoch")
    ax.set_ylabel("loss (standardised MSE)")
    if title:
        ax.set_title(title)
    return ax


def training_colors(seeds: Sequence[int]) -> dict[int, str]:
    """One colour per training seed of the budget study, the first (the chapters' model)
    the VFIL blue."""
    others = ["tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown"]
    s = sorted({int(v) for v in seeds})
    return {v: COLORS["vfilc"] if k == 0 else others[(k - 1) % len(others)]
            for k, v in enumerate(s)}  # fmt: skip


def plot_training_losses(ax: Axes, losses: pd.DataFrame, *, title: str | None = None) -> Axes:
    """The next-step loss at each budget of each training (``training_seed``) of one model,
    held-out (filled) and training demonstrations (hollow)
    (:func:`vfilc.runs.budget.budget_losses`)."""
    colors = training_colors(losses["training_seed"])
    for seed, b in losses.groupby("training_seed"):
        _budget_markers(ax, b.sort_values("epochs"), colors[int(seed)], f"seed {seed}")
    return _loss_axes(ax, title)


def plot_budget_curves(
    ax: Axes,
    points: pd.DataFrame,
    *,
    band: tuple[float, float] | None = None,
    title: str | None = None,
    by: str = "epochs",
) -> Axes:
    """Plain VFIL's real frequency against the command, one line per budget (``by="epochs"``)
    or per training (``by="training_seed"``) (:func:`vfilc.book.budget.budget_points` of one
    task and condition), broken where an attempt failed; a failed attempt is a cross at 0 Hz
    in its line's colour, the lines' crosses side by side."""
    if by == "epochs":
        colors: Mapping = budget_colors(points["epochs"])
        name = "{} epochs"
    elif by == "training_seed":
        colors = training_colors(points["training_seed"])
        name = "training seed {}"
    else:
        raise ValueError(f"by must be 'epochs' or 'training_seed', got {by!r}")
    lo, hi = float(points["f_cmd"].min()), float(points["f_cmd"].max())
    ax.plot([lo, hi], [lo, hi], color="0.6", ls=":", lw=1, label="$f^{res} = f^{cmd}$")
    if band is not None:
        ax.axvspan(*band, color="0.85", lw=0, zorder=0, label="demonstrated")
    for k, (value, d) in enumerate(points.groupby(by)):
        d = d.sort_values("f_cmd")
        c = colors[int(value)]
        # a failed command is NaN: the line breaks there instead of bridging it
        f_res = d["f_res"].where(d["failure"] == "")
        ax.plot(d["f_cmd"], f_res, "o-", color=c, ms=4, lw=1.2, label=name.format(value))
        bad = d[d["failure"] != ""]
        shift = (k - (len(colors) - 1) / 2) * 0.022 * (hi - lo)
        ax.plot(bad["f_cmd"] + shift, np.zeros(len(bad)), "x", color=c, ms=6, mew=1.5)
    top = max(hi, float(points["f_res"].max(skipna=True)) if points["f_res"].notna().any() else hi)
    ax.set_ylim(-0.05 * top, 1.05 * top)  # the crosses at 0 whole, below the curves
    ax.set_xlabel("command $f^{cmd}$ (Hz)")
    ax.set_ylabel("real frequency $f^{res}$ (Hz)")
    if title:
        ax.set_title(title)
    return ax
