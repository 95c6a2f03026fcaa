"""The paper's figure kinds, drawn from tidy results tables.

Every function takes a pandas table with one row per attempt (columns
``iteration``, ``f_res``, ``f_cmd``, ``success`` and ``trial`` at least) and
an Axes to draw on; failed attempts are left out of the per-iteration
statistics, as they are left out of the ILC.
"""

from __future__ import annotations

from collections.abc import Sequence

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from matplotlib.axes import Axes

__all__ = [
    "COLORS",
    "per_iteration_stats",
    "plot_frequency_per_iteration",
    "plot_abs_error_per_iteration",
    "figure_grid",
    "plot_baseline",
    "legend",
]

#: one colour per group (gain set or method), stable across chapters
COLORS: dict[str, str] = {
    "basic": "#1f77b4",
    "large_kp": "#ff7f0e",
    "large_ki": "#2ca02c",
    "large_kd": "#9467bd",
    "vfilc": "#1f77b4",
    "non_vfil": "#7f7f7f",
}


def per_iteration_stats(df: pd.DataFrame, value: str = "f_res") -> pd.DataFrame:
    """Mean, std and count of ``value`` over trials, per iteration, successes only.

    ``value`` may be ``"abs_error"``, computed as ``|f_cmd - f_res|``.
    """
    ok = df[df["success"]].copy()
    if value == "abs_error":
        ok["abs_error"] = (ok["f_cmd"] - ok["f_res"]).abs()
    g = ok.groupby("iteration")[value]
    return pd.DataFrame({"mean": g.mean(), "std": g.std(ddof=0), "n": g.count()})


def _groups(df: pd.DataFrame, by: str | None) -> list[tuple[str, pd.DataFrame]]:
    if by is None:
        return [("", df)]
    return [(str(k), d) for k, d in df.groupby(by, sort=False)]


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
        color = COLORS.get(name)
        ax.errorbar(
            st.index + shift,
            st["mean"],
            yerr=st["std"],
            marker="o",
            ms=4,
            capsize=2,
            lw=1.2,
            color=color,
            label=name or None,
        )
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
    """Real motion frequency per iteration (mean +- std over trials), command as red dashes."""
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
    """Absolute frequency error ``|f_cmd - f_res|`` per iteration (mean +- std over trials)."""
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

    The band is the mean +- std over its successful trials; nothing is drawn
    if none succeeded.
    """
    ok = df[df["success"]]
    if ok.empty:
        return ax
    v = (ok["f_cmd"] - ok["f_res"]).abs() if value == "abs_error" else ok["f_res"]
    mean, std = float(v.mean()), float(v.std(ddof=0))
    ax.axhline(mean, color=COLORS["non_vfil"], ls=":", lw=1.5, label=label)
    ax.axhspan(mean - std, mean + std, color=COLORS["non_vfil"], alpha=0.15, lw=0)
    return ax


def legend(ax: Axes, **kwargs: object) -> None:
    """A legend, if anything on ``ax`` has a label (no warning on an empty panel)."""
    handles, labels = ax.get_legend_handles_labels()
    if handles:
        ax.legend(handles, labels, **kwargs)
