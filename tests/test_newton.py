"""The shared Newton minimiser's outcomes, each with its exact message."""

import numpy as np
import pytest
import scipy.sparse as sp

from dcone.newton import newton_minimize


def quartic(x, order=1):
    # convex, minimum at x = 1: f = sum (x - 1)^4 / 4 + (x - 1)^2 / 2
    d = x - 1.0
    f = float(np.sum(d**4 / 4 + d**2 / 2))
    g = d**3 + d
    if order < 2:
        return f, g
    return f, g, sp.diags(3 * d**2 + 1.0).tocsr()


def test_converges_to_the_minimum():
    res = newton_minimize(quartic, np.full(5, 4.0), gtol=1e-12, eig_check=True, n_eig=2)
    assert res.success and res.status == 0
    assert res.message == "converged: ||g||_inf <= gtol at a minimum"
    assert np.allclose(res.x, 1.0, atol=1e-12) and res.gradient_norm <= 1e-12
    assert min(res.lowest_eigenvalues) == pytest.approx(1.0)


def test_iteration_limit():
    # no chord steps: with them two Newton steps already reach the minimum
    res = newton_minimize(quartic, np.full(5, 40.0), gtol=1e-14, maxiter=2, max_step=1.0,
                          max_chord=0)
    assert not res.success and res.status == 1
    assert res.message == "iteration limit reached (2 iterations)"


def test_non_finite_energy_names_the_iteration():
    calls = [0]

    def fun(x, order=1):
        # the model breaks down at the third Newton iterate (e.g. an overflow)
        out = list(quartic(x, order))
        if order == 2:
            calls[0] += 1
            if calls[0] == 3:
                out[1] = np.full_like(out[1], np.nan)
        return tuple(out)

    res = newton_minimize(fun, np.full(3, 4.0), gtol=1e-12, max_step=0.3, max_chord=0)
    assert not res.success and res.status == 2
    assert res.message == "non-finite energy or gradient at iteration 2"


def test_line_search_that_cannot_descend():
    x0 = np.full(3, 4.0)

    def fun(x, order=1):
        # any move costs a finite jump: no step, however short or shifted, descends
        f, *rest = quartic(x, order)
        return (f + (0.0 if np.array_equal(x, x0) else 1e6), *rest)

    res = newton_minimize(fun, x0, gtol=1e-12)
    assert not res.success and res.status == 3
    assert res.message == "line search cannot descend at iteration 0"


def test_a_long_backtracking_asks_for_the_energy_alone():
    # f = sum sqrt(1 + x^2) from x = 6: the Newton step -x (1 + x^2) overshoots
    # ~37x, so the first steps backtrack several halvings. An objective that gives
    # the energy alone for order=0 is asked for it from the third trial on, and
    # for its gradient only where a trial is accepted: the same iterates
    # exactly, fewer gradients
    calls = {0: 0, 1: 0, 2: 0}

    def fun(x, order=1, energy_alone=True):
        calls[order] += 1
        f = float(np.sum(np.sqrt(1.0 + x * x)))
        if order == 0 and energy_alone:
            return f
        g = x / np.sqrt(1.0 + x * x)
        if order < 2:
            return f, g
        return f, g, sp.diags((1.0 + x * x) ** -1.5).tocsr()

    x0 = np.array([6.0, -5.0, 4.0])
    plain = newton_minimize(lambda x, order=1: fun(x, order, False), x0, gtol=1e-12,
                            max_chord=0)
    plain_calls = dict(calls)
    calls.update({0: 0, 1: 0, 2: 0})
    alone = newton_minimize(fun, x0, gtol=1e-12, max_chord=0)
    assert plain.success and alone.success
    np.testing.assert_array_equal(alone.x, plain.x)
    assert alone.nit == plain.nit and alone.fun == plain.fun
    assert calls[0] > 0 and plain_calls[0] == calls[0]  # the same trials asked ...
    # ... with gradients at every trial (plain) or at the accepted points only
    assert calls[1] < plain_calls[1] + plain_calls[0]
    assert alone.njev < plain.njev


