"""Time integration of the viscoelastic membrane (rbc_ngs.mechanics.dynamics) on the flat patch in
uniform shear (rbc_ngs.mechanics.planar), whose small-strain creep and recovery are the exact
exponentials 1 - exp(-t/t_c) and exp(-t/t_c), t_c = eta_s / mu0."""
import dataclasses

import numpy as np
import pytest

from rbc_ngs.mechanics.constitutive import small_strain_moduli
from rbc_ngs.mechanics.dynamics import TimeOptions, integrate, local_error
from rbc_ngs.mechanics.newton import NewtonOptions, solve_load_steps
from rbc_ngs.mechanics.planar import DenseSolver, shear_patch, shear_strain
from rbc_ngs.mechanics.viscosity import MembraneDissipation
from rbc_ngs.params import MembraneParameters

PARAMS = MembraneParameters()
MU = small_strain_moduli(PARAMS)["shear_modulus"]
ETA = 0.5e-6
TC = ETA / MU                        # 0.08 s
STRAIN = 1e-3                        # tau / mu0: finite-strain terms ~1e-3 relative, loads far above round-off
SIDE = 1e-6
TIGHT = NewtonOptions(residual_tol=1e-10)


def _run(envelope, breakpoints, eta=ETA, stops=(), **options):
    model, load, constraints = shear_patch(SIDE, STRAIN * MU, PARAMS)
    dissipation = MembraneDissipation(model.vertices, model.triangles, eta,
                                      factorisation=DenseSolver())
    options = TimeOptions(**{"first_step": 1e-3 * TC, "newton": TIGHT, **options})
    path = integrate(model, dissipation, load, envelope, breakpoints, constraints, options,
                     stops=stops)
    return path, dissipation, (model, load, constraints)


def _gamma(path, dissipation):
    """(times, mean shear strain / (tau/mu0)) of the states."""
    return (np.array([s.time for s in path.steps]),
            np.array([shear_strain(dissipation.strain(s.u)).mean() for s in path.steps]) / STRAIN)


def _hold_release(t):
    return 1.0 if 0 < t <= 6 * TC else 0.0


@pytest.mark.parametrize("scheme, tolerance, measure", [
    ("euler", 1e-5, "displacement"), ("bdf2", 1e-4, "displacement"), ("bdf2", 1e-4, "strain")])
def test_creep_and_recovery_are_the_exponential_of_t_c(scheme, tolerance, measure):
    """t_c fitted to log(1 - gamma) (creep) and log(gamma) (recovery) over 0.2..3 t_c is eta/mu0
    within 1 %, and the curve is the exponential within 1 % of the final strain (the first-order
    scheme needs the tighter tolerance for that), with the local error measured on the
    displacements or on the strains."""
    stops = np.concatenate([np.linspace(0.2, 3, 15), 6 + np.linspace(0.2, 3, 15)]) * TC
    path, dissipation, _ = _run(_hold_release, [0, 6 * TC, 12 * TC], stops=stops, scheme=scheme,
                                tolerance=tolerance, measure=measure)
    t, gamma = _gamma(path, dissipation)
    at = np.isin(t, stops)
    creep, recovery = at & (t < 6 * TC), at & (t > 6 * TC)
    slope_creep = np.polyfit(t[creep], np.log(1 - gamma[creep]), 1)[0]
    top = gamma[np.flatnonzero(t == 6 * TC)[0]]
    slope_recovery = np.polyfit(t[recovery] - 6 * TC, np.log(gamma[recovery] / top), 1)[0]
    assert -1 / slope_creep == pytest.approx(TC, rel=1e-2)
    assert -1 / slope_recovery == pytest.approx(TC, rel=1e-2)
    exact = np.where(t <= 6 * TC, 1 - np.exp(-t / TC), (1 - np.exp(-6)) * np.exp(-(t - 6 * TC) / TC))
    assert np.abs(gamma - exact).max() <= 1e-2


@pytest.mark.parametrize("scheme, order", [("euler", 1), ("bdf2", 2)])
def test_measured_order_of_the_schemes(scheme, order):
    """Constant steps t_c/10 .. t_c/160: the differences of the creep strain at t = t_c between
    successive halvings (the finite-strain solution is not the linear exponential, so differences
    rather than errors) fall with the scheme's order (log-log slope within 0.1)."""
    gammas, steps = [], TC / np.array([10, 20, 40, 80, 160])
    for h in steps:
        path, dissipation, _ = _run(lambda t: float(t > 0), [0, TC], scheme=scheme, fixed=True,
                                    first_step=h)
        gammas.append(_gamma(path, dissipation)[1][-1])
    slope = np.polyfit(np.log(steps[:-1]), np.log(np.abs(np.diff(gammas))), 1)[0]
    assert slope == pytest.approx(order, abs=0.1)
    assert abs(gammas[-1] - (1 - np.exp(-1))) <= 1e-2


