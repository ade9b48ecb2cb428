"""Pseudo-arclength continuation of R(u, λ) = 0 through limit points and bifurcations (Keller
1977; Seydel, *Practical Bifurcation and Stability Analysis*, 3rd ed. 2010, §4.5 and §5.3).

Problem-agnostic: a :class:`System` gives the residual R (n), the parameter derivative R_λ and the
tangent J = ∂R/∂u (a dense matrix, or the action v ↦ J v and a solve); the path y = (u, λ) is
advanced by the predictor y + σ t along the unit tangent t and the corrector

    R(y) = 0,   tᵀ (y − y₀) = σ,

Newton on the bordered system [[J, R_λ], [tᵀ]] (regular at a limit point, where J is singular).
The new tangent solves [[J, R_λ], [t₀ᵀ]] t = [0, 1], normalised, so that it keeps its
orientation through a limit point. The step σ grows ×1.5 after an easy corrector (≤ 3
iterations), halves after a failed one.

Stability: J is positive definite on a stable branch (J = K − L for the coupled problem, K the
shell tangent, L the load stiffness). At every converged state the system's cheap test function
ψ (:meth:`System.test`; by default sign(det J)·min|eig J|, continuous, zero where J is singular)
is evaluated; where its sign differs from the previous state's (and at the start) the inertia —
the number of eigenvalues of J with negative real part (:meth:`System.inertia`) — is counted.
A critical point is reported only when two converged states bracket a change of that count
(a sign change of ψ alone, e.g. of an indicator that passes through infinity, reports nothing).
It is located by the Illinois variant of regula falsi on ψ(σ) along the path from the first of
the two (each trial a corrector solve), or by bisection on the count where ψ keeps its sign; it
is a limit point if the tangent's λ-component changed sign between the two states (the path
turns in λ), a bifurcation otherwise. At a bifurcation the path may switch to the crossing
branch along the critical mode φ (J φ = 0): its tangent is (φ, 0) made orthogonal to the old
one (exact for a pitchfork, where the new branch is perpendicular). Eigenvalue pairs crossing
the imaginary axis (flutter, a Hopf point) are not located: they change the count by two and
leave det J's sign, so they are reported as such with the bracket only.

A continuation is resumable: :class:`PathState` (point, tangent, step length, branch, count,
test value) is a plain dataclass that round-trips through JSON, and :func:`follow` from it
takes the same path; the critical points found before it round-trip too
(:meth:`Critical.to_dict`) and are handed back to :func:`follow` (`critical`).
"""
from __future__ import annotations

import dataclasses
import json
from collections.abc import Callable

import numpy as np

GROW, SHRINK, EASY = 1.5, 0.5, 3   # step length factors; corrector iterations of an easy step


class ContinuationError(RuntimeError):
    """The corrector failed at the smallest step length; `state`: the last converged
    :class:`PathState` (from which a resumed run would continue)."""

    def __init__(self, message: str, state=None):
        super().__init__(message)
        self.state = state


class StepFailure(ArithmeticError):
    """Raised by a :class:`System` that cannot evaluate at a point (e.g. a nonlinear inner
    solve failed): the corrector fails there and the step is shortened."""