def test_the_minimum_check_starts_at_eig_tol(monkeypatch):
    # H + eig_tol I positive definite is the test of a minimum, and a first
    # shift below the soft modes keeps their images apart (not below 1e-14 of
    # the diagonal: round-off)
    import dcone.newton

    seen = []
    real = dcone.newton.definite_factorization

    def spy(H, shift, solver, **kwargs):
        seen.append(shift)
        return real(H, shift, solver, **kwargs)

    monkeypatch.setattr(dcone.newton, "definite_factorization", spy)
    for eig_tol, expect in ((1e-10, 1e-10), (1e-20, 1e-14)):
        # quartic's Hessian at its minimum (1, 1, 1): the identity (diagonal 1)
        res = newton_minimize(quartic, np.full(3, 4.0), gtol=1e-12, eig_tol=eig_tol)
        assert res.success and res.lowest_eigenvalues[0] > 0
        assert seen[-1] == pytest.approx(expect, rel=1e-6, abs=0.0)


def test_the_minimum_check_lets_go_of_the_hessian(monkeypatch):
    # the check holds the factor alone through its Lanczos iteration: the
    # Hessian it was given is freed once factorised (a large lattice's peak)
    import weakref

    import dcone.newton

    alive = []
    real = dcone.newton.shift_invert_eigenvalues

    def fun(x, order=1):
        r = quartic(x, order)
        if order >= 2:
            fun.last = weakref.ref(r[2])
        return r

    def spy(*args, **kwargs):
        alive.append(fun.last() is not None)
        return real(*args, **kwargs)

    monkeypatch.setattr(dcone.newton, "shift_invert_eigenvalues", spy)
    res = newton_minimize(fun, np.full(3, 4.0), gtol=1e-12)
    assert res.success and alive == [False]


def saddle(x, order=1):
    # f = x0^2 - x1^2 + x1^4: a saddle at the origin, minima at x1 = +-1/sqrt 2
    f = float(x[0] ** 2 - x[1] ** 2 + x[1] ** 4)
    g = np.array([2 * x[0], -2 * x[1] + 4 * x[1] ** 3])
    if order < 2:
        return f, g
    return f, g, sp.csr_matrix(np.diag([2.0, -2.0 + 12 * x[1] ** 2]))


def test_a_saddle_is_escaped_to_a_minimum():
    res = newton_minimize(saddle, np.zeros(2), gtol=1e-10, eig_check=True, n_eig=1)
    assert res.success and res.escapes >= 1
    assert abs(res.x[1]) == pytest.approx(1 / np.sqrt(2), rel=1e-8)


def test_a_saddle_that_may_not_be_escaped_is_not_converged():
    res = newton_minimize(saddle, np.zeros(2), gtol=1e-10, eig_check=True, n_eig=1,
                          max_escapes=0)
    assert not res.success and res.status == 6
    assert res.message == ("converged to a saddle point that could not be escaped "
                           "(lowest eigenvalue -2.000e+00 after 0 escapes)")


def test_a_chain_of_ever_lower_saddles_is_followed_past_max_escapes():
    # f = 1 + sum_k (x_k^4 - eps_k x_k^2), all at the origin: seven saddle modes
    # of distinct depth. An escape runs down the most negative (others, seeded
    # by the eigenvector's round-off, may follow) and the descent stops at the
    # next saddle, lower than the last: progress, which max_escapes does not
    # count (the full-sheet Argyris d-cone's slide met five such saddles and
    # stopped with status 6). A saddle returned to still counts (the tests
    # above: max_escapes = 0 refuses the first).
    eps = np.linspace(1.0, 0.4, 7)

    def chain(x, order=1):
        f = float(1.0 + np.sum(x**4 - eps * x**2))
        g = 4 * x**3 - 2 * eps * x
        if order < 2:
            return f, g
        return f, g, sp.diags(12 * x**2 - 2 * eps).tocsr()

    res = newton_minimize(chain, np.zeros(7), gtol=1e-12, n_eig=2, max_escapes=1)
    assert res.success and res.escapes >= 2, res.message
    np.testing.assert_allclose(np.abs(res.x), np.sqrt(eps / 2), rtol=1e-10)
    assert res.fun == pytest.approx(1.0 - np.sum(eps**2) / 4, rel=1e-14)


def _shallow_saddle(eps):
    # f = 1 + x0^2 - eps x1^2 + x1^4: a saddle at 0 of depth eps^2 / 4 below
    # the minima at x1 = +-sqrt(eps / 2)
    def fun(x, order=1):
        f = float(1.0 + x[0] ** 2 - eps * x[1] ** 2 + x[1] ** 4)
        g = np.array([2 * x[0], -2 * eps * x[1] + 4 * x[1] ** 3])
        if order < 2:
            return f, g
        return f, g, sp.csr_matrix(np.diag([2.0, -2 * eps + 12 * x[1] ** 2]))

    return fun


