"""A sparse Newton minimiser with inertia-controlled shifts, a line search and
saddle escape, shared by the lattice and the FEM models.

The objective is a callable ``fun(x, order)`` returning ``(f, g)`` for
``order=1`` and ``(f, g, H)`` for ``order=2`` (H sparse symmetric); for
``order=0`` it may return f alone (where the energy costs less without its
gradient: the line search's later trials and the saddle escape ask for it) or
``(f, g)``. Each step
solves ``(H + mu I) p = -g`` with the smallest shift ``mu`` (from 0 upwards)
that makes the matrix positive definite -- detected from the inertia of the
factorisation -- then backtracks along ``p`` (Armijo), with every component of
the step capped at ``max_step``. At ``||g||_inf <= gtol`` it computes the
lowest Hessian eigenvalues; a negative one (below ``-eig_tol``) means a saddle,
which it leaves along the eigenvector and then descends again (a saddle
shallower than the energy resolves counts as converged, said in the message).
Full Newton steps parallel to the previous one are extended while the energy
falls (``slide``).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from scipy.optimize import OptimizeResult

from dcone.linalg import (
    NotPositiveDefinite,
    SingularFactorization,
    SymmetricSolver,
    check_precision,
    lowest_eigenvalues,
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
# on in double precision. The paper lattice's steps (seeds 0-3) had residuals
# 2e-7 ... 2.5e-2 ||g||, the FEM d-cone's at mesh 6 5e-7 ... 3e-2: with 1e-2 one
# of seed 1's last steps failed it (2.5e-2 at mu = 2.5e-9 of the diagonal, and
# a correction did not lower it), at 0.1 none did
FORCING = 0.1
MAX_REFINE = 3


def _finite(val, grad) -> bool:
    return bool(np.isfinite(val) and np.all(np.isfinite(grad)))


def _evaluate(fun, x, order):
    """``fun(x, order)`` as ``(f, g)``; g is None where ``order=0`` gave f alone."""
    r = fun(x, order)
    if isinstance(r, tuple):
        return r[0], r[1]
    return r, None


def _shift_search(solver, H, mu, grow, diag_scale, precision):
    """The first ``mu, grow mu, ...`` at which ``H + mu I`` has a Cholesky factor.

    Returns ``(factorization or None, mu, attempts)``; None when no shift up to
    1e12 of the diagonal scale made it positive definite.
    """
    attempts = 0
    while mu < 1e12 * diag_scale:
        attempts += 1
        try:
            return solver.factorize(H, require_pd=True, shift=mu, precision=precision), \
                mu, attempts
        except (NotPositiveDefinite, SingularFactorization):
            mu = max(grow * mu, 1e-8 * diag_scale)
    return None, mu, attempts


def _refined_step(H, mu, g, p, fac):
    """Iterative refinement of a single-precision Newton step ``p``.

    The residual ``r = (H + mu I) p + g`` is formed in double precision and
    corrected with the single-precision factor, ``p <- p - fac.solve(r)``, until
    ||r||_2 <= FORCING ||g||_2 (an inexact Newton step: locally linear
    convergence at rate ~FORCING where the exact step converges quadratically;
    the chord steps after it take up the rest) or MAX_REFINE corrections were
    made or the residual stopped falling. The float32 factor's relative error
    is ~6e-8 cond(H + mu I), but its residual stays small: the paper lattice's
    steps had 2e-7 ... 2.5e-2 ||g|| even at mu = 1.6e-10 of the diagonal, so a
    step is usually taken as it is. The step is a descent direction either way (the
    float32 factor is that of a positive definite matrix).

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