class System:
    """R(u, λ) = 0 for the continuation; subclasses give :meth:`residual`,
    :meth:`parameter_derivative` and :meth:`jacobian` (a dense matrix), or override
    :meth:`solve_bordered`, :meth:`test`, :meth:`inertia` and :meth:`mode` for a matrix-free
    tangent. :meth:`accept` is called at every converged state."""

    def accept(self, u, lam) -> None:
        """A converged state of the path (default: nothing to do)."""

    def converged(self, y, delta, tol: float) -> bool:
        """Whether the corrector's iterate y (u, λ) after its correction δ is converged:
        ‖δ‖ ≤ tol (1 + ‖y‖) (a problem may use its own test instead)."""
        return bool(np.linalg.norm(delta) <= tol * (1.0 + np.linalg.norm(y)))

    def residual(self, u, lam) -> np.ndarray:
        raise NotImplementedError

    def parameter_derivative(self, u, lam) -> np.ndarray:
        raise NotImplementedError

    def jacobian(self, u, lam) -> np.ndarray:
        raise NotImplementedError

    def solve_bordered(self, u, lam, row, rhs) -> np.ndarray:
        """The solution (n + 1) of [[J, R_λ], [rowᵀ]] z = rhs at (u, λ)."""
        n = len(u)
        A = np.zeros((n + 1, n + 1))
        A[:n, :n] = self.jacobian(u, lam)
        A[:n, n] = self.parameter_derivative(u, lam)
        A[n] = row
        return np.linalg.solve(A, rhs)

    def test(self, u, lam) -> float:
        """ψ = sign(det J) · min_i abs(μ_i), μ_i the eigenvalues of J: continuous along the path,
        zero where J is singular."""
        J = self.jacobian(u, lam)
        sign, _ = np.linalg.slogdet(J)
        return float(sign * np.min(np.abs(np.linalg.eigvals(J))))

    def inertia(self, u, lam) -> int:
        """The number of eigenvalues of J with negative real part."""
        return int(np.sum(np.linalg.eigvals(self.jacobian(u, lam)).real < 0))

    def mode(self, u, lam) -> tuple[complex, np.ndarray]:
        """The eigenvalue of J of smallest modulus and its unit eigenvector (the critical mode
        at a critical point)."""
        values, vectors = np.linalg.eig(self.jacobian(u, lam))
        k = int(np.argmin(np.abs(values)))
        v = np.real_if_close(vectors[:, k])
        return complex(values[k]), np.real(v) / np.linalg.norm(np.real(v))


@dataclasses.dataclass
class PathState:
    """A converged point of the path and how to go on from it: u, λ, the unit tangent (n + 1),
    the next step length, the branch (0 the first; +1 at each switch), the inertia count
    (None if not counted), the test value ψ and the arclength s travelled."""

    u: list
    lam: float
    tangent: list
    step: float
    branch: int = 0
    count: int | None = None
    test: float = float("nan")
    s: float = 0.0

    def __post_init__(self):
        self.u = [float(v) for v in np.ravel(self.u)]
        self.tangent = [float(v) for v in np.ravel(self.tangent)]
        self.lam, self.step, self.s = float(self.lam), float(self.step), float(self.s)
        self.test = float(self.test)

    @property
    def y(self) -> np.ndarray:
        return np.array([*self.u, self.lam])

    def to_json(self) -> str:
        return json.dumps(dataclasses.asdict(self))

    @classmethod
    def from_json(cls, text: str) -> "PathState":
        return cls(**json.loads(text))


@dataclasses.dataclass
class Critical:
    """A critical point bracketed by two converged states: `kind` ("limit point",
    "bifurcation" or "complex pair"), the located λ and u, the eigenvalue of J nearest zero and
    its mode there, the bracketing parameters and counts, the branch it was found on and that
    branch's tangent at the first bracketing state."""

    kind: str
    lam: float
    u: np.ndarray
    eigenvalue: complex
    mode: np.ndarray
    bracket: tuple
    counts: tuple
    branch: int
    tangent: np.ndarray

    def to_dict(self) -> dict:
        """The JSON-ready form (arrays as lists, the eigenvalue as [re, im])."""
        out = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        out.update(u=np.asarray(self.u, dtype=float).tolist(),
                   mode=np.asarray(self.mode, dtype=float).tolist(),
                   tangent=np.asarray(self.tangent, dtype=float).tolist(),
                   eigenvalue=[self.eigenvalue.real, self.eigenvalue.imag],
                   bracket=list(self.bracket), counts=list(self.counts))
        return out

    @classmethod
    def from_dict(cls, data: dict) -> "Critical":
        """The inverse of :meth:`to_dict`."""
        re, im = data["eigenvalue"]
        return cls(str(data["kind"]), float(data["lam"]), np.array(data["u"], dtype=float),
                   complex(re, im), np.array(data["mode"], dtype=float), tuple(data["bracket"]),
                   tuple(data["counts"]), int(data["branch"]),
                   np.array(data["tangent"], dtype=float))


@dataclasses.dataclass
class Path:
    """The converged states of :func:`follow` (the start first), the critical points found,
    and the inertia counts made."""

    states: list
    critical: list
    inertia_evaluations: int = 0


def start(system: System, u, lam, step: float, direction: float = 1.0) -> PathState:
    """The PathState at a solution (u, λ) (R(u, λ) = 0 to the caller's accuracy), its tangent
    the one with λ-component of the sign of `direction`: J u̇ = −R_λ, t = (u̇, 1)/‖·‖."""
    u = np.asarray(u, dtype=float)
    n = len(u)
    row = np.zeros(n + 1)
    row[n] = 1.0
    rhs = np.zeros(n + 1)
    rhs[n] = 1.0
    t = system.solve_bordered(u, lam, row, rhs)
    return PathState(u, lam, np.sign(direction) * t / np.linalg.norm(t), step)