def test_a_saddle_shallower_than_the_energy_resolves_counts_as_converged():
    # depth 2.5e-11 against the energy's resolution 1e-8 |f|: no step along the
    # mode lowers f by a resolvable amount, so it is a minimum to within that
    # (found on the full-sheet Argyris d-cone: lowest eigenvalue -1.2e-9, five
    # "escapes" each taken on a 3e-12 drop, then status 6)
    res = newton_minimize(_shallow_saddle(1e-5), np.zeros(2), gtol=1e-12, n_eig=1)
    assert res.success and res.escapes == 1 and np.array_equal(res.x, np.zeros(2))
    assert res.message == ("converged: ||g||_inf <= gtol at a minimum to within the energy's "
                           "resolution (lowest eigenvalue -2.000e-05, but no descent of 1e-08 "
                           "|f| along its mode)")
    # depth 2.5e-7: resolvable, escaped to a true minimum
    res = newton_minimize(_shallow_saddle(1e-3), np.zeros(2), gtol=1e-12, n_eig=1)
    assert res.success and res.escapes >= 1
    assert abs(res.x[1]) == pytest.approx(np.sqrt(5e-4), rel=1e-6)


@pytest.mark.parametrize("backend", ["pardiso", "cholmod"])
def test_lowest_eigenvalues_find_a_deep_negative_one_beside_soft_modes(backend):
    """A saddle whose negative eigenvalue (-1e-2) lies far below a cluster of
    soft positive modes (1e-12 ... 1e-8, like the d-cone's): shift-invert about a
    fixed small shift returns the soft modes and misses it; the shift raised
    until the factorisation is definite must find it (SuperLU cannot tell
    definiteness, so it is not in this test). Exact eigenvalues of a rotated
    diagonal matrix."""
    from dcone.linalg import available_backends, lowest_eigenvalues

    if backend not in available_backends():
        pytest.skip(f"{backend} not installed")
    rng = np.random.default_rng(3)
    exact = np.concatenate([[-1e-2, 1e-12, 1e-10, 1e-9, 1e-8], np.linspace(0.5, 4.0, 195)])
    # a sparse orthogonal similarity: Givens rotations between neighbours
    A = sp.diags(exact).tocsr()
    for i in rng.permutation(199)[:60]:
        c, s = np.cos(0.3), np.sin(0.3)
        G = sp.identity(200, format="lil")
        G[i, i], G[i, i + 1], G[i + 1, i], G[i + 1, i + 1] = c, -s, s, c
        G = G.tocsr()
        A = (G @ A @ G.T).tocsr()
    vals, vecs = lowest_eigenvalues(A, 4, backend=backend)
    np.testing.assert_allclose(vals, np.sort(exact)[:4], rtol=1e-6, atol=1e-13)
    np.testing.assert_allclose(np.linalg.norm(A @ vecs - vecs * vals, axis=0), 0, atol=1e-10)


def test_chord_secant_pairs_satisfy_the_secant_equation():
    # the L-BFGS inverse built on a stale factorisation maps the newest y to
    # its s exactly (the BFGS secant condition), is symmetric positive
    # definite, and equals the textbook two-loop recursion
    from dcone.linalg import SymmetricSolver
    from dcone.newton import SecantPairs

    rng = np.random.default_rng(3)
    n = 12
    M = rng.standard_normal((n, n))
    A = M @ M.T + n * np.eye(n)  # the true Hessian
    B = sp.csr_matrix(np.diag(np.diag(A)))  # the stale, factorised one
    fac = SymmetricSolver("splu").factorize(B)
    pairs, kept = SecantPairs(memory=3), []
    for _ in range(8):  # the ring buffer wraps twice
        s_ = rng.standard_normal(n)
        assert pairs.push(s_, A @ s_)
        kept = [*kept, (s_, A @ s_)][-3:]
    assert len(pairs) == 3
    s_last, y_last = kept[-1]
    assert np.allclose(pairs.apply(fac, y_last), s_last, rtol=1e-12, atol=1e-12)
    u, v = rng.standard_normal(n), rng.standard_normal(n)
    Hu, Hv = pairs.apply(fac, u), pairs.apply(fac, v)
    assert v @ Hu == pytest.approx(u @ Hv, rel=1e-10) and u @ Hu > 0

    q, alphas = u.copy(), []
    for s_, y_ in reversed(kept):
        alphas.append((s_ @ q) / (s_ @ y_))
        q -= alphas[-1] * y_
    r = fac.solve(q)
    for (s_, y_), a_ in zip(kept, reversed(alphas), strict=True):
        r += (a_ - (y_ @ r) / (s_ @ y_)) * s_
    assert np.allclose(Hu, r, rtol=1e-12, atol=1e-14)
    # a pair of non-positive curvature is not kept
    assert not pairs.push(s_last, -y_last) and len(pairs) == 3


