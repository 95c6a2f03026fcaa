"""The filtered D term and the per-cycle ILC, against sequences worked out by hand."""

import math

import numpy as np
import pytest

from vfilc.core.config import D_FILTER_POLE, PER_CYCLE_GAINS, ConfigError, Gains, check_gains
from vfilc.ilc.law import (
    FrequencyILC,
    PerCycleILC,
    cycle_recursion_matrix,
    cycle_spectral_radius,
    error_recursion_matrix,
    filtered_differences,
    ilc_reference,
    ilc_references,
    run_ilc,
    spectral_radius,
)


def _equation_1(f_cmd, errors, g):
    """Equation 1 written out here, as ilc_reference computed it before the filter existed."""
    e1 = errors[-1] if len(errors) >= 1 else 0.0
    e2 = errors[-2] if len(errors) >= 2 else 0.0
    return f_cmd + g.kp * e1 + g.kd * (e1 - e2) + g.ki * math.fsum(errors)


# --- filter off: equation 1, bit for bit -------------------------------------------


def test_filter_off_is_equation_1_bit_for_bit_on_random_sequences():
    rng = np.random.default_rng(13)
    for _ in range(300):
        g = Gains(*rng.uniform(0.0, 1.5, 3))
        f_cmd = float(rng.uniform(0.2, 2.5))
        errors = [float(x) for x in rng.normal(0.0, 0.3, rng.integers(0, 15))]
        want = _equation_1(f_cmd, errors, g)
        assert ilc_reference(f_cmd, errors, g) == want
        assert ilc_reference(f_cmd, errors, g, d_filter=None) == want
        # a pole of 0 filters nothing: the same number, not merely a close one
        assert ilc_reference(f_cmd, errors, g, d_filter=0.0) == want


def test_filter_off_leaves_trials_and_recursion_unchanged():
    rng = np.random.default_rng(5)
    responses = [float(x) for x in rng.uniform(1.1, 1.5, 8)]
    plant = iter(responses)
    a = run_ilc(lambda f, i, k: (next(plant), ""), 1.4, "large_kd", 8)
    plant = iter(responses)
    b = run_ilc(lambda f, i, k: (next(plant), ""), 1.4, "large_kd", 8, d_filter=0.0)
    assert [x.f_ref for x in a] == [x.f_ref for x in b]
    assert [x.f_ref for x in a] == ilc_references(1.4, responses, "large_kd")[:-1]
    for name in ("basic", "large_kp", "large_ki", "large_kd"):
        g = check_gains(name)
        for s in (0.3, 0.77, 1.2):
            old = np.array(
                [
                    [1.0 - s * (g.kp + g.ki + g.kd), s * (g.kp + 2.0 * g.kd), -s * g.kd],
                    [1.0, 0.0, 0.0],
                    [0.0, 1.0, 0.0],
                ]
            )
            assert np.array_equal(error_recursion_matrix(name, s), old)
            assert np.array_equal(error_recursion_matrix(name, s, d_filter=0.0), old)


# --- filter on: by hand --------------------------------------------------------------


def test_filtered_sequence_by_hand():
    # basic gains {Kp, Ki, Kd} = {0.25, 0.5, 0.25}, pole a = 0.5, f_cmd = 1.4 Hz
    # responses 1.27, 1.36, 1.42 -> e = 0.13, 0.04, -0.02
    # d1 = 0.5*0      + 0.5*(0.13 - 0)    =  0.065
    #   f_ref2 = 1.4 + .25*.13 + .25*.065 + .5*.13          = 1.51375
    # d2 = 0.5*0.065  + 0.5*(0.04 - 0.13) = -0.0125
    #   f_ref3 = 1.4 + .25*.04 + .25*(-.0125) + .5*.17      = 1.491875
    # d3 = 0.5*(-.0125) + 0.5*(-0.02 - 0.04) = -0.03625
    #   f_ref4 = 1.4 - .25*.02 + .25*(-.03625) + .5*.15     = 1.4609375
    assert filtered_differences([0.13, 0.04, -0.02], 0.5) == pytest.approx(
        [0.065, -0.0125, -0.03625], abs=1e-15
    )
    refs = ilc_references(1.4, [1.27, 1.36, 1.42], "basic", d_filter=0.5)
    assert refs == pytest.approx([1.4, 1.51375, 1.491875, 1.4609375], abs=1e-12)
    # and the unfiltered law on the same responses gives the README's sequence, not this one
    assert ilc_references(1.4, [1.27, 1.36, 1.42], "basic")[1] == pytest.approx(1.53)


def test_filtered_trial_uses_the_filtered_references_and_skips_failures():
    responses = {(1, 0): 1.27, (2, 0): None, (2, 1): 1.36, (3, 0): 1.42}
    calls = []

    def plant(f_ref, i, a):
        calls.append(f_ref)
        r = responses[(i, a)]
        return (r, "") if r is not None else (None, "speed_limit")

    attempts = run_ilc(plant, 1.4, "basic", 3, d_filter=0.5)
    assert calls == pytest.approx([1.4, 1.51375, 1.51375, 1.491875], abs=1e-12)
    ilc = FrequencyILC(1.4, "basic", d_filter=0.5)
    for r in (1.27, 1.36, 1.42):
        ilc.record(r)
    assert ilc.reference() == pytest.approx(1.4609375, abs=1e-12)
    assert [x.success for x in attempts] == [True, False, True, True]