def _extend(fun, x, p, f1, g1, big, max_step):
    """Double the accepted full step ``p`` while the energy keeps falling.

    Returns ``(t, f, g, evaluations)`` with ``t >= 1`` the longest step
    ``t p`` tried with ``t * big <= max_step`` (``big`` = max |p|) and
    ``t <= MAX_SLIDE`` whose energy was below the previous one's.
    """
    t, f, g, n = 1.0, f1, g1, 0
    while 2.0 * t * big <= max_step and t < MAX_SLIDE:
        fe, ge = fun(x + 2.0 * t * p, 1)
        n += 1
        if not (_finite(fe, ge) and fe < f - 1e-13 * (abs(f) + 1.0)):
            break
        t, f, g = 2.0 * t, fe, ge
    return t, f, g, n


def _chord_steps(fun, x, f, g, fac, pairs, max_chord, gtol, max_step):
    """Chord steps on the factorisation ``fac``, corrected by the secant ``pairs``.

    Each step ``-pairs.apply(fac, g)`` is capped at ``max_step`` and
    backtracked (1, 1/2, 1/4) to the Armijo condition; the first that cannot
    descend ends them, as does ``||g||_inf <= gtol`` or a factorisation that
    was replaced by a later one (its workspace was reused).

    Returns ``(x, f, g, steps, evaluations)``.
    """
    steps = evals = 0
    for _ in range(max_chord):
        if float(np.max(np.abs(g))) <= gtol:
            break
        try:
            pc = -pairs.apply(fac, g)
        except (SingularFactorization, RuntimeError):
            break
        big = np.max(np.abs(pc))
        if big > max_step:
            pc *= max_step / big
        slope = float(g @ pc)
        if slope >= 0:
            break
        step = None
        slack = 1e-13 * (abs(f) + 1.0)
        for t in (1.0, 0.5, 0.25):
            fc, gc = fun(x + t * pc, 1)
            evals += 1
            if _finite(fc, gc) and fc <= f + 1e-4 * t * slope + slack:
                step = t * pc
                break
        if step is None:
            break
        x = x + step
        pairs.push(step, gc - g)
        f, g = fc, gc
        steps += 1
    return x, f, g, steps, evals