def test_local_error_estimates_are_exact_for_the_leading_term():
    """On u = t^2 (backward Euler) and u = t^3 (BDF2) with unequal steps the estimates equal the
    schemes' local errors h^2/2 u'' and h^3 (1+w)^2/(6 w (1+2w)) u'''."""
    times = [0.0, 0.3, 0.5]
    assert local_error(1, times, [np.array([t**2]) for t in times])[0] == pytest.approx(0.2**2)
    times = [0.0, 0.3, 0.5, 0.9]
    h, w = 0.4, 0.4 / 0.2
    expected = h**3 * (1 + w) ** 2 / (6 * w * (1 + 2 * w)) * 6
    assert local_error(2, times, [np.array([t**3]) for t in times])[0] == pytest.approx(expected)


def test_zero_viscosity_reproduces_the_static_path():
    """Without viscosity every state is the static equilibrium at its load (same tolerance)."""
    stops = np.array([0.5, 1.0, 1.5]) * TC
    path, _, (model, load, constraints) = _run(lambda t: (1.0 + t / TC) * (t > 0), [0, 2 * TC],
                                               eta=0.0, stops=stops)
    for state in path.steps[1:]:
        static = solve_load_steps(model, lambda lam: lam * load, [0.0, state.load_factor],
                                  constraints, options=TIGHT).steps[-1].u
        assert np.abs(state.u - static).max() <= 1e-8 * np.abs(static).max()


@pytest.mark.parametrize("scheme", ["euler", "bdf2"])
def test_long_creep_reaches_the_static_equilibrium(scheme):
    """After 200 t_c (exp(-200) is far below round-off; the steps have grown to ~50 t_c) the state
    is the static equilibrium within 1e-8."""
    path, _, (model, load, constraints) = _run(lambda t: float(t > 0), [0, 200 * TC], scheme=scheme)
    static = solve_load_steps(model, lambda lam: lam * load, [0.0, 1.0], constraints,
                              options=TIGHT).steps[-1].u
    assert np.abs(path.steps[-1].u - static).max() <= 1e-8 * np.abs(static).max()


def test_dissipation_is_positive_and_bounds_the_free_energy_decrease():
    """Backward Euler minimises W + h phi - q.u: at constant load the free energy G = W - q.u
    falls by at least the step's h phi = dissipated/2, and every step dissipates (> 0)."""
    path, _, (model, load, _) = _run(lambda t: float(t > 0), [0, 3 * TC], scheme="euler",
                                     tolerance=1e-3)

    def free_energy(u):
        return model.energy(u)["total"] - np.sum(load * u)

    for before, after in zip(path.steps[1:-1], path.steps[2:]):
        assert after.dissipated > 0.0
        decrease = free_energy(before.u) - free_energy(after.u)
        assert decrease >= 0.5 * after.dissipated * (1 - 1e-6)


def test_a_resumed_run_repeats_the_uninterrupted_one():
    path, dissipation, (model, load, constraints) = _run(_hold_release, [0, 6 * TC, 12 * TC])
    half = dataclasses.replace(path, steps=[s for s in path.steps if s.time <= 7 * TC])
    resumed = integrate(model, dissipation, load, _hold_release, [0, 6 * TC, 12 * TC],
                        constraints, TimeOptions(first_step=1e-3 * TC, newton=TIGHT), resume=half)
    assert [s.time for s in resumed.steps] == [s.time for s in path.steps]
    assert np.array_equal(resumed.steps[-1].u, path.steps[-1].u)


def test_bad_options():
    with pytest.raises(ValueError, match="scheme"):
        TimeOptions(first_step=1.0, scheme="rk4")
    with pytest.raises(ValueError, match="time_tolerance"):
        TimeOptions(first_step=1.0, tolerance=0.0)
    with pytest.raises(ValueError, match="error_measure"):
        TimeOptions(first_step=1.0, measure="energy")
    with pytest.raises(ValueError, match="breakpoints"):
        _run(lambda t: float(t > 0), [0.0, 0.0])
