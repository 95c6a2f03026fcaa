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

Two extensions, both off unless asked for (the chapter "Beyond the paper"):

* a first-order low-pass filter on the D term (``d_filter``, the pole ``a``):
  the difference ``e_{i-1} - e_{i-2}`` is replaced by ``d_{i-1}`` with

      d_j = a d_{j-1} + (1 - a)(e_j - e_{j-1}),   d_0 = 0,

  a unit-DC-gain filter in the iteration index.  Its gain at the fastest
  pattern an iteration-domain signal can have, a sign flip every iteration
  (``z = -1``), is ``(1-a)/(1+a)``; its -3 dB cutoff lies near
  ``-ln(a) / 2 pi`` cycles per iteration (0.08 for ``a = 0.6``).  The filter
  lives in the iteration index because that is where the D term acts (once
  per iteration, on one number per iteration);
  a cutoff in Hz would have no meaning there.  ``a = 0`` is no filtering at
  all, and ``d_filter=None`` (the default) runs equation 1 through the very
  same expression as before.  The chapter uses ``a`` =
  :data:`vfilc.core.config.D_FILTER_POLE`, chosen on the stability map;
* :class:`PerCycleILC`, the same kind of law indexed by motion cycle instead
  of by iteration, updating the reference after every period measured online.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from vfilc.core.config import (
    PER_CYCLE_GAINS,
    ConfigError,
    Gains,
    check_d_filter,
    check_duration,
    check_frequency,
    check_gains,
    check_positive_int,
)