def test_filter_damps_a_sign_flip_pattern():
    # errors flipping sign every iteration: the plain difference doubles them, the filter
    # passes them with the gain (1-a)/(1+a) once settled
    e = [0.1 * (-1) ** k for k in range(300)]
    for a in (0.3, 0.6, 0.9):
        d = filtered_differences(e, a)
        assert abs(d[-1]) == pytest.approx(0.2 * (1 - a) / (1 + a), rel=1e-6)


@pytest.mark.parametrize("bad", ["0.5", 1.0, 1.5, -0.1, math.nan, math.inf, True, [0.5]])
def test_bad_filter_pole_is_refused_by_name(bad):
    with pytest.raises(ConfigError, match="d_filter"):
        ilc_reference(1.0, [0.1], "basic", d_filter=bad)
    with pytest.raises(ConfigError, match="d_filter"):
        ilc_references(1.0, [0.9], "basic", d_filter=bad)
    with pytest.raises(ConfigError, match="d_filter"):
        FrequencyILC(1.0, d_filter=bad)
    with pytest.raises(ConfigError, match="d_filter"):
        run_ilc(lambda f, i, a: (f, ""), 1.0, "basic", 2, d_filter=bad)
    with pytest.raises(ConfigError, match="d_filter"):
        spectral_radius("basic", 0.5, d_filter=bad)


# --- the filtered law's stability --------------------------------------------------


def _simulate(gains, slope, a, n, f_cmd=1.0, lag_hz=0.2):
    """The law itself (ilc_reference) around f_res = f_cmd + s (f_ref - f_cmd) - lag."""
    errors = []
    for _ in range(n):
        f_ref = ilc_reference(f_cmd, errors, gains, d_filter=a)
        f_res = f_cmd + slope * (f_ref - f_cmd) - lag_hz
        errors.append(f_cmd - f_res)
        if abs(errors[-1]) > 1e6:
            break
    return np.array(errors)


@pytest.mark.parametrize("a", [0.0, 0.3, 0.6, 0.85])
@pytest.mark.parametrize("name", ["basic", "large_kd"])
def test_filtered_errors_follow_the_third_order_recursion_exactly(name, a):
    s = 0.8
    e = _simulate(name, s, a, 25)
    c = error_recursion_matrix(name, s, d_filter=a)[0]
    for i in range(3, e.size - 1):
        pred = c[0] * e[i] + c[1] * e[i - 1] + c[2] * e[i - 2]
        assert e[i + 1] == pytest.approx(pred, abs=1e-12 * max(1.0, abs(e[i])))


@pytest.mark.parametrize(
    "name,slope,a",
    [
        ("basic", 0.5, 0.5),
        ("large_kd", 0.9, 0.0),  # unfiltered: beyond its limit of 2/3
        ("large_kd", 0.9, 0.6),  # filtered: inside
        ("large_kp", 1.1, 0.6),
        ("large_ki", 0.7, 0.3),
        ("large_kd", 1.5, 0.6),  # beyond even the filtered limit of 4/3
    ],
)
def test_spectral_radius_with_filter_is_the_simulated_rate(name, slope, a):
    rho = spectral_radius(name, slope, d_filter=a)
    e = _simulate(name, slope, a, 120)
    # growth of the state (e_i, e_{i-1}, e_{i-2}) per iteration over many iterations, as long
    # as the errors stay well above rounding (1e-16 of 1 Hz)
    i0, i1 = 20, 20 + (min(80, int(math.log(1e-9) / math.log(rho))) if rho < 1 else 40)
    x0 = np.linalg.norm(e[i0 - 2 : i0 + 1])
    x1 = np.linalg.norm(e[i1 - 2 : i1 + 1])
    rate = (x1 / x0) ** (1.0 / (i1 - i0))
    assert rate == pytest.approx(rho, abs=0.01)
    assert (rate < 1) == (rho < 1)


def test_filter_moves_the_sign_flip_limit_as_computed_by_hand():
    # root z = -1 where p(-1) = 0: s = 2(1+a) / ((1+a)(2Kp+Ki) + 4(1-a)Kd);
    # large_kd {0.25, 0.5, 0.5}: a = 0 -> 2/3, a = 0.6 -> 3.2/2.4 = 4/3
    for a, s_flip in ((0.0, 2 / 3), (0.6, 4 / 3)):
        m = error_recursion_matrix("large_kd", s_flip, d_filter=a)
        assert np.min(np.abs(np.linalg.eigvals(m) + 1.0)) < 1e-9
        assert spectral_radius("large_kd", s_flip - 0.01, d_filter=a) < 1.0
        assert spectral_radius("large_kd", s_flip + 0.01, d_filter=a) > 1.0


