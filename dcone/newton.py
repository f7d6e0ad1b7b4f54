"""A sparse Newton minimiser with inertia-controlled shifts, a line search and
saddle escape, shared by the lattice and the FEM models.

The objective is a callable ``fun(x, order)`` returning ``(f, g)`` for
``order=1`` and ``(f, g, H)`` for ``order=2`` (H sparse symmetric); for
``order=0`` it may return f alone (where the energy costs less without its
gradient: the line search's later trials and the saddle escape ask for it) or
``(f, g)``. Each step solves ``(H + mu I) p = -g`` with the smallest shift
``mu`` (from 0 upwards) that makes the matrix positive definite -- detected
from the inertia of the factorisation -- then backtracks along ``p`` (Armijo),
with every component of the step capped at ``max_step``. At
``||g||_inf <= gtol`` it computes the lowest Hessian eigenvalues; a negative
one (below ``-eig_tol``) means a saddle, which it leaves along the eigenvector
and then descends again (a saddle shallower than the energy resolves counts as
converged, said in the message). Full Newton steps parallel to the previous
one are extended while the energy falls (``slide``). After each Newton step,
chord steps reuse its factorisation while they descend.

:func:`newton_minimize` is a short driver over these steps, each a method of
the run's state (:class:`_NewtonRun`); its settings are a
:class:`NewtonOptions`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Literal

import numpy as np
from scipy.optimize import OptimizeResult

from dcone.linalg import (
    NotPositiveDefinite,
    SingularFactorization,
    SymmetricSolver,
    check_precision,
    definite_factorization,
    shift_invert_eigenvalues,
)

STATUS_MESSAGES = {
    0: "converged: ||g||_inf <= gtol at a minimum",
    1: "iteration limit reached",
    2: "non-finite energy or gradient",
    3: "line search cannot descend",
    4: "singular factorisation",
    5: "stopped by callback",
    6: "converged to a saddle point that could not be escaped",
}


# relative resolution of an energy summed over many element terms: below it the
# Newton line search compares gradients, not energies (see the line search)
RESOLUTION = 1e-8
# successive Newton steps this parallel (cosine) count as one slide (see ``slide``)
SLIDE_COS = 0.99
MAX_SLIDE = 64.0  # and extended at most this many times
# a single-precision Newton step is refined (against the double-precision
# tangent) until its residual is at most FORCING ||g|| (an inexact Newton step),
# with at most MAX_REFINE corrections; if it cannot get there the minimiser goes
# on in double precision. The d-cones' float32 steps had residuals up to
# ~3e-2 ||g||: at 1e-2 a late step of the paper lattice failed the test, at 0.1
# none did
FORCING = 0.1
MAX_REFINE = 3


@dataclasses.dataclass(frozen=True, kw_only=True)
class NewtonOptions:
    """Settings of :func:`newton_minimize` (each also accepted by keyword there).

    Parameters
    ----------
    gtol : float
        Stop when the max-norm of the gradient is at most this.
    maxiter : int
        Newton iterations (each one Hessian evaluation and >= 1 factorisation;
        a saddle escape counts as one).
    max_step : float
        Cap on every component of a step (a trust region in the max-norm).
    backend : str
        Factorisation backend (see :func:`dcone.linalg.factorize`); ignored
        when a ``solver`` is given.
    eig_check : bool
        At convergence compute the ``n_eig`` lowest Hessian eigenvalues and
        escape saddles.
    n_eig : int
        Eigenvalues the minimum check computes.
    eig_tol : float
        An eigenvalue below ``-eig_tol`` counts as negative. Also the check's
        first shift (not below 1e-14 of the largest diagonal entry): H +
        eig_tol I positive definite is the test.
    max_escapes : int
        Saddle escapes tried in a row without progress before giving up
        (status 6): a saddle found at an energy not below the previous one's by
        the energy's resolution (``RESOLUTION`` |f|) counts, one found lower
        resets the count. A slow slide through flat regions can meet a new,
        lower saddle after each escape (the full-sheet Argyris d-cone at mesh 3
        met five); a saddle the descent returns to does not get lower.
        ``maxiter`` bounds the whole.
    max_chord : int
        After each Newton step, up to this many chord steps that reuse its
        factorisation, each backtracked (step 1, 1/2, 1/4) to the Armijo
        condition; the first that cannot descend ends them (0 disables them).
        A chord step costs a solve and one to three gradients, no
        factorisation.
    chord_memory : int
        Secant pairs (s, y) of the Newton step and the chord steps after it
        kept to correct the factorised Hessian (L-BFGS two-loop recursion with
        the factorisation as the initial inverse; 0: plain chord steps). In the
        slow tail along the d-cone's soft, anharmonic modes the Hessian at the
        last Newton point is wrong exactly along the directions just travelled,
        which is what the pairs measure.
    gtol_floor : float
        Raise ``gtol`` to at least ``gtol_floor`` times the gradient's round-off
        floor at the start, eps || |H| |x| ||_inf (the size of the internal
        forces that cancel at equilibrium), from the first Hessian; 0: off.
        Without it a start already nearly in balance can ask for a force the
        arithmetic cannot resolve (an Argyris plate: floor 2.7e-12, asked
        1e-14, 200 zero-length line-search steps).
    slide : bool
        When a full Newton step is parallel to the previous one (cosine above
        ``SLIDE_COS``), extend it -- 2, 4, 8 ... times, within ``max_step`` --
        while the energy keeps falling. The fold of the paper's lattice d-cone
        slides to its equilibrium azimuth along a soft valley that softens
        ahead, where successive Newton steps keep one direction and about one
        length, each going a fraction of the way (65 -> 48 Newton steps there).
    first_shift : float
        Shift (relative to the largest diagonal entry of H) tried first when
        the previous step needed none, and at the first step; 0: the unshifted
        Hessian first. For a Hessian with an exact zero mode pass a small one
        (the lattice d-cone: 1e-8, its rigid rotation about the axis): there an
        unshifted Cholesky succeeds or fails on round-off alone, and a failed
        attempt costs a full factorisation.
    shift_scaling : {"identity", "diagonal"}
        What a shift mu adds: mu I ("identity"), or mu W with W = diag(|H_ii|) /
        max |H_ii| ("diagonal": a Levenberg-Marquardt shift scaled per unknown,
        Moré 1978), for unknowns of different units -- an Argyris plate's
        values, slopes and second derivatives, whose diagonal entries span
        ~1e17 on a graded mesh, where mu I swamps the small ones and turns the
        step into a steepest-descent step along them. The minimum check then
        solves H v = lambda W v: the same signs (Sylvester's law of inertia),
        eigenvalues and ``eig_tol`` relative to each unknown's own stiffness.
    factor_precision : {"double", "single"}
        Precision of the Newton steps' factorisations (and so of the chord
        steps' solves). "single": float32 PARDISO (half the factor's memory
        traffic), each Newton step refined against the double-precision H to a
        residual of FORCING ||g|| (:func:`_refined_step`); where that fails
        (cond(H + mu I) near 1 / 6e-8) the minimiser goes on in double precision
        for the rest of the call (``factor_precision`` in the result says which
        it ended in), as it does when no shift gives a float32 Cholesky at all
        or a float32 solve comes out non-finite.
        The minimum check, and the raised-shift LDL^T of a step that could not
        descend, are always double precision. A shift below float32's
        resolution of a diagonal entry (~6e-8 of it: ``first_shift`` 1e-8 or
        the plate's 1e-14) leaves that entry unchanged in the float32 matrix;
        its rounding perturbs a zero mode by as much, which serves the same
        purpose. Backends other than PARDISO factorise in double precision
        either way.
    """

    gtol: float = 1e-8
    maxiter: int = 200
    max_step: float = np.inf
    backend: str = "auto"
    eig_check: bool = True
    n_eig: int = 4
    eig_tol: float = 1e-10
    max_escapes: int = 5
    max_chord: int = 50
    chord_memory: int = 20
    gtol_floor: float = 0.0
    slide: bool = True
    first_shift: float = 0.0
    shift_scaling: Literal["identity", "diagonal"] = "identity"
    factor_precision: Literal["double", "single"] = "double"

    def __post_init__(self):
        check_precision(self.factor_precision, "factor_precision")
        if self.shift_scaling not in ("identity", "diagonal"):
            raise ValueError(f"shift_scaling = {self.shift_scaling!r} must be "
                             f"'identity' or 'diagonal'")


_OPTION_NAMES = frozenset(field.name for field in dataclasses.fields(NewtonOptions))


class _Stop(Exception):
    """Ends a run: raised by a step with the result's status and message detail."""

    def __init__(self, status: int, detail: str = ""):
        super().__init__(status, detail)
        self.status = status
        self.detail = detail


def _finite(val, grad) -> bool:
    return bool(np.isfinite(val) and np.all(np.isfinite(grad)))


def _evaluate(fun, x, order):
    """``fun(x, order)`` as ``(f, g)``; g is None where ``order=0`` gave f alone."""
    r = fun(x, order)
    if isinstance(r, tuple):
        return r[0], r[1]
    return r, None


def _shift_search(solver, H, mu, grow, diag_scale, precision, weights=None):
    """The first ``mu, grow mu, ...`` at which ``H + mu W`` has a Cholesky factor
    (W = diag(``weights``), or the identity).

    Returns ``(factorization or None, mu, attempts)``; None when no shift up to
    1e12 of the diagonal scale made it positive definite.
    """
    attempts = 0
    while mu < 1e12 * diag_scale:
        attempts += 1
        try:
            return solver.factorize(H, require_pd=True, shift=_scaled(mu, weights),
                                    precision=precision), mu, attempts
        except (NotPositiveDefinite, SingularFactorization):
            mu = max(grow * mu, 1e-8 * diag_scale)
    return None, mu, attempts


def _scaled(mu: float, weights):
    """The diagonal shift mu W: a number (W = I) or an (n,) array."""
    return mu if weights is None else mu * weights


def _refined_step(H, mu, g, p, fac):
    """Iterative refinement of a single-precision Newton step ``p``.

    ``mu`` is the shift, a number or an (n,) diagonal (:func:`_scaled`). The
    residual ``r = (H + mu I) p + g`` is formed in double precision and
    corrected with the single-precision factor, ``p <- p - fac.solve(r)``, until
    ||r||_2 <= FORCING ||g||_2 (an inexact Newton step: locally linear
    convergence at rate ~FORCING where the exact step converges quadratically;
    the chord steps after it take up the rest) or MAX_REFINE corrections were
    made or the residual stopped falling. The float32 factor's relative error
    is ~6e-8 cond(H + mu I), but its residual stays small, so a step is usually
    taken as it is. The step is a descent direction either way (the float32
    factor is that of a positive definite matrix).

    Returns ``(p, corrections, ok)``.
    """
    target = FORCING * float(np.linalg.norm(g))
    r = H @ p + mu * p + g
    res = float(np.linalg.norm(r))
    done = 0
    while res > target and done < MAX_REFINE:
        q = p - fac.solve(r)
        rq = H @ q + mu * q + g
        rq_norm = float(np.linalg.norm(rq))
        done += 1
        if not rq_norm < res:
            break  # the factor is too inexact for this matrix
        p, r, res = q, rq, rq_norm
    return p, done, res <= target


def newton_minimize(
    fun: Callable,
    x0: np.ndarray,
    options: NewtonOptions | None = None,
    *,
    solver: SymmetricSolver | None = None,
    callback: Callable | None = None,
    factorization=None,
    **overrides,
) -> OptimizeResult:
    """Minimise ``fun`` by a shifted Newton method.

    Parameters
    ----------
    fun : callable
        ``fun(x, order)`` -> ``(f, g)`` or ``(f, g, H)``; x, g of shape (n,),
        H a sparse (n, n) symmetric matrix.
    x0 : (n,) array
        Start.
    options : NewtonOptions, optional
        The settings; default ``NewtonOptions()``.
    solver : SymmetricSolver, optional
        Factorisation workspace to use (and keep): a caller minimising a
        sequence of problems on one sparsity pattern passes the same one, so
        the symbolic analysis is done once (``backend`` is then ignored).
    callback : callable, optional
        ``callback(info)`` after each Newton step with a dict (``iteration``,
        ``energy``, ``gradient_norm``, ``shift``, ``step``, ``alpha``, ``x``);
        returning True stops.
    factorization : dcone.linalg.Factorization, optional
        A factorised Hessian of a nearby problem -- the previous outer pass's,
        from ``solver``, at the same unknowns -- to take chord steps on before
        the first Newton step (as after a Newton step, fresh secant pairs). A
        pass that only re-tunes a parameter (a push height, a rim strength)
        then often needs no new factorisation; a stale one that cannot descend
        costs a gradient, a solve and up to three trial evaluations. Pass it
        only for a small change: after larger ones (the d-cone's early passes)
        the stale Hessian's soft directions took a thin sheet into another
        minimum, where a fresh shifted Newton step did not.
    **overrides
        Any :class:`NewtonOptions` field by keyword (``gtol=1e-10``, ...),
        replacing the one of ``options``.

    Returns
    -------
    OptimizeResult
        ``x``, ``fun``, ``jac``, ``success``, ``status``, ``message``, ``nit``,
        ``nfev``, ``njev``, ``nhev``, ``nfact``, ``nchord`` (chord steps),
        ``nslide`` (Newton steps extended by ``slide``),
        ``gradient_norm``, ``factorization`` (the last Newton step's, or the
        one given; for the next problem's ``factorization``),
        ``lowest_eigenvalues`` (or None), ``escapes``, ``backend``,
        ``factor_precision`` (the mode at the end: the one asked, or "double"
        after a fallback; each factorisation's own is its ``precision``),
        ``nrefine`` (refinement corrections of single-precision Newton steps).

    Raises
    ------
    TypeError
        For a keyword that is no :class:`NewtonOptions` field.
    ValueError
        For a ``factor_precision`` other than "double" or "single".
    """
    opts = _merge_options(options, overrides)
    run = _NewtonRun(fun, x0, opts, solver, callback, factorization)
    try:
        run.chord_steps_on_given_factorization()
        while run.it < opts.maxiter:
            run.iteration()
        status, detail = run.iteration_limit()
    except _Stop as stop:
        status, detail = stop.status, stop.detail
    return run.result(status, detail)


def _merge_options(options: NewtonOptions | None, overrides: dict) -> NewtonOptions:
    """``options`` (default ``NewtonOptions()``) with the keyword ``overrides`` applied."""
    unknown = sorted(set(overrides) - _OPTION_NAMES)
    if unknown:
        raise TypeError(f"newton_minimize() got an unexpected keyword argument {unknown[0]!r}")
    base = NewtonOptions() if options is None else options
    return dataclasses.replace(base, **overrides) if overrides else base


class _NewtonRun:
    """The state of one :func:`newton_minimize` call and its steps.

    Every step reads and updates the current point (``x``, ``f``, ``g``), the
    factorisation ``fac`` and the counters, and raises :class:`_Stop` where
    the run ends.
    """

    def __init__(self, fun, x0, opts: NewtonOptions, solver, callback, factorization):
        self.fun = fun
        self.opts = opts
        self.callback = callback
        self.x = np.array(x0, dtype=float)
        self.n = self.x.size
        self.f = np.nan
        self.g = np.full(self.n, np.nan)
        self.gnorm = np.nan  # ||g||_inf at the last Newton point
        self.diag_max = 0.0  # its Hessian's largest |diagonal entry|: shifts are relative to it
        self.weights = None  # the shift's diagonal W / max (shift_scaling "diagonal"), else I
        self.gtol = opts.gtol  # raised by ``gtol_floor`` at the first Newton point
        self.precision = opts.factor_precision  # "double" after a fallback
        self.solver = SymmetricSolver(opts.backend) if solver is None else solver
        self.fac = factorization
        self.backend = None if factorization is None else factorization.backend
        self.chorded = False  # the chord steps on ``factorization`` reached gtol
        self.it = 0
        self.nfev = self.njev = self.nhev = self.nfact = 0
        self.nchord = self.nslide = self.nrefine = 0
        self.mu_last = 0.0  # the last Newton step's shift
        self.p_prev = None  # and its direction
        self.eigvals = None
        self.escapes = 0
        self.stalled = 0  # escapes since the last saddle found lower than the one before
        self.f_saddle = None  # energy at the last saddle found

    # -- the driver's steps ------------------------------------------------------

    def chord_steps_on_given_factorization(self):
        """Chord steps on the ``factorization`` passed in, before any Hessian."""
        if self.fac is None or not self.opts.max_chord:
            return
        self.f, self.g = self.fun(self.x, 1)
        self.nfev += 1
        self.njev += 1
        if _finite(self.f, self.g):
            self._chord_steps(self.f, self.g, SecantPairs(self.opts.chord_memory))
            self.chorded = bool(self.n) and float(np.max(np.abs(self.g))) <= self.gtol

    def iteration(self):
        """One iteration: the minimum check at a stationary point, else a Newton step.

        A Newton step is the shifted factorisation, the line search (raising
        the shift until a step descends), the move (extended by a slide), the
        callback and the chord steps on the step's factorisation.
        """
        if self.chorded and not self.opts.eig_check:
            raise _Stop(0)  # converged on the given factorisation, without a Hessian
        H = self.newton_point()
        if self.gnorm <= self.gtol:
            hessian = [H]
            del H  # the check lets go of it once factorised
            self.minimum_check(hessian)
            return
        mu, p = self.shifted_newton_step(H)
        mu, p, alpha, (xt, ft, gt) = self.line_search(H, mu, p)
        step, ft, gt = self.move(mu, p, alpha, xt, ft, gt)
        if self.callback is not None and self.callback(self._info(mu, alpha, step, ft, gt)):
            self.f, self.g = ft, gt
            raise _Stop(5)
        pairs = SecantPairs(self.opts.chord_memory if self.opts.max_chord else 0)  # 0: plain
        pairs.push(step, gt - self.g)
        self._chord_steps(ft, gt, pairs)

    def iteration_limit(self):
        """The gradient at the last point after ``maxiter`` iterations; ``(status, detail)``."""
        self.f, self.g = self.fun(self.x, 1)
        self.nfev += 1
        self.njev += 1
        return 1, f" ({self.opts.maxiter} iterations)"

    def newton_point(self):
        """Energy, gradient and Hessian at x (and the tolerance floor at the first)."""
        self.f, self.g, H = self.fun(self.x, 2)
        self.nfev += 1
        self.njev += 1
        self.nhev += 1
        if not _finite(self.f, self.g):
            raise _Stop(2, f" at iteration {self.it}")
        self.gnorm = float(np.max(np.abs(self.g))) if self.n else 0.0
        diag = np.abs(H.diagonal())
        self.diag_max = float(np.max(diag, initial=0.0))
        if self.opts.shift_scaling == "diagonal" and self.diag_max > 0:
            # an unknown without stiffness of its own keeps a shift of 1e-30 of the largest
            self.weights = np.maximum(diag / self.diag_max, 1e-30)
        if self.it == 0 and self.opts.gtol_floor > 0 and self.n:
            floor = float(np.max(abs(H) @ np.abs(self.x))) * np.finfo(float).eps
            self.gtol = max(self.gtol, self.opts.gtol_floor * floor)
        return H

    def minimum_check(self, hessian: list):
        """At ||g|| <= gtol: stop at a minimum, else leave the saddle (an iteration).

        ``hessian`` holds the Hessian, the only reference to it: it is taken out
        and let go of once factorised, so that the Lanczos iteration holds the
        factor alone (the Hessian's values are 0.9 kB a vertex of a large
        lattice, at the peak of the solve's memory).
        """
        o = self.opts
        if not o.eig_check:
            raise _Stop(0)
        self.fac = None  # the check factorises in the workspace, replacing it
        # a first shift below the soft modes keeps their shift-invert images
        # apart; not below 1e-14 of the diagonal, where a zero mode's Cholesky
        # fails on round-off
        check_shift = max(o.eig_tol, 1e-14 * self.diag_max) or 1e-8
        try:
            fac, s = definite_factorization(hessian.pop(), check_shift, self.solver,
                                            weights=self.weights)
            self.eigvals, eigvecs = shift_invert_eigenvalues(fac, self.n, s, o.n_eig,
                                                             check_shift, weights=self.weights)
            del fac
        except (SingularFactorization, np.linalg.LinAlgError, RuntimeError) as exc:
            raise _Stop(4, f" in the eigenvalue check: {exc}") from exc
        self.nfact += 1
        lam = self.eigvals[0]
        if lam >= -o.eig_tol:
            raise _Stop(0)
        lower = self.f_saddle is not None and self.f < self.f_saddle - RESOLUTION * abs(self.f)
        self.stalled = 0 if lower else self.stalled + 1
        self.f_saddle = self.f
        if self.stalled > o.max_escapes:
            raise _Stop(6, f" (lowest eigenvalue {lam:.3e} after {self.escapes} escapes)")
        moved = self._escape(lam, eigvecs[:, 0])
        self.escapes += 1
        self.it += 1
        if not moved:
            raise _Stop(0, f" to within the energy's resolution (lowest eigenvalue {lam:.3e}, "
                           f"but no descent of {RESOLUTION:g} |f| along its mode)")
        self.eigvals = None

    def shifted_newton_step(self, H):
        """The Newton step ``p`` on ``H + mu I`` with the smallest positive definite shift.

        The search starts at ``first_shift`` where the previous step needed no
        shift (or at the first), else at a quarter of the previous shift; a
        single-precision step that fails its check is redone in double, for
        the rest of the run. Returns ``(mu, p)``.
        """
        diag_scale = max(self.diag_max, 1e-300)
        fresh = self.mu_last < 1e-12 * diag_scale  # no shift needed before (or the first step)
        mu = self.opts.first_shift * diag_scale if fresh else self.mu_last / 4
        # a fresh search (a start far from equilibrium may need ~1e-3 of the
        # diagonal) grows x16, for fewer failed factorisations; from a previous
        # shift x4, to stay near the least
        grow = 16.0 if fresh else 4.0
        mu_start = mu
        try:
            while True:
                self.fac, mu, attempts = _shift_search(self.solver, H, mu, grow, diag_scale,
                                                       self.precision, self.weights)
                self.nfact += attempts
                if self.fac is None:
                    if self.precision == "single":  # no float32 Cholesky at any shift
                        self.precision, mu = "double", mu_start
                        continue
                    raise _Stop(4, f" at iteration {self.it}")
                p = self._checked_solve(H, mu)
                if p is not None:
                    break
                # from here on in double: too ill-conditioned for float32
                self.precision, grow = "double", 4.0
        except SingularFactorization as exc:
            raise _Stop(4, f" at iteration {self.it}: {exc}") from exc
        self.backend = self.fac.backend
        return mu, p

    def line_search(self, H, mu, p):
        """Backtrack along the capped step; raise the shift while none descends.

        Returns ``(mu, p, alpha, (xt, ft, gt))``: the shift and step used, the
        accepted step length and the point reached.
        """
        diag_scale = max(self.diag_max, 1e-300)
        slack = 1e-13 * (abs(self.f) + 1.0)  # round-off in the energy's comparison
        while True:
            big = np.max(np.abs(p))
            if big > self.opts.max_step:
                p *= self.opts.max_step / big
            accepted = self._backtrack(p, float(self.g @ p), slack)
            if accepted is not None:
                alpha, xt, ft, gt = accepted
                return mu, p, alpha, (xt, ft, gt)
            mu = max(10 * mu, 1e-6 * diag_scale)
            if mu >= 1e12 * diag_scale:
                raise _Stop(3, f" at iteration {self.it}")
            try:
                # in double: a rare path (the step could not descend), whose
                # symmetric-indefinite factor would otherwise need its own
                # float32 workspace, analysis and refinement check
                self.fac = self.solver.factorize(H, require_pd=False,
                                                 shift=_scaled(mu, self.weights),
                                                 precision="double")
                self.nfact += 1
                p = -self.fac.solve(self.g)
            except SingularFactorization as exc:
                raise _Stop(4, f" at iteration {self.it}: {exc}") from exc

    def move(self, mu, p, alpha, xt, ft, gt):
        """Go to the line search's point, or farther along a slide.

        Returns ``(step, f, g)``: the step taken and the energy and gradient
        at the new x.
        """
        self.mu_last = mu if alpha == 1.0 else max(mu, 1e-12 * max(self.diag_max, 1e-300))
        step = alpha * p
        if self._slides(p, alpha):
            # the Newton steps keep one direction (a slide along a soft valley
            # that softens ahead: the local curvature fixes the step length, not
            # the distance still to go): follow it, doubling, while f falls
            t, ft, gt = self._extend(p, ft, gt)
            if t > 1.0:
                xt, step = self.x + t * p, t * p
                self.nslide += 1
        self.p_prev = p.copy()
        self.x = xt
        self.it += 1
        return step, ft, gt

    def result(self, status: int, detail: str) -> OptimizeResult:
        """The run's :class:`~scipy.optimize.OptimizeResult` at the current point."""
        eigvals = self.eigvals
        return OptimizeResult(
            x=self.x,
            fun=float(self.f),
            jac=self.g,
            success=status == 0,
            status=status,
            message=STATUS_MESSAGES[status] + detail,
            nit=self.it,
            nfev=self.nfev,
            njev=self.njev,
            nhev=self.nhev,
            nfact=self.nfact,
            nchord=self.nchord,
            nslide=self.nslide,
            gradient_norm=float(np.max(np.abs(self.g))) if self.n else 0.0,
            lowest_eigenvalues=None if eigvals is None else [float(v) for v in eigvals],
            escapes=self.escapes,
            backend=self.backend,
            factorization=self.fac,
            factor_precision=self.precision,
            nrefine=self.nrefine,
        )

    # -- helpers of the steps ----------------------------------------------------

    def _escape(self, lam, v):
        """Leave the saddle along its mode ``v`` (eigenvalue ``lam``); False: no descent.

        A move must lower f by what the energy resolves (``RESOLUTION`` |f|, as
        in the line search): a saddle shallower than that cannot be told from a
        minimum by the energy.
        """
        t = min(self.opts.max_step, 1.0) / max(np.max(np.abs(v)), 1e-300)
        resolved = RESOLUTION * abs(self.f)
        while t * np.max(np.abs(v)) > 1e-8:
            for sgn in (1.0, -1.0):
                ft = _evaluate(self.fun, self.x + sgn * t * v, 0)[0]
                self.nfev += 1
                if np.isfinite(ft) and ft < self.f - max(0.25 * abs(lam) * t * t, resolved):
                    self.x = self.x + sgn * t * v
                    return True
            t *= 0.5
        return False

    def _checked_solve(self, H, mu):
        """The step ``-fac^-1 g``; None where a single-precision one fails its check.

        A single-precision step is refined to FORCING ||g|| (:func:`_refined_step`);
        it fails where that cannot be reached or its solve is non-finite.
        """
        fac = self.fac
        if fac.precision != "single":
            return -fac.solve(self.g)
        try:
            p = -fac.solve(self.g)
        except SingularFactorization:
            return None  # a non-finite float32 solve
        p, corrections, ok = _refined_step(H, _scaled(mu, self.weights), self.g, p, fac)
        self.nrefine += corrections
        return p if ok else None

    def _backtrack(self, p, slope, slack):
        """Armijo backtracking along ``p``: ``(alpha, xt, ft, gt)``, or None.

        From the third trial on it asks for the energy alone where the
        objective can skip its gradient (a long backtracking: a thin FEM
        sheet's near-singular steps took ~20 trials each); the gradient is then
        evaluated at the accepted point only. A step below round-off is no
        descent.
        """
        x, f = self.x, self.f
        alpha = 1.0
        for _ in range(40):
            xt = x + alpha * p
            if np.array_equal(xt, x):
                return None
            armijo = f + 1e-4 * alpha * slope + slack
            ft, gt = _evaluate(self.fun, xt, 0 if alpha <= 0.25 else 1)
            self.nfev += 1
            if gt is None:  # the energy alone: a gradient only where it is accepted
                if not (np.isfinite(ft) and ft <= armijo):
                    alpha *= 0.5
                    continue
                ft, gt = self.fun(xt, 1)
                self.nfev += 1
            self.njev += 1
            if _finite(ft, gt) and (ft <= armijo or
                                    self._gradient_decides(alpha, ft, gt, slope, slack)):
                return alpha, xt, ft, gt
            alpha *= 0.5
        return None

    def _gradient_decides(self, alpha, ft, gt, slope, slack) -> bool:
        """Whether a full step that missed the Armijo test is accepted on its gradient.

        Near a minimum f is at round-off: a full step that halves the gradient
        is accepted within round-off of f -- or, where the model's decrease
        -g.p is below ``RESOLUTION`` |f| (an energy summed over ~1e5 quadrature
        terms scatters by ~1e-9 |f|), within that resolution.
        """
        f = self.f
        unresolved = -slope <= RESOLUTION * abs(f)
        allowance = max(slack, RESOLUTION * abs(f)) if unresolved else slack
        return alpha == 1.0 and np.max(np.abs(gt)) < 0.5 * self.gnorm and ft <= f + allowance

    def _slides(self, p, alpha) -> bool:
        """Whether the full step ``p`` is parallel to the previous Newton step."""
        p_prev = self.p_prev
        return bool(self.opts.slide and alpha == 1.0 and p_prev is not None and
                    float(p @ p_prev) > SLIDE_COS * float(np.linalg.norm(p)
                                                          * np.linalg.norm(p_prev)))

    def _extend(self, p, f1, g1):
        """Double the accepted full step ``p`` from x while the energy keeps falling.

        Returns ``(t, f, g)`` with ``t >= 1`` the longest step ``t p`` tried
        with ``t max |p| <= max_step`` and ``t <= MAX_SLIDE`` whose energy was
        below the previous one's.
        """
        big = float(np.max(np.abs(p)))
        t, f, g = 1.0, f1, g1
        while 2.0 * t * big <= self.opts.max_step and t < MAX_SLIDE:
            fe, ge = self.fun(self.x + 2.0 * t * p, 1)
            self.nfev += 1
            self.njev += 1
            if not (_finite(fe, ge) and fe < f - 1e-13 * (abs(f) + 1.0)):
                break
            t, f, g = 2.0 * t, fe, ge
        return t, f, g

    def _chord_steps(self, f, g, pairs):
        """Chord steps from x (energy f, gradient g) on ``fac``, corrected by ``pairs``.

        Each step ``-pairs.apply(fac, g)`` is capped at ``max_step`` and
        backtracked to the Armijo condition; the first that cannot descend ends
        them, as does ``||g||_inf <= gtol`` or a factorisation that was
        replaced by a later one (its workspace was reused). Leaves x, f, g at
        the last point reached.
        """
        o = self.opts
        x = self.x
        for _ in range(o.max_chord):
            if float(np.max(np.abs(g))) <= self.gtol:
                break
            try:
                pc = -pairs.apply(self.fac, g)
            except (SingularFactorization, RuntimeError):
                break
            big = np.max(np.abs(pc))
            if big > o.max_step:
                pc *= o.max_step / big
            slope = float(g @ pc)
            if slope >= 0:
                break
            accepted = self._chord_trial(x, f, pc, slope)
            if accepted is None:
                break
            step, fc, gc = accepted
            x = x + step
            pairs.push(step, gc - g)
            f, g = fc, gc
            self.nchord += 1
        self.x, self.f, self.g = x, f, g

    def _chord_trial(self, x, f, pc, slope):
        """The first of ``pc``, ``pc / 2``, ``pc / 4`` from x to meet the Armijo
        condition, as ``(step, f, g)``; None if none does."""
        slack = 1e-13 * (abs(f) + 1.0)
        for t in (1.0, 0.5, 0.25):
            fc, gc = self.fun(x + t * pc, 1)
            self.nfev += 1
            self.njev += 1
            if _finite(fc, gc) and fc <= f + 1e-4 * t * slope + slack:
                return t * pc, fc, gc
        return None

    def _info(self, mu, alpha, step, ft, gt) -> dict:
        """The callback's report of the Newton step just taken."""
        return dict(iteration=self.it, energy=float(ft), gradient_norm=float(np.max(np.abs(gt))),
                    shift=mu, step=float(np.max(np.abs(step))), alpha=alpha, x=self.x)


class SecantPairs:
    """The last ``memory`` secant pairs (s, y) with s.y > 0, as L-BFGS keeps them.

    Stored as rows of S and Y (memory, n), a ring buffer written in place, with
    the products s_i.y_j (memory, memory), so that the two-loop recursion is
    four matrix-vector products with BLAS instead of 4m vector operations and a
    new pair copies one row, not the whole history.
    """

    def __init__(self, memory: int):
        self.memory = int(memory)
        self.S = self.Y = None
        self.SY = np.zeros((max(self.memory, 0),) * 2)
        self._count = 0  # pairs kept so far (the newest is row (count - 1) % memory)

    def __len__(self) -> int:
        return min(self._count, max(self.memory, 0))

    def _order(self) -> np.ndarray:
        """Buffer rows from the oldest to the newest pair."""
        m = len(self)
        return (self._count - m + np.arange(m)) % self.memory

    def push(self, s: np.ndarray, y: np.ndarray) -> bool:
        """Keep (s, y) if its curvature s.y is positive; drop the oldest past ``memory``."""
        sy = float(s @ y)
        if self.memory <= 0 or not sy > 1e-12 * float(np.linalg.norm(s) * np.linalg.norm(y)):
            return False
        if self.S is None:
            self.S = np.empty((self.memory, s.size))
            self.Y = np.empty((self.memory, s.size))
        row = self._count % self.memory
        self.S[row], self.Y[row] = s, y
        self._count += 1
        m = len(self)  # the kept pairs are buffer rows 0 .. m - 1, in any order:
        # products on those views, not on copies gathered in time order
        self.SY[row, :m] = self.Y[:m] @ s  # s_new . y_j
        self.SY[:m, row] = self.S[:m] @ y  # s_i . y_new
        return True

    def apply(self, fac, g: np.ndarray) -> np.ndarray:
        """The L-BFGS inverse built on ``fac`` (the factorised Hessian) applied to g.

        The two-loop recursion with H0^-1 = fac.solve, written with the stored
        products: a_i = rho_i s_i.q_i with q_i = g - sum_{j>i} a_j y_j, then
        r = H0^-1 (g - Y^T a), b_i = rho_i y_i.r_i, r += S^T (a - b). The secant
        pairs correct the stale Hessian along the directions just travelled,
        which is where the d-cone's anharmonic soft modes make it wrong.
        """
        m = len(self)
        if m == 0:
            return fac.solve(g)
        rows = self._order()  # arange(m) until the buffer wraps
        S, Y = self.S[:m], self.Y[:m]
        # products with the buffer in its storage order, the recursion in time order
        pos = np.empty(m, dtype=int)
        pos[rows] = np.arange(m)
        SY = self.SY[np.ix_(rows, rows)]
        rho = 1.0 / np.diag(SY)
        Sg = (S @ g)[rows]
        a = np.zeros(m)
        for i in range(m - 1, -1, -1):  # newest first
            a[i] = rho[i] * (Sg[i] - SY[i, i + 1:] @ a[i + 1:])
        r = fac.solve(g - Y.T @ a[pos])
        Yr = (Y @ r)[rows]
        b = np.zeros(m)
        for i in range(m):  # oldest first
            b[i] = rho[i] * (Yr[i] + SY[:i, i] @ (a[:i] - b[:i]))
        return r + S.T @ (a - b)[pos]