__all__ = [
    "ilc_reference",
    "ilc_references",
    "FrequencyILC",
    "Attempt",
    "run_ilc",
    "REFERENCE_FAILURE",
    "error_recursion_matrix",
    "spectral_radius",
    "dominant_root",
    "filtered_differences",
    "PerCycleILC",
    "cycle_recursion_matrix",
    "cycle_spectral_radius",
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


def filtered_differences(errors: Sequence[float], d_filter: float) -> list[float]:
    """``d_1 ... d_n`` of the filtered D term for errors ``e_1 ... e_n``.

    ``d_j = a d_{j-1} + (1 - a)(e_j - e_{j-1})`` with ``d_0 = 0`` and
    ``e_0 = 0``, ``a`` being ``d_filter``; with ``a = 0`` each ``d_j`` is the
    plain difference of equation 1.
    """
    a = check_d_filter(d_filter)
    if a is None:
        raise ConfigError("d_filter must be a pole in [0, 1) here, got None")
    e = _check_errors(errors)
    out: list[float] = []
    d, e_prev = 0.0, 0.0
    for x in e:
        d = a * d + (1.0 - a) * (x - e_prev)
        out.append(d)
        e_prev = x
    return out


def ilc_reference(
    f_cmd: float,
    errors: Sequence[float],
    gains: Gains | str,
    *,
    d_filter: float | None = None,
) -> float:
    """Equation 1: the reference of the next iteration given the past errors.

    ``errors`` holds ``e_1 ... e_{i-1}`` of the successful iterations so far
    (empty before the first iteration); the returned value is ``f_ref_i``.
    With ``d_filter`` (a pole in [0, 1)) the D term acts on the filtered
    difference ``d_{i-1}`` of :func:`filtered_differences` instead.
    """
    f_cmd = check_frequency(f_cmd, "f_cmd")
    g = check_gains(gains)
    a = check_d_filter(d_filter)
    e = _check_errors(errors)
    e_prev = e[-1] if len(e) >= 1 else 0.0
    e_prev2 = e[-2] if len(e) >= 2 else 0.0
    if a is None:
        return f_cmd + g.kp * e_prev + g.kd * (e_prev - e_prev2) + g.ki * math.fsum(e)
    d_prev = filtered_differences(e, a)[-1] if e else 0.0
    return f_cmd + g.kp * e_prev + g.kd * d_prev + g.ki * math.fsum(e)


def ilc_references(
    f_cmd: float,
    f_res: Sequence[float],
    gains: Gains | str,
    *,
    d_filter: float | None = None,
) -> list[float]:
    """References ``f_ref_1 ... f_ref_{n+1}`` for a sequence of ``n`` responses.

    A convenience for checking recorded runs against equation 1: pass the
    responses of the successful iterations in order (and the ``d_filter``
    they ran with, if any).
    """
    f_cmd = check_frequency(f_cmd, "f_cmd")
    check_d_filter(d_filter)
    refs = [f_cmd]
    errors: list[float] = []
    for r in f_res:
        errors.append(f_cmd - float(r))
        refs.append(ilc_reference(f_cmd, errors, gains, d_filter=d_filter))
    return refs


@dataclass
class FrequencyILC:
    """The ILC state of one VFILC trial.

    Call :meth:`reference` for the ``f_ref`` of the coming iteration, run the
    iteration, then :meth:`record` its ``f_res`` -- or :meth:`record_failure`
    if it failed, which leaves the state untouched.

    ``f_min`` keeps the reference (and with it the model's sampling frequency
    ``f_ref F / f0``) from reaching zero if a run of large errors would drive
    it there; ``None`` means no floor.  ``d_filter`` is the pole of the
    optional D-term filter (``None``, the default: equation 1 as it stands).
    """

    f_cmd: float
    gains: Gains | str = "basic"
    f_min: float | None = None
    errors: list[float] = field(default_factory=list)
    n_failures: int = 0
    d_filter: float | None = None

    def __post_init__(self) -> None:
        self.f_cmd = check_frequency(self.f_cmd, "f_cmd")
        self.gains = check_gains(self.gains)
        if self.f_min is not None:
            self.f_min = check_frequency(self.f_min, "f_min")
        self.d_filter = check_d_filter(self.d_filter)

    @property
    def iteration(self) -> int:
        """Index ``i`` (from 1) of the iteration the next :meth:`reference` is for."""
        return len(self.errors) + 1

    def reference(self) -> float:
        """``f_ref_i`` of equation 1 for the coming iteration."""
        f = ilc_reference(self.f_cmd, self.errors, self.gains, d_filter=self.d_filter)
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


#: The failure of an iteration whose reference from equation 1 is not a positive frequency
#: (the ILC diverged): it is not run, and the trial stops.
REFERENCE_FAILURE = "reference_not_positive"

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
    d_filter: float | None = None,
) -> list[Attempt]:
    """Run one VFILC trial of ``n_iterations`` successful iterations.

    ``plant(f_ref, iteration, attempt)`` runs one iteration and returns
    ``(f_res, "")`` on success or ``(None, reason)`` on failure.  A failed
    attempt is retried with the same reference, at most ``max_retries`` times
    per iteration; when the retries run out the trial stops early and the
    attempts so far are returned (the caller reports it).  If equation 1 gives a
    reference that is not a positive frequency (possible when the errors change
    sign, e.g. past the fastest motion a plant can make), that iteration is not
    run: one failed attempt of kind :data:`REFERENCE_FAILURE` ends the trial.  ``d_filter``: see
    :class:`FrequencyILC`.
    """
    n_iterations = check_positive_int(n_iterations, "n_iterations")
    if isinstance(max_retries, bool) or not isinstance(max_retries, int) or max_retries < 0:
        raise ConfigError(f"max_retries must be an integer >= 0, got {max_retries!r}")
    ilc = FrequencyILC(f_cmd, gains, f_min=f_min, d_filter=d_filter)
    attempts: list[Attempt] = []
    while ilc.iteration <= n_iterations:
        i = ilc.iteration
        f_ref = ilc.reference()
        if not (math.isfinite(f_ref) and f_ref > 0):
            # Equation 1 asked for a clock no robot can run: the trial ends here, unrun.
            attempts.append(Attempt(i, 0, f_ref, math.nan, False, REFERENCE_FAILURE))
            return attempts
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


