"""The extrapolation curve over a grid of commands, and the plant's local slope.

How far can a policy be sped up?  For every command of a grid,
:func:`extrapolation_grid` runs non-VFIL trials (one iteration at the
command) and VFILC trials (``n_iterations`` iterations of equation 1, whose
first iteration *is* plain VFIL), and :func:`extrapolation_summary` reduces
the attempts to the three curves: non-VFIL, VFIL (iteration 1) and VFILC
(the last iteration), each with the real frequency over trials, the success
rate and what failed.

The functions know nothing about what runs an iteration.  They take a
*plant factory* ``make_plant(method, f_cmd, trial)`` that returns the
:data:`vfilc.ilc.law.Plant` of one trial, ``plant(f_ref, iteration, attempt) ->
(f_res or None, failure)``, exactly what :func:`vfilc.ilc.law.run_ilc` calls:
``method`` is ``"non_vfil"`` (called with ``f_ref = f_cmd`` for one iteration)
or ``"vfilc"``.  The stand-in plants of :mod:`vfilc.ilc.toyplant` plug in here
now; the robot's trials plug in the same way.

:func:`estimate_slope` fits ``f_res = s f_ref + b`` by least squares, with
the standard error of ``s``; :func:`probe_slope` gets the points by running
VFIL iterations at a few references around a command.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd

from vfilc.core.config import (
    DEMO_FREQ_RTOL,
    EXTRAPOLATION_GRIDS,
    ConfigError,
    Gains,
    check_d_filter,
    check_frequency,
    check_gains,
    check_positive_int,
    check_profile,
    check_seed,
    check_task,
)
from vfilc.ilc.law import Plant, run_ilc

__all__ = [
    "RUN_METHODS",
    "STAGES",
    "PlantFactory",
    "extrapolation_commands",
    "extrapolation_trial",
    "extrapolation_grid",
    "extrapolation_summary",
    "following_range",
    "SlopeEstimate",
    "estimate_slope",
    "probe_slope",
]

#: the two kinds of trial that are run
RUN_METHODS: tuple[str, ...] = ("non_vfil", "vfilc")
#: the three curves of the summary: non-VFIL, VFIL (VFILC's iteration 1), VFILC (its last)
STAGES: tuple[str, ...] = ("non_vfil", "vfil", "vfilc")

#: ``make_plant(method, f_cmd, trial)`` -> the plant of that trial
PlantFactory = Callable[[str, float, int], Plant]


def extrapolation_commands(task: str, profile: str) -> tuple[float, ...]:
    """The commands of a task's curve for a profile
    (:data:`vfilc.core.config.EXTRAPOLATION_GRIDS`)."""
    spec = check_task(task)
    prof = check_profile(profile)
    return EXTRAPOLATION_GRIDS[prof.name][spec.name]


def _check_retries(max_retries: object) -> int:
    if isinstance(max_retries, bool) or not isinstance(max_retries, int) or max_retries < 0:
        raise ConfigError(f"max_retries must be an integer >= 0, got {max_retries!r}")
    return max_retries


def extrapolation_trial(
    make_plant: PlantFactory,
    method: str,
    f_cmd: float,
    trial: int,
    n_iterations: int,
    *,
    gains: Gains | str = "basic",
    max_retries: int = 5,
    d_filter: float | None = None,
) -> list[dict]:
    """One trial of the grid: its attempts as rows (see :func:`extrapolation_grid`)."""
    if method not in RUN_METHODS:
        raise ConfigError(f"method: unknown {method!r}; allowed: {list(RUN_METHODS)}")
    f_cmd = check_frequency(f_cmd, "f_cmd")
    trial = check_seed(trial, "trial")
    n_iterations = check_positive_int(n_iterations, "n_iterations")
    g = check_gains(gains)
    a = check_d_filter(d_filter)
    max_retries = _check_retries(max_retries)
    plant = make_plant(method, f_cmd, trial)
    n_iter = n_iterations if method == "vfilc" else 1
    attempts = run_ilc(plant, f_cmd, g, n_iter, max_retries=max_retries, d_filter=a)
    vf = method == "vfilc"
    return [
        {
            "f_cmd": f_cmd,
            "method": method,
            "trial": trial,
            "n_iterations": n_iter,
            "kp": g.kp if vf else math.nan,
            "ki": g.ki if vf else math.nan,
            "kd": g.kd if vf else math.nan,
            "d_filter": (a if a is not None else math.nan) if vf else math.nan,
            **at.row(),
        }
        for at in attempts
    ]


def extrapolation_grid(
    make_plant: PlantFactory,
    f_cmds: Sequence[float],
    n_trials: int,
    n_iterations: int,
    *,
    gains: Gains | str = "basic",
    max_retries: int = 5,
    d_filter: float | None = None,
    methods: Sequence[str] = RUN_METHODS,
) -> pd.DataFrame:
    """Non-VFIL and VFILC trials at every command; one row per attempt.

    Columns: ``f_cmd, method`` (``non_vfil`` or ``vfilc``), ``trial,
    n_iterations, kp, ki, kd, d_filter`` (NaN for non-VFIL and for no
    filter), then :meth:`vfilc.ilc.law.Attempt.row`'s ``attempt, iteration,
    f_ref, f_res, success, failure``.  ``methods`` picks the kinds of trial
    (both by default; ``("vfilc",)`` for VFILC alone).  All arguments are
    checked before the first trial runs.
    """
    f_cmds = [check_frequency(f, "f_cmds") for f in f_cmds]
    if not f_cmds:
        raise ConfigError("f_cmds must hold at least one command")
    methods = tuple(methods) if not isinstance(methods, str) else (methods,)
    if not methods or any(m not in RUN_METHODS for m in methods):
        raise ConfigError(f"methods must be drawn from {list(RUN_METHODS)}, got {methods!r}")
    n_trials = check_positive_int(n_trials, "n_trials")
    n_iterations = check_positive_int(n_iterations, "n_iterations")
    g = check_gains(gains)
    a = check_d_filter(d_filter)
    max_retries = _check_retries(max_retries)
    rows: list[dict] = []
    for f_cmd in f_cmds:
        for method in methods:
            for trial in range(n_trials):
                rows += extrapolation_trial(
                    make_plant,
                    method,
                    f_cmd,
                    trial,
                    n_iterations,
                    gains=g,
                    max_retries=max_retries,
                    d_filter=a,
                )
    return pd.DataFrame(rows)


def _failures(kinds: pd.Series) -> str:
    counts = Counter(str(k) for k in kinds if k)
    return ",".join(f"{k}:{counts[k]}" for k in sorted(counts))


def extrapolation_summary(attempts: pd.DataFrame) -> pd.DataFrame:
    """The three curves from :func:`extrapolation_grid`'s attempts, one row per command and stage.

    ``stage`` is ``non_vfil``, ``vfil`` (VFILC's iteration 1) or ``vfilc``
    (its last iteration, ``n_iterations``).  Per row: ``n_trials`` (trials
    run), ``trials_reached`` (trials with a successful attempt at that
    stage; a VFILC trial whose retries ran out earlier never reaches its last
    iteration), ``attempts``, ``successes``, ``success_rate`` (successes over
    attempts at that stage, as the paper counts iterations), ``f_res_mean``
    and ``f_res_std`` over the successful attempts (one per trial),
    ``error_mean`` and ``abs_error_mean`` of ``f_cmd - f_res``, and
    ``failures`` (``kind:count`` pairs, comma-separated, empty when none).
    """
    need = {"f_cmd", "method", "trial", "n_iterations", "iteration", "f_res", "success", "failure"}
    missing = need - set(attempts.columns)
    if missing:
        raise ConfigError(f"attempts lacks the columns {sorted(missing)}")
    rows = []
    for f_cmd in sorted(attempts["f_cmd"].unique()):
        at = attempts[attempts["f_cmd"] == f_cmd]
        for stage in STAGES:
            run = at[at["method"] == ("non_vfil" if stage == "non_vfil" else "vfilc")]
            if stage == "vfilc":
                d = run[run["iteration"] == run["n_iterations"]]
            else:
                d = run[run["iteration"] == 1]
            ok = d[d["success"].astype(bool)]
            err = f_cmd - ok["f_res"]
            rows.append(
                {
                    "f_cmd": float(f_cmd),
                    "stage": stage,
                    "n_trials": int(run["trial"].nunique()),
                    "trials_reached": int(ok["trial"].nunique()),
                    "attempts": len(d),
                    "successes": len(ok),
                    "success_rate": len(ok) / len(d) if len(d) else math.nan,
                    "f_res_mean": float(ok["f_res"].mean()) if len(ok) else math.nan,
                    "f_res_std": float(ok["f_res"].std()) if len(ok) > 1 else math.nan,
                    "error_mean": float(err.mean()) if len(ok) else math.nan,
                    "abs_error_mean": float(err.abs().mean()) if len(ok) else math.nan,
                    "failures": _failures(d.loc[~d["success"].astype(bool), "failure"]),
                }
            )
    return pd.DataFrame(rows)


def following_range(summary: pd.DataFrame, rtol: float = DEMO_FREQ_RTOL) -> pd.DataFrame:
    """Where each stage follows the command: ``|f_cmd - f_res_mean| <= rtol f_cmd``.

    Per stage of :func:`extrapolation_summary`: ``followed`` (how many of the
    grid's commands it follows, with at least one success there), and
    ``lowest`` and ``highest`` of the longest run of neighbouring followed
    commands (NaN when none is followed).  ``rtol`` defaults to the 5 % the
    demonstrations are held to.
    """
    if not (isinstance(rtol, float) and 0.0 < rtol < 1.0):
        raise ConfigError(f"rtol must be a fraction in (0, 1), got {rtol!r}")
    rows = []
    for stage in STAGES:
        d = summary[summary["stage"] == stage].sort_values("f_cmd")
        close = (d["f_cmd"] - d["f_res_mean"]).abs() <= rtol * d["f_cmd"]
        ok = (close & (d["successes"] > 0)).to_numpy(dtype=bool)
        f = d["f_cmd"].to_numpy()
        best, start = (0, -1), None
        for i, good in enumerate([*ok, False]):
            if good and start is None:
                start = i
            elif not good and start is not None:
                if i - start > best[0]:
                    best = (i - start, start)
                start = None
        n, i0 = best
        rows.append(
            {
                "stage": stage,
                "followed": int(ok.sum()),
                "lowest": float(f[i0]) if n else math.nan,
                "highest": float(f[i0 + n - 1]) if n else math.nan,
            }
        )
    return pd.DataFrame(rows)


# --- the local slope --------------------------------------------------------------


@dataclass(frozen=True)
class SlopeEstimate:
    """Least-squares fit ``f_res = slope f_ref + intercept``."""

    slope: float
    stderr: float  #: standard error of the slope
    intercept: float
    residual_std: float  #: std of the residuals (n - 2 degrees of freedom): the f_res noise
    n: int  #: points fitted

    def interval(self, level: float = 0.95) -> tuple[float, float]:
        """Two-sided confidence interval of the slope (Student's t, ``n - 2`` dof)."""
        from scipy.stats import t

        if not (isinstance(level, float) and 0.0 < level < 1.0):
            raise ConfigError(f"level must be a probability in (0, 1), got {level!r}")
        h = float(t.ppf(0.5 + level / 2.0, self.n - 2)) * self.stderr
        return self.slope - h, self.slope + h


def estimate_slope(f_ref: Sequence[float], f_res: Sequence[float]) -> SlopeEstimate:
    """Fit the local slope ``s = d f_res / d f_ref`` from responses to a few references.

    Ordinary least squares; ``stderr = sqrt(RSS / (n - 2) / Sxx)``.  Needs at
    least three points at no fewer than two distinct references.
    """
    x = np.asarray(f_ref, dtype=float).ravel()
    y = np.asarray(f_res, dtype=float).ravel()
    if x.size != y.size:
        raise ConfigError(f"f_ref and f_res must be as long, got {x.size} and {y.size}")
    if x.size < 3:
        raise ConfigError(
            f"f_ref must hold at least 3 points for a slope and its error, got {x.size}"
        )
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(y))):
        raise ConfigError("f_ref and f_res must be finite")
    xm, ym = float(x.mean()), float(y.mean())
    sxx = float(np.sum((x - xm) ** 2))
    if sxx <= 1e-12 * max(1.0, xm * xm):
        raise ConfigError("f_ref must hold at least two distinct references")
    slope = float(np.sum((x - xm) * (y - ym))) / sxx
    intercept = ym - slope * xm
    rss = float(np.sum((y - intercept - slope * x) ** 2))
    var = rss / (x.size - 2)
    return SlopeEstimate(slope, math.sqrt(var / sxx), intercept, math.sqrt(var), int(x.size))


def probe_slope(
    plant: Plant,
    f_center: float,
    *,
    rel_offsets: Sequence[float] = (-0.1, 0.0, 0.1),
    n_repeats: int = 2,
    max_retries: int = 5,
) -> tuple[SlopeEstimate, pd.DataFrame]:
    """Run VFIL iterations at references ``f_center (1 + offset)`` and fit the slope.

    Each reference is run ``n_repeats`` times; the plant is called as
    ``plant(f_ref, 1, attempt)`` (iteration 1: a VFIL iteration, whose label
    and clock follow ``f_ref``), ``attempt`` counting every call, so that
    plants seeded by (iteration, attempt) meet fresh noise on each.  A failed
    probe is retried up to ``max_retries`` times.  Returns the estimate and
    the probes (``f_ref, attempt, f_res, success, failure``).
    """
    f_center = check_frequency(f_center, "f_center")
    offs = [float(o) for o in rel_offsets]
    if len(set(offs)) < 2 or any(not math.isfinite(o) or o <= -1.0 for o in offs):
        raise ConfigError(
            f"rel_offsets must hold at least two distinct finite offsets > -1, got {rel_offsets!r}"
        )
    n_repeats = check_positive_int(n_repeats, "n_repeats")
    max_retries = _check_retries(max_retries)
    rows = []
    calls = 0
    for o in offs:
        f_ref = f_center * (1.0 + o)
        for _ in range(n_repeats):
            for _ in range(max_retries + 1):
                f_res, reason = plant(f_ref, 1, calls)
                ok = f_res is not None and math.isfinite(f_res) and f_res > 0
                rows.append(
                    {
                        "f_ref": f_ref,
                        "attempt": calls,
                        "f_res": float(f_res) if ok else math.nan,
                        "success": ok,
                        "failure": "" if ok else (reason or "not_measurable"),
                    }
                )
                calls += 1
                if ok:
                    break
    probes = pd.DataFrame(rows)
    good = probes[probes["success"]]
    return estimate_slope(good["f_ref"], good["f_res"]), probes