def correct(system: System, y0, t, sigma: float, *, tol: float, max_iterations: int):
    """Newton on R(y) = 0, tᵀ(y − y₀) = σ from the predictor y₀ + σ t (module docstring):
    (y, iterations), or None if it did not converge within `max_iterations`."""
    y = y0 + sigma * t
    n = len(y) - 1
    for k in range(1, max_iterations + 1):
        try:
            r = system.residual(y[:n], y[n])
            rhs = -np.append(r, t @ (y - y0) - sigma)
            delta = system.solve_bordered(y[:n], y[n], t, rhs)
        except (np.linalg.LinAlgError, ArithmeticError):  # StepFailure among them
            return None
        y = y + delta
        if not np.all(np.isfinite(y)):
            return None
        try:
            if system.converged(y, delta, tol):
                return y, k
        except (np.linalg.LinAlgError, ArithmeticError):
            return None
    return None


def _tangent(system: System, y, t0) -> np.ndarray:
    """The unit tangent at y oriented by t₀: [[J, R_λ], [t₀ᵀ]] t = [0, 1]."""
    n = len(y) - 1
    rhs = np.zeros(n + 1)
    rhs[n] = 1.0
    t = system.solve_bordered(y[:n], y[n], t0, rhs)
    return t / np.linalg.norm(t)


def _advance(system, state: PathState, sigma: float, options: dict) -> PathState | None:
    """The converged state at arclength σ from `state` (its tangent the secant's reference),
    with its test value; None if the corrector fails."""
    t = np.array(state.tangent)
    solved = correct(system, state.y, t, sigma, tol=options["tol"],
                     max_iterations=options["max_iterations"])
    if solved is None:
        return None
    y, iterations = solved
    n = len(y) - 1
    system.accept(y[:n], y[n])
    grown = GROW if iterations <= EASY else 1.0
    step = min(options["max_step"], state.step * grown)
    return PathState(y[:n], y[n], _tangent(system, y, t), step, state.branch, None,
                    system.test(y[:n], y[n]), state.s + sigma)


def follow(system: System, state: PathState, *, lam_stop: float | None = None,
           max_steps: int = 100, max_step: float | None = None, min_step: float = 1e-8,
           tol: float = 1e-10, max_iterations: int = 8, switch: bool = False,
           locate_tol: float = 1e-12, on_state: Callable | None = None,
           critical: list | None = None) -> Path:
    """Follow the path from `state` for up to `max_steps` converged states, or until λ passes
    `lam_stop` (then the last state is the one at λ = lam_stop exactly), monitoring the
    stability (module docstring). With `switch`, at the first bifurcation the path continues
    on the crossing branch (along +φ). `on_state(state)` after each converged state (a
    :class:`PathState`, e.g. to checkpoint it). `critical`: the list of the critical points
    found before `state` (a resumed path's); it is the Path's own list, so the caller sees each
    new one when its state is passed to `on_state`. Raises :class:`ContinuationError` when the
    corrector fails at `min_step`."""
    options = dict(tol=tol, max_iterations=max_iterations,
                   max_step=state.step if max_step is None else max_step)
    path = Path([state], [] if critical is None else critical)
    if state.count is None:
        state.test = system.test(np.array(state.u), state.lam)
        state.count = system.inertia(np.array(state.u), state.lam)
        path.inertia_evaluations += 1
    while len(path.states) <= max_steps:
        new = _advance(system, state, state.step, options)
        if new is None:
            if state.step * SHRINK < min_step:
                raise ContinuationError(f"no converged state within σ = {state.step:.3g} "
                                        f"of λ = {state.lam:.9g}", state)
            state.step *= SHRINK
            continue
        done = lam_stop is not None and (new.lam - lam_stop) * (state.lam - lam_stop) <= 0 \
            and new.lam != state.lam
        if done:
            new = _land(system, state, lam_stop, options)
        _count(system, state, new, path)
        if new.count != state.count:
            critical = locate(system, state, new, locate_tol, options)
            path.critical.append(critical)
            if switch and critical.kind == "bifurcation":
                new = switch_branch(system, critical, state.step, options)
                _count(system, None, new, path)
        path.states.append(new)
        if on_state is not None:
            on_state(new)
        state = new
        if done:
            break
    return path