def error_recursion_matrix(
    gains: Gains | str, slope: float, *, d_filter: float | None = None
) -> np.ndarray:
    """Companion matrix of the linearised error dynamics over iterations.

    Near a fixed point the plant answers a change of reference with
    ``delta f_res = slope * delta f_ref``.  Differencing equation 1 then gives

        e_{i+1} = (1 - s(Kp+Ki+Kd)) e_i + s(Kp+2Kd) e_{i-1} - s Kd e_{i-2},

    a third-order recursion in the iteration index whose state matrix this is.

    With the D-term filter of pole ``a`` the D term's increment is
    ``(1-a)(1-q)^2 / (1-a q)`` times the error (``q`` the one-iteration
    delay); multiplying the differenced law by ``1 - a q`` gives

        e_{i+1} = (1 + a - s(Kp+Ki+(1-a)Kd)) e_i
                  + (s(Kp + a(Kp+Ki) + 2(1-a)Kd) - a) e_{i-1}
                  - s(a Kp + (1-a)Kd) e_{i-2}.

    The filter's state adds an order and differencing removes the one of the
    integral, so the recursion stays third-order; ``a = 0`` gives back the
    coefficients above.
    """
    g = check_gains(gains)
    a = check_d_filter(d_filter)
    s = float(slope)
    if a is None:
        a1 = 1.0 - s * (g.kp + g.ki + g.kd)
        a2 = s * (g.kp + 2.0 * g.kd)
        a3 = -s * g.kd
    else:
        a1 = 1.0 + a - s * (g.kp + g.ki + (1.0 - a) * g.kd)
        a2 = s * (g.kp + a * (g.kp + g.ki) + 2.0 * (1.0 - a) * g.kd) - a
        a3 = -s * (a * g.kp + (1.0 - a) * g.kd)
    return np.array([[a1, a2, a3], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])


def spectral_radius(gains: Gains | str, slope: float, *, d_filter: float | None = None) -> float:
    """Largest root magnitude of the error recursion: the ILC converges iff it is < 1."""
    m = error_recursion_matrix(gains, slope, d_filter=d_filter)
    return float(np.max(np.abs(np.linalg.eigvals(m))))


def dominant_root(gains: Gains | str, slope: float, *, d_filter: float | None = None) -> complex:
    """The root of the error recursion with the largest magnitude (its sign or phase is how the
    error alternates from iteration to iteration; its magnitude is :func:`spectral_radius`)."""
    roots = np.linalg.eigvals(error_recursion_matrix(gains, slope, d_filter=d_filter))
    return complex(roots[int(np.argmax(np.abs(roots)))])


# --- per-cycle ILC ---------------------------------------------------------------


