"""ILC of equation 1 against sequences worked out by hand."""

import math

import numpy as np
import pytest

from vfilc.core.config import ConfigError, Gains
from vfilc.ilc.law import (
    REFERENCE_FAILURE,
    FrequencyILC,
    ilc_reference,
    ilc_references,
    run_ilc,
    spectral_radius,
)


def test_first_iteration_is_feedforward():
    assert ilc_reference(1.4, [], "basic") == 1.4
    assert FrequencyILC(0.6, "large_kd").reference() == 0.6


def test_hand_computed_sequence_basic_gains():
    # e1 = 0.13 -> f_ref2 = 1.4 + .25*.13 + .25*(.13-0) + .5*.13 = 1.53
    # e2 = 0.04 -> f_ref3 = 1.4 + .25*.04 + .25*(.04-.13) + .5*.17 = 1.4725
    # e3 = -0.02 -> f_ref4 = 1.4 - .005 + .25*(-.06) + .5*.15 = 1.455
    refs = ilc_references(1.4, [1.27, 1.36, 1.42], "basic")
    assert refs == pytest.approx([1.4, 1.53, 1.4725, 1.455], abs=1e-12)


def test_each_gain_enters_its_own_term():
    e = [0.1, 0.3]
    assert ilc_reference(1.0, e, Gains(1.0, 0.0, 0.0)) == pytest.approx(1.3)
    assert ilc_reference(1.0, e, Gains(0.0, 1.0, 0.0)) == pytest.approx(1.4)
    assert ilc_reference(1.0, e, Gains(0.0, 0.0, 1.0)) == pytest.approx(1.2)


def test_failed_iteration_in_the_middle_does_not_advance():
    responses = {(1, 0): 1.27, (2, 0): None, (2, 1): 1.36, (3, 0): 1.42}
    calls = []

    def plant(f_ref, i, a):
        calls.append((i, a, f_ref))
        r = responses[(i, a)]
        return (r, "") if r is not None else (None, "speed_limit")

    attempts = run_ilc(plant, 1.4, "basic", 3)
    assert [(x.iteration, x.attempt, x.success) for x in attempts] == [
        (1, 0, True),
        (2, 0, False),
        (2, 1, True),
        (3, 0, True),
    ]
    # the retry of iteration 2 uses the same reference as the failed attempt
    assert calls[1][2] == pytest.approx(1.53) and calls[2][2] == pytest.approx(1.53)
    assert calls[3][2] == pytest.approx(1.4725)
    assert attempts[1].failure == "speed_limit" and math.isnan(attempts[1].f_res)


def test_retries_exhausted_stops_the_trial():
    attempts = run_ilc(lambda f, i, a: (None, "grasp_failure"), 1.0, "basic", 5, max_retries=2)
    assert len(attempts) == 3 and not any(a.success for a in attempts)
    assert {a.iteration for a in attempts} == {1}


def test_a_reference_that_is_not_positive_ends_the_trial_unrun():
    # e1 = 1.0 - 3.0 = -2 -> f_ref2 = 1 + .25*(-2) + .25*(-2) + .5*(-2) = -1.0: no clock to run
    calls = []

    def plant(f, i, a):
        calls.append(f)
        return 3.0, ""

    attempts = run_ilc(plant, 1.0, "basic", 10, max_retries=5)
    assert calls == [1.0]  # the robot never ran the negative reference, nor retried it
    assert [(a.iteration, a.success, a.failure) for a in attempts] == [
        (1, True, ""),
        (2, False, REFERENCE_FAILURE),
    ]
    assert attempts[1].f_ref == pytest.approx(-1.0) and math.isnan(attempts[1].f_res)


def test_state_object_counts_failures_without_changing_reference():
    ilc = FrequencyILC(1.0, "basic")
    ilc.record(0.9)
    before = ilc.reference()
    ilc.record_failure()
    assert ilc.reference() == before and ilc.n_failures == 1 and ilc.iteration == 2


def test_f_min_floors_the_reference():
    ilc = FrequencyILC(0.5, Gains(10.0, 0.0, 0.0), f_min=0.1)
    ilc.record(1.5)  # e = -1.0 -> unfloored reference would be -9.5
    assert ilc.reference() == 0.1


def test_linear_plant_converges_iff_spectral_radius_below_one():
    for name in ("basic", "large_kp", "large_ki", "large_kd"):
        for slope in (0.5, 0.8, 1.3):
            rho = spectral_radius(name, slope)

            def plant(f_ref, i, a, s=slope):
                return 1.0 + s * (f_ref - 1.0) - 0.2, ""  # lagging linear plant

            attempts = run_ilc(plant, 1.0, name, 80)
            tail_error = abs(1.0 - attempts[-1].f_res)
            if rho < 0.97:
                assert tail_error < 1e-3, (name, slope, rho)
            elif rho > 1.03:
                assert tail_error > 0.2 or not math.isfinite(tail_error), (name, slope, rho)


def test_bad_inputs_are_refused():
    with pytest.raises(ConfigError, match="f_cmd"):
        FrequencyILC(-1.0)
    with pytest.raises(ConfigError, match="unknown gain set"):
        FrequencyILC(1.0, "huge")
    with pytest.raises(ConfigError, match="kp"):
        FrequencyILC(1.0, {"kp": "a", "ki": 0.1, "kd": 0.1})
    with pytest.raises(ConfigError, match="three numbers"):
        FrequencyILC(1.0, (0.1, 0.2))
    with pytest.raises(ConfigError, match="n_iterations"):
        run_ilc(lambda f, i, a: (f, ""), 1.0, "basic", 0)
    with pytest.raises(ConfigError, match="f_res"):
        FrequencyILC(1.0).record(float("nan"))


def test_basic_gains_have_a_root_at_minus_one_where_the_plant_tracks_one_to_one():
    """Hand-computed: the error recursion's polynomial is
    z^3 - (1 - sK) z^2 - s(Kp + 2Kd) z + sKd with K = Kp + Ki + Kd; for the basic gains
    (0.25, 0.5, 0.25) at s = 1 that is z^3 - 0.75 z + 0.25 = (z + 1)(z - 0.5)^2."""
    from vfilc.ilc.law import dominant_root, spectral_radius

    z = dominant_root("basic", 1.0)
    # z^3 - 0.75 z + 0.25 = (z + 1)(z - 0.5)^2: a root at -1 and a double root at 0.5
    assert z == pytest.approx(-1.0, abs=1e-6)
    assert spectral_radius("basic", 1.0) == pytest.approx(1.0, abs=1e-6)
    # a lagging plant (s = 0.5): 1 - sK = 0.5, so z^3 - 0.5 z^2 - 0.375 z + 0.125; its largest
    # root is positive: the error shrinks without alternating
    z = dominant_root("basic", 0.5)
    assert z.real > 0 and abs(z.imag) < 1e-9
    coeffs = [1.0, -0.5, -0.375, 0.125]
    assert abs(np.polyval(coeffs, z)) < 1e-9
