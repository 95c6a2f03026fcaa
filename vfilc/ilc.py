"""PID-type iterative learning control of the motion frequency (equations 1 and 2).

VFILC runs a task in iterations.  Before iteration ``i`` it sets the frequency
reference

    f_ref_i = f_cmd_i + Kp e_{i-1} + Kd (e_{i-1} - e_{i-2}) + Ki sum_{k=0}^{i-1} e_k

with ``e_i = f_cmd_i - f_res_i`` and ``e_i = 0`` for ``i <= 0``, so the first
iteration is pure feedforward (``f_ref_1 = f_cmd_1``, plain VFIL).  ``f_res`` is
one number per iteration (the mean motion frequency), so the reference never
changes while the model is moving.  An iteration that fails (speed limit,
missed grasp, no motion) makes ``f_res`` meaningless: it is excluded, the ILC
does not advance, and the same reference is tried again.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from .config import ConfigError, Gains, check_frequency, check_gains, check_positive_int

__all__ = [
    "ilc_reference",
    "ilc_references",
    "FrequencyILC",
    "Attempt",
    "run_ilc",
    "error_recursion_matrix",
    "spectral_radius",
]


def _check_errors(errors: Sequence[float]) -> list[float]:
    out = []
    for k, e in enumerate(errors):
        if isinstance(e, bool) or not isinstance(e, (int, float, np.floating, np.integer)):
            raise ConfigError(f"errors[{k}] must be a number, got {e!r}")
        if not math.isfinite(float(e)):
            raise ConfigError(f"errors[{k}] must be finite, got {e!r}")
        out.append(float(e))
    return out


def ilc_reference(f_cmd: float, errors: Sequence[float], gains: Gains | str) -> float:
    """Equation 1: the reference of the next iteration given the past errors.

    ``errors`` holds ``e_1 ... e_{i-1}`` of the successful iterations so far
    (empty before the first iteration); the returned value is ``f_ref_i``.
    """
    f_cmd = check_frequency(f_cmd, "f_cmd")
    g = check_gains(gains)
    e = _check_errors(errors)
    e_prev = e[-1] if len(e) >= 1 else 0.0
    e_prev2 = e[-2] if len(e) >= 2 else 0.0
    return f_cmd + g.kp * e_prev + g.kd * (e_prev - e_prev2) + g.ki * math.fsum(e)


def ilc_references(f_cmd: float, f_res: Sequence[float], gains: Gains | str) -> list[float]:
    """References ``f_ref_1 ... f_ref_{n+1}`` for a sequence of ``n`` responses.

    A convenience for checking recorded runs against equation 1: pass the
    responses of the successful iterations in order.
    """
    f_cmd = check_frequency(f_cmd, "f_cmd")
    refs = [f_cmd]
    errors: list[float] = []
    for r in f_res:
        errors.append(f_cmd - float(r))
        refs.append(ilc_reference(f_cmd, errors, gains))
    return refs


@dataclass
class FrequencyILC:
    """The ILC state of one VFILC trial.

    Call :meth:`reference` for the ``f_ref`` of the coming iteration, run the
    iteration, then :meth:`record` its ``f_res`` -- or :meth:`record_failure`
    if it failed, which leaves the state untouched.

    ``f_min`` keeps the reference (and with it the model's sampling frequency
    ``f_ref F / f0``) from reaching zero if a run of large errors would drive
    it there; ``None`` means no floor.
    """

    f_cmd: float
    gains: Gains | str = "basic"
    f_min: float | None = None
    errors: list[float] = field(default_factory=list)
    n_failures: int = 0

    def __post_init__(self) -> None:
        self.f_cmd = check_frequency(self.f_cmd, "f_cmd")
        self.gains = check_gains(self.gains)
        if self.f_min is not None:
            self.f_min = check_frequency(self.f_min, "f_min")

    @property
    def iteration(self) -> int:
        """Index ``i`` (from 1) of the iteration the next :meth:`reference` is for."""
        return len(self.errors) + 1

    def reference(self) -> float:
        """``f_ref_i`` of equation 1 for the coming iteration."""
        f = ilc_reference(self.f_cmd, self.errors, self.gains)
        if self.f_min is not None:
            f = max(f, self.f_min)
        return f

    def record(self, f_res: float) -> float:
        """Record a successful iteration's real frequency; returns its error (eq. 2)."""
        f_res = check_frequency(f_res, "f_res")
        e = self.f_cmd - f_res
        self.errors.append(e)
        return e

    def record_failure(self) -> None:
        """Record a failed iteration: counted, but the ILC does not advance."""
        self.n_failures += 1