def _count(system, previous: PathState | None, new: PathState, path: Path) -> None:
    """The inertia of `new`: counted where ψ changed sign from `previous` (or without one),
    else carried over."""
    if previous is None or np.sign(new.test) != np.sign(previous.test):
        new.count = system.inertia(np.array(new.u), new.lam)
        path.inertia_evaluations += 1
    else:
        new.count = previous.count


def _land(system, state: PathState, lam_stop: float, options) -> PathState:
    """The state at λ = lam_stop: Newton on R = 0 with the row e_λ from the path's secant
    interpolation between `state` and the λ-crossing."""
    n = len(state.u)
    t = np.array(state.tangent)
    y = state.y + (lam_stop - state.lam) / t[n] * t
    e = np.zeros(n + 1)
    e[n] = 1.0
    for _ in range(options["max_iterations"]):
        rhs = -np.append(system.residual(y[:n], lam_stop), 0.0)
        delta = system.solve_bordered(y[:n], lam_stop, e, rhs)
        y = y + delta
        if system.converged(y, delta, options["tol"]):
            break
    else:
        raise ContinuationError(f"no converged state at λ = {lam_stop:.9g}", state)
    sigma = float(t @ (y - state.y))
    system.accept(y[:n], lam_stop)
    return PathState(y[:n], lam_stop, _tangent(system, y, t), state.step, state.branch, None,
                     system.test(y[:n], lam_stop), state.s + sigma)


def locate(system: System, a: PathState, b: PathState, tol: float, options) -> Critical:
    """The critical point between the converged states `a` and `b` whose counts differ
    (module docstring): regula falsi (Illinois) on ψ along the arclength from `a`, or bisection
    on the count where ψ keeps its sign; the kind from the tangents' λ-components."""
    t = np.array(a.tangent)
    lo, hi = 0.0, float(t @ (b.y - a.y))
    f_lo, f_hi = a.test, b.test
    sign_change = np.sign(f_lo) != np.sign(f_hi)
    y, side = b.y, 0
    for _ in range(100):
        if hi - lo <= tol * max(1.0, hi):
            break
        sigma = (lo * f_hi - hi * f_lo) / (f_hi - f_lo) if sign_change else 0.5 * (lo + hi)
        solved = correct(system, a.y, t, sigma, tol=options["tol"],
                         max_iterations=options["max_iterations"])
        if solved is None:
            break
        y = solved[0]
        n = len(y) - 1
        if not sign_change:
            lo, hi = (sigma, hi) if system.inertia(y[:n], y[n]) == a.count else (lo, sigma)
            continue
        f = system.test(y[:n], y[n])
        if f == 0.0:
            break
        if np.sign(f) == np.sign(f_lo):  # Illinois: halve the end kept twice in a row
            lo, f_lo, f_hi = sigma, f, f_hi * (0.5 if side == 1 else 1.0)
            side = 1
        else:
            hi, f_hi, f_lo = sigma, f, f_lo * (0.5 if side == -1 else 1.0)
            side = -1
    n = len(y) - 1
    value, mode = system.mode(y[:n], y[n])
    kind = ("complex pair" if not sign_change else
            "limit point" if a.tangent[n] * b.tangent[n] < 0 else "bifurcation")
    return Critical(kind, float(y[n]), y[:n].copy(), value, mode, (a.lam, b.lam),
                    (a.count, b.count), a.branch, t)


def switch_branch(system: System, critical: Critical, sigma: float, options) -> PathState:
    """The first converged state on the branch crossing at the bifurcation `critical`, σ along
    the tangent (φ, 0) made orthogonal to the old path's (module docstring)."""
    n = len(critical.u)
    y = np.append(critical.u, critical.lam)
    old = critical.tangent
    t = np.append(critical.mode, 0.0)
    t = t - (t @ old) * old
    t /= np.linalg.norm(t)
    for _ in range(20):
        solved = correct(system, y, t, sigma, tol=options["tol"],
                         max_iterations=options["max_iterations"])
        if solved is not None:
            break
        sigma *= SHRINK
    else:
        raise ContinuationError(f"no state on the crossing branch at λ = {critical.lam:.9g}")
    z = solved[0]
    system.accept(z[:n], z[n])
    return PathState(z[:n], z[n], _tangent(system, z, t), sigma, critical.branch + 1, None,
                     system.test(z[:n], z[n]), 0.0)