def _kinked(jump):
    """f = 1 + |x|^2 / 2 with a step of ``jump`` in the energy within |x| < 1e-5 of
    the minimum (an energy the arithmetic resolves no better, like a contact set
    changing by one quadrature point), gradient x exact."""

    def fun(x, order=1):
        f = 1.0 + 0.5 * float(x @ x) + (jump if np.abs(x).max() < 1e-5 else 0.0)
        if order < 2:
            return f, x.copy()
        return f, x.copy(), sp.identity(len(x), format="csr")

    return fun


def test_a_step_the_energy_cannot_resolve_is_taken_on_the_gradient():
    # the full step to 0 predicts a decrease of 2.7e-9 (below 1e-8 |f|) and
    # meets a rise of 2e-9: the gradient (3e-5 -> 0) decides
    res = newton_minimize(_kinked(2e-9), np.full(3, 3e-5), gtol=1e-12, max_chord=0)
    assert res.success, res.message
    assert res.gradient_norm == 0.0 and res.nit == 1


def test_a_resolvable_rise_is_still_refused():
    # a rise of 1e-7 |f| is above the energy's resolution: the iterates creep
    # up to the kink's edge (|x| = 1e-5) by backtracked steps and stop there, said so
    res = newton_minimize(_kinked(1e-7), np.full(3, 3e-5), gtol=1e-12, max_chord=0)
    assert not res.success and res.status == 3
    assert res.message == "line search cannot descend at iteration 28"
    assert res.gradient_norm == pytest.approx(1e-5, rel=1e-6)


def test_a_slide_along_one_direction_is_followed():
    # f = sum x^4 + 1e-6 |x|^2: Newton's steps all point at 0 and go a third of
    # the way (the quartic softens ahead); doubling the parallel ones takes them
    # two thirds of the way: far fewer iterations, the same minimum
    def fun(x, order=1):
        f = float(np.sum(x**4) + 1e-6 * x @ x)
        g = 4 * x**3 + 2e-6 * x
        if order < 2:
            return f, g
        return f, g, sp.diags(12 * x**2 + 2e-6, format="csr")

    x0 = np.array([1.0, 0.5])
    plain = newton_minimize(fun, x0, gtol=1e-10, max_chord=0, slide=False, eig_check=False)
    slid = newton_minimize(fun, x0, gtol=1e-10, max_chord=0, eig_check=False)
    assert plain.success and slid.success
    assert plain.nslide == 0 and slid.nslide > 0
    assert slid.nit <= 0.6 * plain.nit
    assert np.abs(slid.x).max() < 1e-3 and np.abs(plain.x).max() < 1e-3


def _chain(b):
    # f = x.A.x / 2 - b.x + sum x^4 / 4, A the 1-D Laplacian + I: sparse, convex
    n = b.size
    A = sp.diags([-np.ones(n - 1), 3 * np.ones(n), -np.ones(n - 1)], [-1, 0, 1], format="csr")

    def fun(x, order=1):
        f = float(0.5 * x @ (A @ x) - b @ x + np.sum(x**4) / 4)
        g = A @ x - b + x**3
        if order < 2:
            return f, g
        return f, g, (A + sp.diags(3 * x**2)).tocsr()

    return fun


def test_a_nearby_problem_starts_on_the_previous_factorisation():
    # the second problem (b moved by 1 %) is solved by chord steps on the first
    # one's factorised Hessian alone: no factorisation or Hessian of its own, the same
    # minimum as a fresh solve
    from dcone.linalg import SymmetricSolver

    rng = np.random.default_rng(0)
    b = rng.standard_normal(200)
    solver = SymmetricSolver()
    first = newton_minimize(_chain(b), np.zeros(200), gtol=1e-11, eig_check=False,
                            solver=solver)
    assert first.success and first.factorization is not None
    b2 = b * 1.01
    fresh = newton_minimize(_chain(b2), first.x, gtol=1e-11, eig_check=False)
    again = newton_minimize(_chain(b2), first.x, gtol=1e-11, eig_check=False, solver=solver,
                            factorization=first.factorization)
    assert fresh.success and again.success
    assert fresh.nfact >= 1 and again.nfact == 0 and again.nhev == 0 and again.nchord > 0
    assert again.factorization is first.factorization
    assert again.backend == first.backend is not None  # reported though it factorised nothing
    assert np.allclose(again.x, fresh.x, atol=1e-10)