@dataclass
class PerCycleILC:
    """ILC of the motion frequency updated after every motion cycle, not every iteration.

    Cycle ``k`` (from one peak of the measuring joint to the next, reported
    online by :class:`vfilc.ilc.frequency.OnlineCycleDetector`) gives the error

        e_k = f_cmd - 1 / T_k

    of its own period ``T_k``, and the reference for what follows is the PID
    law of equation 1 in the cycle index,

        f_ref_{k+1} = f_cmd + Kp e_k + Kd (e_k - e_{k-1}) + Ki sum_{j<=k} e_j,

    with ``f_ref_1 = f_cmd``.  The state runs on across iterations (call
    :meth:`record_cycle` for every cycle of every iteration, in order); only
    the detector starts afresh with each iteration.

    **Gains** (default :data:`vfilc.core.config.PER_CYCLE_GAINS`: Kp = Kd = 0,
    Ki = 0.5, that is ``f_ref_{k+1} = f_ref_k + 0.5 e_k``).  A cycle's
    period is not known until a peak has been confirmed, a fraction ``lag``
    (``λ``) of the next cycle later, so with a plant of slope ``s`` the next
    cycle runs a fraction ``λ`` at the old reference:
    ``f_res_{k+1} = s((1-λ) f_ref_{k+1} + λ f_ref_k) + b``.  With the pure
    integral ``γ = Ki`` this gives

        e_{k+1} = (1 - sγ(1-λ)) e_k - sγλ e_{k-1},

    whose roots lie inside the unit circle iff ``sγ < 2/(1-2λ)`` and
    ``sγλ < 1`` (Jury).  For ``λ = 0`` the error shrinks by ``|1 - sγ|`` per
    cycle.  Per-cycle periods are noisy (one interval instead of a 15 s
    mean), and the integral passes a white period noise of variance ``σ²``
    to ``f_res`` as ``2σ²/(2 - sγ)`` (for ``λ = 0``): P and D terms would feed
    it straight through.  ``γ = 0.5`` keeps ``sγ <= 0.75`` for slopes up to
    1.5 (stable with a margin of more than 2.5 for any ``λ < 1/2``), halves
    the error every one to three cycles for ``s`` between 1 and 0.4 (an
    iteration of 15 s holds 6 to 30 cycles), and raises the noise variance
    by at most 60 %.  :func:`cycle_spectral_radius` gives the roots for any
    gains, slope and lag.

    ``f_min`` floors the reference as in :class:`FrequencyILC`.
    """

    f_cmd: float
    gains: Gains | str = PER_CYCLE_GAINS
    f_min: float | None = None
    errors: list[float] = field(default_factory=list)
    periods: list[float] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.f_cmd = check_frequency(self.f_cmd, "f_cmd")
        self.gains = check_gains(self.gains)
        if self.f_min is not None:
            self.f_min = check_frequency(self.f_min, "f_min")

    @property
    def n_cycles(self) -> int:
        """Cycles recorded so far."""
        return len(self.errors)

    def reference(self) -> float:
        """``f_ref`` for the cycle now starting."""
        f = ilc_reference(self.f_cmd, self.errors, self.gains)
        if self.f_min is not None:
            f = max(f, self.f_min)
        return f

    def record_cycle(self, period_s: float) -> float:
        """Record one completed cycle's period (s); returns the new reference."""
        period_s = check_duration(period_s, "period_s")
        self.periods.append(period_s)
        self.errors.append(self.f_cmd - 1.0 / period_s)
        return self.reference()


def cycle_recursion_matrix(gains: Gains | str, slope: float, lag: float = 0.0) -> np.ndarray:
    """Companion matrix of :class:`PerCycleILC`'s error recursion over cycles.

    The plant of slope ``s`` runs a fraction ``lag`` (``λ``) of each cycle at
    the previous reference: ``e_{k+1} - e_k = -s((1-λ) Δr_{k+1} + λ Δr_k)``
    with ``Δr_{k+1} = (Kp+Kd+Ki) e_k - (Kp+2Kd) e_{k-1} + Kd e_{k-2}``, a
    fourth-order recursion (third-order for ``λ = 0``, where it is the matrix
    of :func:`error_recursion_matrix` with an extra zero root).
    """
    g = check_gains(gains)
    s = float(slope)
    if isinstance(lag, bool) or not isinstance(lag, (int, float)) or not (0.0 <= lag < 1.0):
        raise ConfigError(f"lag must be a fraction of a cycle in [0, 1), got {lag!r}")
    b0, b1, b2 = g.kp + g.kd + g.ki, -(g.kp + 2.0 * g.kd), g.kd
    lam = float(lag)
    c = [
        1.0 - s * (1.0 - lam) * b0,
        -s * ((1.0 - lam) * b1 + lam * b0),
        -s * ((1.0 - lam) * b2 + lam * b1),
        -s * lam * b2,
    ]
    m = np.zeros((4, 4))
    m[0] = c
    m[1, 0] = m[2, 1] = m[3, 2] = 1.0
    return m


def cycle_spectral_radius(gains: Gains | str, slope: float, lag: float = 0.0) -> float:
    """Largest root magnitude of the per-cycle recursion: it converges iff this is < 1."""
    m = cycle_recursion_matrix(gains, slope, lag)
    return float(np.max(np.abs(np.linalg.eigvals(m))))
