"""The stability map, its predictions and the observed-convergence rule."""

import numpy as np
import pandas as pd
import pytest

from vfilc.core.config import ConfigError, Gains
from vfilc.ilc.law import ilc_reference, spectral_radius
from vfilc.ilc.stability import (
    classify_convergence,
    predict_convergence,
    scaled_gains,
    stability_limit,
    stability_map,
)


def _law_converges(gains, slope, n_max=3000):
    """Run equation 1 itself around f_res = 1 + s (f_ref - 1) - 0.2 until it settles or blows up."""
    errors = []
    for _ in range(n_max):
        f_ref = ilc_reference(1.0, errors, gains)
        errors.append(1.0 - (1.0 + slope * (f_ref - 1.0) - 0.2))
        if abs(errors[-1]) > 1e3:
            return False
        if len(errors) > 3 and max(abs(e) for e in errors[-3:]) < 1e-10:
            return True
    raise AssertionError(f"undecided after {n_max} iterations: {gains}, s = {slope}")


def test_map_shape_and_dependence_on_scale_times_slope():
    m = stability_map([0.5, 1.0, 2.0], [0.3, 0.6, 1.2])
    assert list(m.columns) == ["scale", "slope", "rho"] and len(m) == 9
    r = m.set_index(["scale", "slope"])["rho"]
    assert r[(2.0, 0.3)] == pytest.approx(r[(1.0, 0.6)], abs=1e-12)
    assert r[(0.5, 1.2)] == pytest.approx(r[(1.0, 0.6)], abs=1e-12)
    assert r[(1.0, 0.6)] == pytest.approx(spectral_radius("basic", 0.6))
    assert scaled_gains(2.0, "basic") == Gains(0.5, 1.0, 0.5)


def test_map_predicts_convergence_exactly_where_the_law_converges():
    checked = 0
    for c in (0.25, 0.5, 1.0, 1.5, 2.0, 3.0):
        for s in (0.1, 0.3, 0.5, 0.7, 0.9, 1.1, 1.4, 1.8):
            g = scaled_gains(c)
            p = predict_convergence(s, g)
            if abs(p.rho - 1.0) < 0.03:
                continue  # too slow to decide in a test either way
            assert (p.verdict == "converges") == _law_converges(g, s), (c, s, p.rho)
            checked += 1
    assert checked >= 40


def test_stability_limits_by_hand():
    # the first root to leave is z = -1: p(-1) = 0 at s = 2 / (2Kp + Ki + 4Kd)
    for name, limit in (("basic", 1.0), ("large_kp", 0.8), ("large_ki", 0.8), ("large_kd", 2 / 3)):
        assert stability_limit(name) == pytest.approx(limit, abs=1e-6)
    # with the D filter of pole a: 2(1+a) / ((1+a)(2Kp+Ki) + 4(1-a)Kd)
    assert stability_limit("large_kd", d_filter=0.6) == pytest.approx(4 / 3, abs=1e-6)
    # a small pure integral: root 1 - 0.1 s, inside the unit circle up to s = 20
    assert stability_limit(Gains(0.0, 0.1, 0.0), s_max=10.0) == np.inf
    assert stability_limit(Gains(0.0, 0.1, 0.0), s_max=30.0) == pytest.approx(20.0, abs=1e-6)


def test_prediction_with_the_slope_uncertainty():
    # basic gains, limit s = 1
    assert predict_convergence(0.8, "basic", slope_se=0.05).verdict == "converges"
    assert predict_convergence(0.95, "basic", slope_se=0.05).verdict == "uncertain"
    assert predict_convergence(1.2, "basic", slope_se=0.05).verdict == "diverges"
    p = predict_convergence(0.9, "large_kd")
    assert p.verdict == "diverges" and p.alternating  # the saw-tooth of doubled Kd
    assert not predict_convergence(0.2, "basic").alternating
    assert predict_convergence(0.9, "large_kd", d_filter=0.6).verdict == "converges"
    with pytest.raises(ConfigError, match="slope_se"):
        predict_convergence(0.9, "basic", slope_se=-1.0)
    with pytest.raises(ConfigError, match="slope"):
        predict_convergence("fast", "basic")


def _table(seqs):
    return pd.DataFrame(
        [
            {"trial": t, "iteration": i + 1, "error": float(e)}
            for t, seq in enumerate(seqs)
            for i, e in enumerate(seq)
        ]
    )


def test_classification_rule_on_sequences_by_hand():
    k = np.arange(10)
    noise = 0.01  # tolerance 0.03
    # 0.13 halving: late RMS 0.13/2^7.. < 0.03 -> converged
    assert classify_convergence(_table([0.13 * 0.5**k]), noise).verdict == "converged"
    # growing: 0.05 * 1.2^k ends near 0.26 > early 0.06 -> diverging
    assert classify_convergence(_table([0.05 * 1.2**k]), noise).verdict == "diverging"
    # shrinking slowly with alternating sign, late |e| 0.13*0.9^9 = 0.05 > tol -> oscillating
    obs = classify_convergence(_table([0.13 * (-0.9) ** k, -0.1 * (-0.9) ** k]), noise)
    assert obs.verdict == "oscillating" and obs.flip_fraction == 1.0 and obs.k == 3
    # a swing of constant size, a little wider late (RMS 0.101 -> 0.105, by less than the
    # tolerance 0.03): oscillating, not diverging
    obs = classify_convergence(_table([0.1 * (-1.0) ** k * (1 + 0.006 * k)]), noise)
    assert obs.rms_late > obs.rms_early and obs.verdict == "oscillating"
    # a swing that grows by more than the tolerance (RMS 0.11 -> 0.19) is diverging
    obs = classify_convergence(_table([0.1 * (-1.0) ** k * 1.08**k]), noise)
    assert obs.rms_late - obs.rms_early > 0.03 and obs.verdict == "diverging"
    # shrinking slowly on one side -> not settled
    assert classify_convergence(_table([0.13 * 0.95**k]), noise).verdict == "not_settled"
    # pure noise about the command is converged
    rng = np.random.default_rng(0)
    assert classify_convergence(_table(rng.normal(0, noise, (5, 10))), noise).verdict == "converged"
    with pytest.raises(ConfigError, match="columns"):
        classify_convergence(pd.DataFrame({"trial": [0]}), noise)


def test_classification_agrees_with_the_prediction_on_a_noisy_linear_plant():
    sigma = 0.01
    for name, s in (("basic", 0.6), ("large_kd", 0.5), ("large_kd", 0.9), ("large_kp", 1.1)):
        rng = np.random.default_rng(1)
        rows = []
        for trial in range(5):
            errors = []
            for i in range(12):
                f_ref = ilc_reference(1.4, errors, name)
                f_res = 1.4 + s * (f_ref - 1.4) - 0.13 + rng.normal(0, sigma)
                errors.append(1.4 - f_res)
                rows.append({"trial": trial, "iteration": i + 1, "error": errors[-1]})
        obs = classify_convergence(pd.DataFrame(rows), sigma)
        pred = predict_convergence(s, name)
        assert (obs.verdict == "converged") == (pred.verdict == "converges"), (name, s)
        assert (obs.verdict == "diverging") == (pred.verdict == "diverges"), (name, s)