def test_chosen_pole_minimises_large_kd_worst_radius_between_the_commands():
    # the claim made for config.D_FILTER_POLE: over slopes 0.6 .. 1.0 it is the best pole
    slopes = np.linspace(0.6, 1.0, 41)
    poles = np.round(np.arange(0.0, 0.91, 0.01), 2)
    worst = [max(spectral_radius("large_kd", s, d_filter=a) for s in slopes) for a in poles]
    assert abs(poles[int(np.argmin(worst))] - D_FILTER_POLE) <= 0.02
    assert min(worst) < 0.75 < 1.0 < worst[0]


# --- per-cycle ILC ------------------------------------------------------------------


def test_per_cycle_sequence_by_hand_default_gains():
    # Ki = 0.5 per cycle: f_ref_{k+1} = f_ref_k + 0.5 e_k, e_k = f_cmd - 1/T_k
    # periods 1/1.25, 1/1.30, 1/1.45 s -> e = 0.15, 0.10, -0.05
    # f_ref: 1.4 -> 1.475 -> 1.525 -> 1.5
    ilc = PerCycleILC(1.4)
    assert ilc.gains == PER_CYCLE_GAINS and ilc.reference() == 1.4
    refs = [ilc.record_cycle(1 / f) for f in (1.25, 1.30, 1.45)]
    assert refs == pytest.approx([1.475, 1.525, 1.5], abs=1e-12)
    assert ilc.errors == pytest.approx([0.15, 0.10, -0.05], abs=1e-12)
    assert ilc.n_cycles == 3 and ilc.reference() == pytest.approx(1.5, abs=1e-12)


def test_per_cycle_sequence_by_hand_pid_gains():
    # {Kp, Ki, Kd} = {0.2, 0.5, 0.1}, same periods:
    # after 1: 1.4 + .2*.15 + .1*.15 + .5*.15            = 1.52
    # after 2: 1.4 + .2*.10 + .1*(.10-.15) + .5*.25      = 1.54
    # after 3: 1.4 + .2*(-.05) + .1*(-.15) + .5*.20      = 1.475
    ilc = PerCycleILC(1.4, Gains(0.2, 0.5, 0.1))
    refs = [ilc.record_cycle(1 / f) for f in (1.25, 1.30, 1.45)]
    assert refs == pytest.approx([1.52, 1.54, 1.475], abs=1e-12)


def test_per_cycle_floor_and_bad_inputs():
    ilc = PerCycleILC(0.5, Gains(0.0, 5.0, 0.0), f_min=0.2)
    assert ilc.record_cycle(1 / 1.5) == 0.2  # unfloored: 0.5 + 5 * (-1) = -4.5
    with pytest.raises(ConfigError, match="period_s"):
        ilc.record_cycle(0.0)
    with pytest.raises(ConfigError, match="period_s"):
        ilc.record_cycle(math.nan)
    with pytest.raises(ConfigError, match="f_cmd"):
        PerCycleILC(0.0)
    with pytest.raises(ConfigError, match="gain"):
        PerCycleILC(1.0, "per_cycle")
    with pytest.raises(ConfigError, match="lag"):
        cycle_recursion_matrix(PER_CYCLE_GAINS, 1.0, lag=1.0)


def test_per_cycle_errors_follow_the_lagged_recursion():
    # plant: each cycle runs a fraction lag at the previous reference
    s, lag, f_cmd, b = 0.8, 0.3, 1.0, 0.05
    g = Gains(0.1, 0.5, 0.05)
    ilc = PerCycleILC(f_cmd, g)
    r_prev = r = ilc.reference()
    for _ in range(30):
        f_res = s * ((1 - lag) * r + lag * r_prev) + b
        r_prev, r = r, ilc.record_cycle(1.0 / f_res)
    e = np.array(ilc.errors)
    c = cycle_recursion_matrix(g, s, lag)[0]
    for k in range(4, e.size - 1):
        assert e[k + 1] == pytest.approx(c @ e[k - 3 : k + 1][::-1], abs=1e-12)
    rho = cycle_spectral_radius(g, s, lag)
    assert rho < 1 and abs(e[-1]) < 1e-3


def test_per_cycle_stability_region_is_the_documented_one():
    # pure integral gamma: stable iff s*gamma < 2/(1-2 lag) and s*gamma*lag < 1
    for lag in (0.0, 0.1, 0.25, 0.4, 0.6):
        for sg in np.linspace(0.05, 6.0, 120):
            claim = sg < (2 / (1 - 2 * lag) if lag < 0.5 else math.inf) and sg * lag < 1
            rho = cycle_spectral_radius(Gains(0.0, sg, 0.0), 1.0, lag)
            if abs(rho - 1.0) > 1e-6:
                assert (rho < 1.0) == claim, (lag, sg, rho)
    # the default: with s up to 1.5 and any lag below 1/2, well inside
    for s in (0.2, 0.5, 1.0, 1.5):
        for lag in (0.0, 0.2, 0.45):
            assert cycle_spectral_radius(PER_CYCLE_GAINS, s, lag) < 0.95
    # no lag: the per-cycle recursion is equation 1's with an extra zero root
    assert cycle_spectral_radius("basic", 0.7) == pytest.approx(spectral_radius("basic", 0.7))