def test_a_replaced_factorisation_is_not_used():
    # a factorisation its workspace has since replaced cannot be solved with: the
    # chord steps on it are skipped and Newton proceeds as without it (PARDISO's
    # workspace holds one factorisation; CHOLMOD's and SuperLU's are objects)
    pytest.importorskip("pypardiso")
    from dcone.linalg import SymmetricSolver

    b = np.linspace(-1.0, 1.0, 50)
    solver = SymmetricSolver("pardiso")
    first = newton_minimize(_chain(b), np.zeros(50), gtol=1e-11, eig_check=True, n_eig=2,
                            solver=solver)
    assert first.success and first.factorization is None  # the check factorised after it
    stale = newton_minimize(_chain(b), np.zeros(50), gtol=1e-11, eig_check=False,
                            solver=solver).factorization
    solver.factorize(sp.eye(50, format="csr"), require_pd=True)  # its workspace moves on
    res = newton_minimize(_chain(2 * b), np.zeros(50), gtol=1e-11, eig_check=False,
                          solver=solver, factorization=stale)
    ref = newton_minimize(_chain(2 * b), np.zeros(50), gtol=1e-11, eig_check=False,
                          backend="pardiso")
    assert res.success and res.nfact == ref.nfact and res.nit == ref.nit
    assert np.allclose(res.x, ref.x, atol=1e-12)


def test_first_shift_skips_the_unshifted_factorisation_of_a_singular_hessian():
    # f = sum_i q(x_{i+1} - x_i - c_i), q(d) = d^2 / 2 + d^4 / 4: invariant under a
    # translation, so H is singular at every x (as the lattice d-cone's under its
    # rotation). A fresh shift search starts at first_shift (relative to the largest
    # diagonal entry), never at the unshifted Hessian; without it, unshifted. (Later
    # steps start from the previous shift / 4, which may go below first_shift.)
    from dcone.linalg import SymmetricSolver

    c = np.linspace(-0.5, 0.5, 40)
    D = sp.diags([-np.ones(40), np.ones(40)], [0, 1], shape=(40, 41)).tocsr()

    def chain(x, order=1):
        d = D @ x - c
        f = float(np.sum(d**2 / 2 + d**4 / 4))
        g = D.T @ (d + d**3)
        if order < 2:
            return f, g
        return f, g, (D.T @ sp.diags(1 + 3 * d**2) @ D).tocsr()

    class Recording(SymmetricSolver):
        def factorize(self, A, require_pd=False, shift=0.0, precision=None):
            self.tried.append(shift / float(np.max(np.abs(A.diagonal()))))
            return super().factorize(A, require_pd, shift, precision)

    x0 = np.random.default_rng(1).standard_normal(41)
    for first_shift in (0.0, 1e-8):
        solver = Recording()
        solver.tried = []
        res = newton_minimize(chain, x0, gtol=1e-10, eig_check=True, n_eig=2, solver=solver,
                              first_shift=first_shift)
        assert res.success, res.message
        assert np.allclose(D @ res.x, c, atol=1e-9)  # every spring at its rest length
        assert solver.tried[0] == pytest.approx(first_shift, rel=1e-12, abs=0.0)
        if first_shift:
            assert min(solver.tried) > 0  # no unshifted factorisation at all
            # the shifted steps leave the zero mode alone; the unshifted Cholesky
            # of the singular H succeeded here on round-off and moved the chain by
            # ~10 along it (not asserted: that depends on the backend's round-off)
            assert abs(np.mean(res.x) - np.mean(x0)) < 1e-6


def _laplacian(n):
    """The 1-D Dirichlet Laplacian tridiag(-1, 2, -1): cond ~ 4 n^2 / pi^2."""
    one = np.ones(n)
    return sp.diags([-one[1:], 2 * one, -one[1:]], [-1, 0, 1], format="csr")


def _quadratic(A, b):
    """``fun(x, order)`` of f = x.A x / 2 - b.x."""
    def fun(x, order=1):
        Ax = A @ x
        f, g = 0.5 * x @ Ax - b @ x, Ax - b
        return (f, g) if order < 2 else (f, g, A)

    return fun