def newton_minimize(
    fun: Callable,
    x0: np.ndarray,
    *,
    gtol: float = 1e-8,
    maxiter: int = 200,
    max_step: float = np.inf,
    backend: str = "auto",
    eig_check: bool = True,
    n_eig: int = 4,
    eig_tol: float = 1e-10,
    max_escapes: int = 5,
    max_chord: int = 50,
    chord_memory: int = 20,
    solver: SymmetricSolver | None = None,
    callback: Callable | None = None,
    gtol_floor: float = 0.0,
    slide: bool = True,
    factorization=None,
    first_shift: float = 0.0,
    factor_precision: str = "double",
) -> OptimizeResult:
    """Minimise ``fun`` by a shifted Newton method.

    Parameters
    ----------
    fun : callable
        ``fun(x, order)`` -> ``(f, g)`` or ``(f, g, H)``; x, g of shape (n,),
        H a sparse (n, n) symmetric matrix.
    x0 : (n,) array
        Start.
    gtol : float
        Stop when the max-norm of the gradient is at most this.
    gtol_floor : float
        Raise ``gtol`` to at least ``gtol_floor`` times the gradient's round-off
        floor at the start, eps || |H| |x| ||_inf (the size of the internal
        forces that cancel at equilibrium), from the first Hessian; 0: off.
        Without it a start already nearly in balance can ask for a force the
        arithmetic cannot resolve (measured on an Argyris plate: floor 2.7e-12,
        asked 1e-14, 200 zero-length line-search steps).
    maxiter : int
        Newton iterations (each one Hessian evaluation and >= 1 factorisation).
    max_step : float
        Cap on every component of a step (a trust region in the max-norm).
    backend : str
        Factorisation backend (see :func:`dcone.linalg.factorize`).
    eig_check : bool
        At convergence compute the ``n_eig`` lowest Hessian eigenvalues and
        escape saddles.
    eig_tol : float
        An eigenvalue below ``-eig_tol`` counts as negative. Also the check's
        first shift (not below 1e-14 of the largest diagonal entry): H +
        eig_tol I positive definite is the test.
    max_escapes : int
        Saddle escapes tried in a row without progress before giving up
        (status 6): a saddle found at an energy not below the previous one's by
        the energy's resolution (``RESOLUTION`` |f|) counts, one found lower
        resets the count. A slow slide through flat regions where the gradient
        dips below gtol on a soft negative mode meets a new, lower saddle after
        each escape (found on the full-sheet Argyris d-cone at mesh 3: five
        escapes, each 3e-9 ... 7e-8 k a^2 lower than the last, then status 6
        with the energy still falling); a saddle the descent returns to does
        not get lower. ``maxiter`` bounds the whole.
    max_chord : int
        After each Newton step, up to this many chord steps that reuse its
        factorisation, each backtracked (step 1, 1/2, 1/4) to the Armijo
        condition; the first that cannot descend ends them (0 disables them).
        A chord step costs one solve and one to three gradients (~0.02 s on the
        paper lattice against ~0.2 s for a Newton step).
    chord_memory : int
        Secant pairs (s, y) of the Newton step and the chord steps after it
        kept to correct the factorised Hessian (L-BFGS two-loop recursion with
        the factorisation as the initial inverse; 0: plain chord steps). In the
        slow tail along the d-cone's soft, anharmonic modes the Hessian at the
        last Newton point is wrong exactly along the directions just travelled,
        which is what the pairs measure.
    solver : SymmetricSolver, optional
        Factorisation workspace to use (and keep): a caller minimising a
        sequence of problems on one sparsity pattern passes the same one, so
        the symbolic analysis is done once (``backend`` is then ignored).
    slide : bool
        When a full Newton step is parallel to the previous one (cosine above
        ``SLIDE_COS``), extend it -- 2, 4, 8 ... times, within ``max_step`` --
        while the energy keeps falling. Found on the paper's lattice d-cone: the
        fold's slide to its equilibrium azimuth is a soft valley that softens
        ahead, where 55 successive Newton steps (no chord steps) had the same
        direction (cosine 1.000) and about the same length, the energy along
        each still falling to ~3x the step: 65 -> 48 Newton steps; a quartic
        valley's Newton steps go a third of the way, extended ones two thirds.
    callback : callable, optional
        ``callback(info)`` after each iteration with a dict (``iteration``,
        ``energy``, ``gradient_norm``, ``shift``, ``step``); returning True stops.
    factorization : dcone.linalg.Factorization, optional
        A factorised Hessian of a nearby problem -- the previous outer pass's,
        from ``solver``, at the same unknowns -- to take chord steps on before
        the first Newton step (as after a Newton step, fresh secant pairs). A
        pass that only re-tunes a parameter (a push height, a rim strength)
        then often needs no new factorisation; a stale one that cannot descend
        costs a gradient, a solve and up to three trial evaluations. Measured
        on the lattice d-cone: the paper scene's and the small scene's last
        centre corrections took 5 chord steps instead of a Newton step and 2
        factorisations. Pass it only for a small change: after larger ones (the
        d-cone's early passes) the stale Hessian's soft directions took a thin
        sheet into another minimum, where a fresh shifted Newton step did not.

    first_shift : float
        Shift (relative to the largest diagonal entry of H) tried first when
        the previous step needed none, and at the first step; 0: the unshifted
        Hessian first. For a Hessian with an exact zero mode pass a small one
        (the lattice d-cone: 1e-8, its rigid rotation about the axis): there an
        unshifted Cholesky succeeds or fails on round-off alone -- at the paper
        scene's minimum (lowest eigenvalue -2.2e-14) it fails, 1e-14 of the
        diagonal succeeds -- and a failed attempt costs a full factorisation.
    factor_precision : {"double", "single"}
        Precision of the Newton steps' factorisations (and so of the chord
        steps' solves). "single": float32 PARDISO (half the factor's memory
        traffic; the paper lattice's Cholesky 0.17 -> 0.10 s, a solve 9.8 ->
        6.1 ms), each Newton step refined against the double-precision H to a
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
        purpose (measured: the paper lattice 20-22 factorisations over seeds
        0-3 against 21-22 in double; the FEM thin full sheet 16 failed
        attempts against 21). Backends other than PARDISO factorise in double
        precision either way.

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
        ``nrefine``
        (refinement corrections of single-precision Newton steps).
    """
    check_precision(factor_precision, "factor_precision")
    x = np.array(x0, dtype=float)
    n = x.size
    nfev = njev = nhev = nfact = nchord = nslide = nrefine = 0
    p_prev = None
    escapes = 0
    stalled = 0  # escapes since the last saddle found lower than the one before
    f_saddle = None  # energy at the last saddle found
    mu_last = 0.0
    eigvals = None
    status = 1
    detail = ""
    fac_backend = None
    it = 0
    f = np.nan
    g = np.full(n, np.nan)
    if solver is None:
        solver = SymmetricSolver(backend)  # every factorisation names its precision
    fac = factorization
    chorded = False  # the chord steps on ``factorization`` reached gtol
    if fac is not None:
        fac_backend = fac.backend
    if fac is not None and max_chord:
        f, g = fun(x, 1)
        nfev += 1
        njev += 1
        if _finite(f, g):
            x, f, g, n_ch, n_ev = _chord_steps(fun, x, f, g, fac, SecantPairs(chord_memory),
                                               max_chord, gtol, max_step)
            nchord += n_ch
            nfev += n_ev
            njev += n_ev
            chorded = bool(n) and float(np.max(np.abs(g))) <= gtol

    while it < maxiter:
        if chorded and not eig_check:
            status = 0  # converged without a Hessian
            break
        f, g, H = fun(x, 2)
        nfev += 1
        njev += 1
        nhev += 1
        if not _finite(f, g):
            status, detail = 2, f" at iteration {it}"
            break
        gnorm = float(np.max(np.abs(g))) if n else 0.0
        diag_max = float(np.max(np.abs(H.diagonal()), initial=0.0))  # shifts are relative to it
        if it == 0 and gtol_floor > 0 and n:
            floor = float(np.max(abs(H) @ np.abs(x))) * np.finfo(float).eps
            gtol = max(gtol, gtol_floor * floor)
        if gnorm <= gtol:
            if not eig_check:
                status = 0
                break
            fac = None  # the check factorises in the workspace, replacing it
            # its first shift eig_tol: H + eig_tol I positive definite is the
            # test (no eigenvalue below -eig_tol), and a shift below the soft
            # modes keeps their shift-invert images apart (a thin FEM sheet's
            # three modes at 1.17-1.19e-10: 893 solves at 1e-8, 99 at 1e-10);
            # not below 1e-14 of the diagonal, where a zero mode's Cholesky
            # fails on round-off
            check_shift = max(eig_tol, 1e-14 * diag_max) or 1e-8
            try:
                eigvals, eigvecs = lowest_eigenvalues(H, n_eig, shift=check_shift,
                                                      solver=solver)
            except (SingularFactorization, np.linalg.LinAlgError, RuntimeError) as exc:
                status, detail = 4, f" in the eigenvalue check: {exc}"
                break
            nfact += 1
            if eigvals[0] >= -eig_tol:
                status = 0
                break
            lower = f_saddle is not None and f < f_saddle - RESOLUTION * abs(f)
            stalled = 0 if lower else stalled + 1
            f_saddle = f
            if stalled > max_escapes:
                status = 6
                detail = f" (lowest eigenvalue {eigvals[0]:.3e} after {escapes} escapes)"
                break
            # leave the saddle along the most negative mode: by a descent the
            # energy resolves (RESOLUTION |f|, as in the line search); a saddle
            # shallower than that cannot be told from a minimum by the energy
            v = eigvecs[:, 0]
            t = min(max_step, 1.0) / max(np.max(np.abs(v)), 1e-300)
            moved = False
            resolved = RESOLUTION * abs(f)
            while t * np.max(np.abs(v)) > 1e-8:
                for sgn in (1.0, -1.0):
                    ft = _evaluate(fun, x + sgn * t * v, 0)[0]
                    nfev += 1
                    if np.isfinite(ft) and ft < f - max(0.25 * abs(eigvals[0]) * t * t, resolved):
                        x = x + sgn * t * v
                        moved = True
                        break
                if moved:
                    break
                t *= 0.5
            escapes += 1
            it += 1
            if not moved:
                status = 0
                detail = (f" to within the energy's resolution (lowest eigenvalue "
                          f"{eigvals[0]:.3e}, but no descent of {RESOLUTION:g} |f| along its mode)")
                break
            eigvals = None
            continue
        # shifted factorisation: smallest mu making H + mu I positive definite
        diag_scale = max(diag_max, 1e-300)
        mu_min = 1e-12 * diag_scale
        fresh = mu_last < mu_min  # no shift needed before (or the first step)
        mu = first_shift * diag_scale if fresh else mu_last / 4
        # a fresh search (e.g. a start far from equilibrium needing ~1e-3 of
        # the diagonal) grows x16: 6 instead of 10 failed factorisations there;
        # from a previous shift x4, to stay near the least
        grow = 16.0 if fresh else 4.0
        mu_start = mu
        try:
            while True:
                fac, mu, attempts = _shift_search(solver, H, mu, grow, diag_scale,
                                                  factor_precision)
                nfact += attempts
                if fac is None:
                    if factor_precision == "single":  # no float32 Cholesky at any shift
                        factor_precision, mu = "double", mu_start
                        continue
                    break
                single = fac.precision == "single"
                try:
                    p = -fac.solve(g)
                except SingularFactorization:
                    if not single:
                        raise
                    p = None  # a non-finite float32 solve
                if not single:
                    break
                if p is not None:
                    p, corrections, ok = _refined_step(H, mu, g, p, fac)
                    nrefine += corrections
                    if ok:
                        break
                # from here on in double: too ill-conditioned for float32
                factor_precision, grow = "double", 4.0
        except SingularFactorization as exc:
            status, detail = 4, f" at iteration {it}: {exc}"
            break
        if fac is None:
            status, detail = 4, f" at iteration {it}"
            break
        fac_backend = fac.backend
        # line search on the capped step; raise the shift if it cannot descend
        accepted = False
        slack = 1e-13 * (abs(f) + 1.0)  # round-off in the energy's comparison
        while True:
            big = np.max(np.abs(p))
            if big > max_step:
                p *= max_step / big
            slope = float(g @ p)
            alpha = 1.0
            for _ in range(40):
                xt = x + alpha * p
                if np.array_equal(xt, x):
                    break  # a step below round-off is no descent
                # from the third trial on the energy alone where the objective
                # can skip its gradient (a long backtracking: a thin FEM sheet's
                # near-singular steps took ~20 trials each); the gradient is then
                # evaluated at the accepted point only
                armijo = f + 1e-4 * alpha * slope + slack
                ft, gt = _evaluate(fun, xt, 0 if alpha <= 0.25 else 1)
                nfev += 1
                if gt is None:  # the energy alone: a gradient only where it is accepted
                    if not (np.isfinite(ft) and ft <= armijo):
                        alpha *= 0.5
                        continue
                    ft, gt = fun(xt, 1)
                    nfev += 1
                njev += 1
                if _finite(ft, gt):
                    if ft <= armijo:
                        accepted = True
                        break
                    # near a minimum f is at round-off: accept a gradient decrease.
                    # Where the model's decrease -g.p is below 1e-8 |f| the energy
                    # cannot resolve the step (a sum over ~1e5 quadrature terms:
                    # measured 1.6e-9 |f| of scatter on an Argyris d-cone, whose
                    # full Newton step then cut ||g|| 6.6e-8 -> 2.8e-11 "uphill" by
                    # 1.7e-12): then the gradient decides, within that resolution
                    unresolved = -slope <= RESOLUTION * abs(f)
                    allowance = max(slack, RESOLUTION * abs(f)) if unresolved else slack
                    if alpha == 1.0 and np.max(np.abs(gt)) < 0.5 * gnorm and \
                            ft <= f + allowance:
                        accepted = True
                        break
                alpha *= 0.5
            if accepted:
                break
            mu = max(10 * mu, 1e-6 * diag_scale)
            if mu >= 1e12 * diag_scale:
                break
            try:
                # in double: a rare path (the step could not descend), whose
                # symmetric-indefinite factor would otherwise need its own
                # float32 workspace, analysis and refinement check
                fac = solver.factorize(H, require_pd=False, shift=mu, precision="double")
                nfact += 1
                p = -fac.solve(g)
            except SingularFactorization as exc:
                status, detail = 4, f" at iteration {it}: {exc}"
                break
        if not accepted:
            if status != 4:
                status, detail = 3, f" at iteration {it}"
            break
        mu_last = mu if alpha == 1.0 else max(mu, mu_min)
        step = alpha * p
        if slide and alpha == 1.0 and p_prev is not None and \
                float(p @ p_prev) > SLIDE_COS * float(np.linalg.norm(p) * np.linalg.norm(p_prev)):
            # the Newton steps keep one direction (a slide along a soft valley
            # that softens ahead: the local curvature fixes the step length, not
            # the distance still to go): follow it, doubling, while f falls
            t, ft, gt, n_ext = _extend(fun, x, p, ft, gt, float(np.max(np.abs(p))), max_step)
            nfev += n_ext
            njev += n_ext
            if t > 1.0:
                xt, step = x + t * p, t * p
                nslide += 1
        p_prev = p.copy()
        x = xt
        it += 1
        if callback is not None:
            info = dict(iteration=it, energy=float(ft), gradient_norm=float(np.max(np.abs(gt))),
                        shift=mu, step=float(np.max(np.abs(step))), alpha=alpha, x=x)
            if callback(info):
                status = 5
                f, g = ft, gt
                break
        # chord steps: reuse the factorisation while a backtracked step descends
        pairs = SecantPairs(chord_memory if max_chord else 0)  # memory 0: plain chords
        pairs.push(step, gt - g)
        x, f, g, n_ch, n_ev = _chord_steps(fun, x, ft, gt, fac, pairs, max_chord, gtol, max_step)
        nchord += n_ch
        nfev += n_ev
        njev += n_ev
    else:
        status = 1
    if status == 1:
        f, g = fun(x, 1)
        nfev += 1
        njev += 1
        detail = f" ({maxiter} iterations)"
    gnorm = float(np.max(np.abs(g))) if n else 0.0
    return OptimizeResult(
        x=x,
        fun=float(f),
        jac=g,
        success=status == 0,
        status=status,
        message=STATUS_MESSAGES[status] + detail,
        nit=it,
        nfev=nfev,
        njev=njev,
        nhev=nhev,
        nfact=nfact,
        nchord=nchord,
        nslide=nslide,
        gradient_norm=gnorm,
        lowest_eigenvalues=None if eigvals is None else [float(v) for v in eigvals],
        escapes=escapes,
        backend=fac_backend,
        factorization=fac,
        factor_precision=factor_precision,
        nrefine=nrefine,
    )


class SecantPairs:
    """The last ``memory`` secant pairs (s, y) with s.y > 0, as L-BFGS keeps them.

    Stored as rows of S and Y (memory, n), a ring buffer written in place, with
    the products s_i.y_j (memory, memory), so that the two-loop recursion is
    four matrix-vector products with BLAS instead of 4m vector operations
    (~0.5 instead of ~1.9 ms for 20 pairs at paper size) and a new pair copies
    one row, not the whole history (restacking cost ~2 ms per chord step at
    paper size, 0.9 s of the 23 s paper scene).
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
        # products on those views, not on copies gathered in time order (two
        # copies of the 20 x n buffer per pair: 0.3 s of the paper scene)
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