@dataclass(frozen=True)
class Attempt:
    """One attempt at one iteration: what was asked, what came out."""

    iteration: int
    attempt: int
    f_ref: float
    f_res: float  #: NaN when the attempt failed
    success: bool
    failure: str  #: empty when it succeeded

    def row(self) -> dict[str, object]:
        """The attempt's columns of a tidy results table, in the table's order."""
        return {
            "attempt": self.attempt,
            "iteration": self.iteration,
            "f_ref": self.f_ref,
            "f_res": self.f_res,
            "success": self.success,
            "failure": self.failure,
        }


#: A plant maps (f_ref, iteration, attempt) to (f_res or None, failure reason).
Plant = Callable[[float, int, int], tuple[float | None, str]]


def run_ilc(
    plant: Plant,
    f_cmd: float,
    gains: Gains | str,
    n_iterations: int,
    *,
    max_retries: int = 5,
    f_min: float | None = None,
) -> list[Attempt]:
    """Run one VFILC trial of ``n_iterations`` successful iterations.

    ``plant(f_ref, iteration, attempt)`` runs one iteration and returns
    ``(f_res, "")`` on success or ``(None, reason)`` on failure.  A failed
    attempt is retried with the same reference, at most ``max_retries`` times
    per iteration; when the retries run out the trial stops early and the
    attempts so far are returned (the caller reports it).
    """
    n_iterations = check_positive_int(n_iterations, "n_iterations")
    if isinstance(max_retries, bool) or not isinstance(max_retries, int) or max_retries < 0:
        raise ConfigError(f"max_retries must be an integer >= 0, got {max_retries!r}")
    ilc = FrequencyILC(f_cmd, gains, f_min=f_min)
    attempts: list[Attempt] = []
    while ilc.iteration <= n_iterations:
        i = ilc.iteration
        f_ref = ilc.reference()
        for a in range(max_retries + 1):
            f_res, reason = plant(f_ref, i, a)
            if f_res is not None and math.isfinite(f_res) and f_res > 0:
                ilc.record(f_res)
                attempts.append(Attempt(i, a, f_ref, float(f_res), True, ""))
                break
            ilc.record_failure()
            attempts.append(Attempt(i, a, f_ref, math.nan, False, reason or "not_measurable"))
        else:
            return attempts
    return attempts


def error_recursion_matrix(gains: Gains | str, slope: float) -> np.ndarray:
    """Companion matrix of the linearised error dynamics over iterations.

    Near a fixed point the plant answers a change of reference with
    ``delta f_res = slope * delta f_ref``.  Differencing equation 1 then gives

        e_{i+1} = (1 - s(Kp+Ki+Kd)) e_i + s(Kp+2Kd) e_{i-1} - s Kd e_{i-2},

    a third-order recursion in the iteration index whose state matrix this is.
    """
    g = check_gains(gains)
    s = float(slope)
    a1 = 1.0 - s * (g.kp + g.ki + g.kd)
    a2 = s * (g.kp + 2.0 * g.kd)
    a3 = -s * g.kd
    return np.array([[a1, a2, a3], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])


def spectral_radius(gains: Gains | str, slope: float) -> float:
    """Largest root magnitude of the error recursion: the ILC converges iff it is < 1."""
    return float(np.max(np.abs(np.linalg.eigvals(error_recursion_matrix(gains, slope)))))