def test_a_single_precision_factor_solves_to_float32_accuracy():
    pytest.importorskip("pypardiso")
    from dcone.linalg import NotPositiveDefinite, SymmetricSolver

    n = 40  # the 2-D Laplacian on a 40 x 40 grid plus 0.1 I: cond ~ 80
    L1 = _laplacian(n)
    A = (sp.kron(sp.identity(n), L1) + sp.kron(L1, sp.identity(n))
         + 0.1 * sp.identity(n * n)).tocsr()
    b = np.random.default_rng(0).standard_normal(n * n)
    exact = SymmetricSolver("pardiso").factorize(A, require_pd=True).solve(b)
    solver = SymmetricSolver("pardiso", precision="single")
    fac = solver.factorize(A, require_pd=True)
    x = fac.solve(b)
    assert fac.precision == "single" and x.dtype == np.float64
    err = np.linalg.norm(x - exact) / np.linalg.norm(exact)
    # float32 (eps 6e-8) and not float64: above double's ~1e-15 cond, within
    # float32's cond * eps
    assert 1e-10 < err < 80 * 6e-8
    # the same workspace factorises in double when asked (the minimum check does)
    single = fac
    fac = solver.factorize(A, require_pd=True, precision="double")
    assert fac.precision == "double"
    assert np.linalg.norm(fac.solve(b) - exact) / np.linalg.norm(exact) < 1e-12
    # which replaces the float32 factor (released): its solve refuses
    with pytest.raises(RuntimeError, match="replaced by a later one"):
        single.solve(b)
    # its analysis was released too (the memory of both is never held): a float32
    # factorisation after it analyses again, to the same factor (the same
    # ordering: the same solution to the last bit)
    analyses = solver.n_analyses
    again = solver.factorize(A, require_pd=True).solve(b)
    assert solver.n_analyses == analyses + 1 and np.array_equal(again, x)
    # an indefinite matrix fails the single-precision Cholesky as the double one
    with pytest.raises(NotPositiveDefinite):
        solver.factorize(A - 0.2 * sp.identity(n * n), require_pd=True)


@pytest.mark.parametrize("scale", [1e39, 1e-39])
def test_single_precision_takes_matrices_beyond_float32_range(scale):
    # scale x the 1-D Laplacian: float32 would make it inf (1e39) or zero
    # (1e-39). The float32 factor is of the matrix scaled by a power of two,
    # each right-hand side too: one factorisation, the step passes its check
    # (before the scaling a 1e39 matrix's float32 Cholesky failed at every
    # shift up to 1e12 of the diagonal: 19 factorisations, measured)
    pytest.importorskip("pypardiso")
    import warnings

    n = 50
    A, b = scale * _laplacian(n), scale * np.ones(n)

    quadratic = _quadratic(A, b)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no overflow or underflow in a cast
        res = newton_minimize(quadratic, np.zeros(n), gtol=1e-11 * scale, eig_check=False,
                              backend="pardiso", factor_precision="single")
    assert res.success and res.nfact == 1 and res.factor_precision == "single"
    assert res.factorization.precision == "single"
    i = np.arange(1, n + 1)
    assert np.allclose(res.x, i * (n + 1 - i) / 2, rtol=1e-9)


def test_a_non_finite_single_precision_solve_falls_back_to_double(monkeypatch):
    # a float32 solve that comes out non-finite (refused by Factorization.solve)
    # is a failed step: redone in double, the solve goes on there
    pytest.importorskip("pypardiso")
    from dcone.linalg import Factorization, SymmetricSolver

    real = SymmetricSolver.factorize

    def factorize(self, A, require_pd=False, shift=0.0, precision=None):
        fac = real(self, A, require_pd, shift, precision)
        if fac.precision == "single":
            fac._solve = lambda b: np.full_like(b, np.nan)
        return fac

    monkeypatch.setattr(SymmetricSolver, "factorize", factorize)
    A, b = _laplacian(40), np.ones(40)

    quadratic = _quadratic(A, b)
    res = newton_minimize(quadratic, np.zeros(40), gtol=1e-10, eig_check=False,
                          backend="pardiso", factor_precision="single")
    assert res.success and res.factor_precision == "double" and res.nfact == 2
    assert isinstance(res.factorization, Factorization)
    i = np.arange(1, 41)
    assert np.allclose(res.x, i * (41 - i) / 2, rtol=1e-12)


def test_superlu_has_no_single_precision_and_says_so():
    from dcone.linalg import SymmetricSolver

    A = _laplacian(30)
    b = np.ones(30)
    fac = SymmetricSolver("splu", precision="single").factorize(A)
    assert fac.precision == "double"
    assert np.linalg.norm(A @ fac.solve(b) - b) < 1e-12


