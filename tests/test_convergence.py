"""The discretisation-error estimate (rbc_ngs.convergence) on sequences of known form."""
import math

import pytest

from rbc_ngs import convergence

SIZES = (1.0e-6, 0.5e-6, 0.26e-6, 0.18e-6)   # the electrodeform levels' membrane_h (ratios ≠ 2)


def exact(h, limit=3.0, c=0.7e12, p=2.0):
    return limit + c * h**p


@pytest.mark.parametrize("p", [1.0, 2.0, 3.5])
def test_the_order_and_the_limit_of_an_exact_power_law_are_recovered(p):
    values = [exact(h, c=0.7 * 1e6**p, p=p) for h in SIZES]
    assert convergence.observed_order(SIZES, values) == pytest.approx(p, rel=1e-9)
    e = convergence.estimate(SIZES, values)
    assert e.observed and e.order == pytest.approx(p, rel=1e-9)
    assert e.extrapolated == pytest.approx(3.0, rel=1e-12)
    assert e.error == pytest.approx(1.25 * abs(values[-1] - 3.0), rel=1e-9)


def test_equal_ratios_give_the_closed_form_order():
    h, f = (4.0, 2.0, 1.0), (10.0, 6.5, 5.3)
    assert convergence.observed_order(h, f) == pytest.approx(math.log(3.5 / 1.2) / math.log(2))


def test_a_higher_order_term_is_inside_the_estimate():
    values = [exact(h) + 0.3 * (h * 1e6) ** 3 for h in SIZES]
    e = convergence.estimate(SIZES, values)
    assert 2.0 < e.order < 3.0
    assert abs(values[-1] - 3.0) <= e.error
    assert abs(e.extrapolated - 3.0) < abs(values[-1] - 3.0)


def test_two_levels_use_the_assumed_order_with_the_larger_safety_factor():
    values = [exact(h) for h in SIZES[-2:]]
    e = convergence.estimate(SIZES[-2:], values, order=2.0)
    assert not e.observed and e.extrapolated == pytest.approx(3.0, rel=1e-12)
    assert e.error == pytest.approx(3.0 * abs(values[-1] - 3.0), rel=1e-9)
    with pytest.raises(ValueError, match="assumed order"):
        convergence.estimate(SIZES[-2:], values)


def test_oscillatory_changes_have_no_order_and_a_band_of_the_largest_change():
    values = (5.0, 4.0, 4.5)
    assert convergence.observed_order(SIZES[:3], values) is None
    e = convergence.estimate(SIZES[:3], values)
    assert e.order is None and e.extrapolated is None and e.error == pytest.approx(1.25)


def test_changes_that_grow_under_refinement_have_no_order():
    """Same sign but growing as the mesh is refined (the axial diameter on 0.26, 0.18, 0.13 µm):
    no positive order fits, and the band is 1.25 × the larger change."""
    sizes, values = (1.48 * 1.35, 1.35, 1.0), (14.1707, 14.1951, 14.2281)
    assert convergence.observed_order(sizes, values) is None
    e = convergence.estimate(sizes, values)
    assert e.order is None and e.error == pytest.approx(1.25 * 0.0330, rel=1e-9)


def test_an_order_above_the_formal_one_is_limited_to_it():
    """Changes that shrink faster than the method's order (p = 4 observed): max_order = 2 makes
    the band and the extrapolation those of p = 2."""
    h = (4.0, 2.0, 1.0)
    values = tuple(3.0 + 0.5 * x**4 for x in h)
    assert convergence.observed_order(h, values) == pytest.approx(4.0, rel=1e-9)
    e = convergence.estimate(h, values, max_order=2.0)
    assert e.order == 2.0 and e.observed
    assert e.error == pytest.approx(1.25 * abs(values[2] - values[1]) / 3.0, rel=1e-12)


@pytest.mark.parametrize("sizes, values, match", [
    ((1.0, 1.0, 0.5), (1, 2, 3), "decrease"), ((1.0, -0.5, 0.2), (1, 2, 3), "positive"),
    ((1.0, 0.5), (1, 2, 3), "levels"), ((1.0, 0.5, 0.2), (1, float("nan"), 3), "finite")])
def test_bad_sequences_are_refused_in_one_line(sizes, values, match):
    with pytest.raises(ValueError, match=match):
        convergence.estimate(sizes, values)