def test_an_unknown_factor_precision_is_refused():
    from dcone.linalg import SymmetricSolver

    with pytest.raises(ValueError, match=r"^precision = 'half' must be 'double' or 'single'$"):
        SymmetricSolver("splu", precision="half")
    # a refused precision replaces no factorisation
    solver = SymmetricSolver("splu")
    fac = solver.factorize(_laplacian(5))
    with pytest.raises(ValueError, match=r"^precision = 'float' must be"):
        solver.factorize(_laplacian(5), precision="float")
    assert solver.n_factorizations == 1 and fac.solve(np.ones(5)).shape == (5,)
    with pytest.raises(ValueError, match=r"^factor_precision = 'float' must be 'double' or "
                                         r"'single'$"):
        newton_minimize(_chain(np.zeros(3)), np.zeros(3), factor_precision="float")
    # the lattice solver refuses it whatever its method (cg and lbfgs factorise nothing)
    import lattice
    from dcone.params import SceneParams
    from lattice.dcone import solve_dcone

    with pytest.raises(ValueError, match=r"^factor_precision = 'half' must be"):
        solve_dcone(lattice.hexagon(3), SceneParams.from_tables(
            rim=dict(radius=2.0), sheet=dict(thickness=0.1), push=dict(deflection=0.1),
            solver=dict(method="cg", factor_precision="half")))


@pytest.mark.parametrize("n", [500, 30000])
def test_single_precision_newton_steps_are_checked_and_fall_back_to_double(n):
    # f = x.A x / 2 - 1.x with A the 1-D Laplacian: x_i = i (n + 1 - i) / 2.
    # n = 500 (cond 1e5): the float32 step's residual is within FORCING ||g||,
    # taken as it is, the chord steps on the float32 factor finish. n = 30000
    # (cond 3.6e8, 22 / float32's eps): refinement cannot reach it (measured:
    # 3 corrections, with either rounding of the factor tried; n = 20000 was
    # borderline and passed with one), so the step is redone in double
    # precision and the solve ends there
    pytest.importorskip("pypardiso")
    A, b = _laplacian(n), np.ones(n)

    quadratic = _quadratic(A, b)
    res = newton_minimize(quadratic, np.zeros(n), gtol=1e-6, eig_check=False, backend="pardiso",
                          factor_precision="single")
    assert res.success, res.message
    i = np.arange(1, n + 1)
    exact = i * (n + 1 - i) / 2
    assert np.max(np.abs(res.x - exact)) < 1e-6 * np.max(exact)
    if n == 500:
        assert res.factor_precision == "single" and res.nrefine == 0 and res.nfact == 1
    else:
        assert res.factor_precision == "double" and res.nrefine >= 1 and res.nfact == 2


def test_options_and_keywords_are_one_setting():
    # a NewtonOptions, the same settings by keyword, or options with keyword
    # overrides: the same run; a keyword that is no option is refused
    from dataclasses import FrozenInstanceError

    from dcone.newton import NewtonOptions

    opts = NewtonOptions(gtol=1e-12, max_step=1.0, max_chord=0, n_eig=2)
    by_options = newton_minimize(quartic, np.full(5, 4.0), opts)
    by_keywords = newton_minimize(quartic, np.full(5, 4.0), gtol=1e-12, max_step=1.0,
                                  max_chord=0, n_eig=2)
    overridden = newton_minimize(quartic, np.full(5, 4.0), NewtonOptions(gtol=1e-3),
                                 gtol=1e-12, max_step=1.0, max_chord=0, n_eig=2)
    for res in (by_keywords, overridden):
        assert res.keys() == by_options.keys()
        np.testing.assert_array_equal(res.x, by_options.x)
        assert (res.nit, res.nfev, res.nfact, res.message) == \
            (by_options.nit, by_options.nfev, by_options.nfact, by_options.message)
    with pytest.raises(FrozenInstanceError):
        opts.gtol = 1.0
    with pytest.raises(TypeError, match=r"^newton_minimize\(\) got an unexpected keyword "
                                        r"argument 'g_tol'$"):
        newton_minimize(quartic, np.full(5, 4.0), g_tol=1e-12)
    with pytest.raises(ValueError, match=r"^factor_precision = 'half' must be"):
        NewtonOptions(factor_precision="half")


def test_the_callback_sees_each_newton_step_and_can_stop():
    seen = []

    def callback(info):
        seen.append(info)
        return info["iteration"] == 2

    res = newton_minimize(quartic, np.full(3, 40.0), gtol=1e-14, max_step=1.0, max_chord=0,
                          callback=callback)
    assert not res.success and res.status == 5 and res.message == "stopped by callback"
    assert [info["iteration"] for info in seen] == [1, 2] and res.nit == 2
    assert set(seen[-1]) == {"iteration", "energy", "gradient_norm", "shift", "step", "alpha",
                             "x"}
    np.testing.assert_array_equal(seen[-1]["x"], res.x)
    assert seen[-1]["energy"] == res.fun and seen[-1]["step"] == 1.0


def test_lowest_eigenvalues_are_reproducible():
    # a seeded Lanczos start: the same matrix gives the same digits every call
    from dcone.linalg import lowest_eigenvalues

    n = 400
    A = sp.diags([-np.ones(n - 1), 2.0 * np.ones(n), -np.ones(n - 1)], [-1, 0, 1], format="csr")
    first = lowest_eigenvalues(A, 4)[0]
    np.testing.assert_array_equal(first, lowest_eigenvalues(A, 4)[0])
    exact = 2 - 2 * np.cos(np.pi * np.arange(1, 5) / (n + 1))
    np.testing.assert_allclose(first, exact, rtol=1e-6)


# stiffnesses spanning 1e17, as an Argyris plate's values, slopes and second
# derivatives on a graded mesh (docs/models.md, "The plate's shift is scaled per
# unknown")
STIFFNESS = np.logspace(3, -14, 18)


def _scaled_convex(x, order=1):
    # f = sum c_i (cosh(x_i - 1) - 1): convex, minimum at x = 1, curvature c_i there
    d = x - 1.0
    f = float(np.sum(STIFFNESS * (np.cosh(d) - 1.0)))
    g = STIFFNESS * np.sinh(d)
    if order < 2:
        return f, g
    return f, g, sp.diags(STIFFNESS * np.cosh(d)).tocsr()


def test_a_diagonal_shift_keeps_newton_quadratic_on_unknowns_of_many_scales():
    # the plate's first shift (1e-14 of the largest diagonal entry) as mu I is
    # 1e3 times the softest curvature: a steepest-descent step along it; as mu W
    # it is 1e-14 of every unknown's own
    x0 = np.full(STIFFNESS.size, 3.0)
    kw = dict(gtol=1e-10 * STIFFNESS.min(), maxiter=200, first_shift=1e-14, n_eig=2,
              max_chord=0)
    scaled = newton_minimize(_scaled_convex, x0, shift_scaling="diagonal", **kw)
    plain = newton_minimize(_scaled_convex, x0, **kw)
    assert scaled.success and np.allclose(scaled.x, 1.0, atol=1e-9)
    assert scaled.nit <= 10  # Newton from |x - 1| = 2 on cosh: ~6 steps
    assert plain.nit > 3 * scaled.nit


def _soft_double_well(x, order=1):
    # a stiff unknown a and a soft one y: f = 500 a^2 + 1e-14 (y^4 / 4 - y^2 / 2),
    # a saddle at the origin (curvature -1e-14 along y), minima at y = +-1
    a, y = x
    f = float(500 * a**2 + 1e-14 * (y**4 / 4 - y**2 / 2))
    g = np.array([1e3 * a, 1e-14 * (y**3 - y)])
    if order < 2:
        return f, g
    return f, g, sp.diags([1e3, 1e-14 * (3 * y**2 - 1)]).tocsr()


def test_a_diagonal_shift_finds_a_saddle_along_a_soft_unknown():
    x0 = np.array([1e-3, 0.0])  # g_y = 0 on the line y = 0: Newton stays on it
    plain = newton_minimize(_soft_double_well, x0, gtol=1e-22, n_eig=1)
    # eigenvalue -1e-14 of H lies above -eig_tol (1e-10): passed as a minimum
    assert plain.success and plain.x[1] == 0.0 and plain.escapes == 0
    scaled = newton_minimize(_soft_double_well, x0, gtol=1e-22, n_eig=1,
                             shift_scaling="diagonal")
    # relative to its own stiffness (W_yy = 1e-17) the mode is -1e3: a saddle, left
    assert scaled.success and scaled.escapes >= 1
    assert abs(scaled.x[1]) == pytest.approx(1.0, rel=1e-6)
    assert scaled.lowest_eigenvalues[0] > 0


def test_an_unknown_shift_scaling_is_refused():
    with pytest.raises(ValueError, match="shift_scaling = 'jacobi' must be 'identity' or "
                                         "'diagonal'"):
        newton_minimize(quartic, np.zeros(2), shift_scaling="jacobi")
