"""Sparse symmetric factorisations behind one small interface.

Backends, fastest first:

``pardiso``
    MKL PARDISO through ``pypardiso``: Cholesky (``mtype=2``) where a positive
    definite matrix is required -- it fails on an indefinite one, which is the
    Newton minimiser's test of its shift -- and the symmetric-indefinite LDL^T
    (``mtype=-2``) otherwise, which reports the inertia (numbers of positive
    and negative pivots).
``cholmod``
    CHOLMOD through ``cholespy``: Cholesky, so positive definiteness is known
    from whether it succeeds.
``splu``
    scipy's SuperLU, always available, slowest; it cannot tell the inertia.

PARDISO can also factorise in single precision (``precision="single"``: the
matrix rounded to float32, the factor and the triangular solves in float32,
right-hand sides and solutions converted): half the factor's memory traffic,
which is what bounds a solve. The solution's relative error is ~6e-8 cond(A)
(1.7e-6 at a shift of 1e-2 of the diagonal, 0.11 at 1e-8 near the d-cone's
minimum), so a caller that needs more refines it against the double-precision
matrix (the Newton minimiser does, :func:`dcone.newton._refined_step`); the
inertia a Cholesky reports is that of the rounded matrix.
"""

from __future__ import annotations

import functools

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla


class NotPositiveDefinite(np.linalg.LinAlgError):
    """Raised by :func:`factorize` with ``require_pd=True`` on an indefinite matrix."""


class SingularFactorization(np.linalg.LinAlgError):
    """Raised when the factorisation breaks down."""


def available_backends() -> list[str]:
    out = []
    try:
        _point_pypardiso_at_mkl()
        import pypardiso  # noqa: F401

        out.append("pardiso")
    except Exception:  # noqa: BLE001 - an optional backend may fail in many ways
        pass
    try:
        import cholespy  # noqa: F401

        out.append("cholmod")
    except Exception:  # noqa: BLE001
        pass
    out.append("splu")
    return out


class Factorization:
    """A factorised symmetric matrix.

    Attributes
    ----------
    backend : str
    n_positive, n_negative : int or None
        Inertia, when the backend knows it.
    precision : {"double", "single"}
        The factor's floating-point precision (solutions are float64 either way).
    """

    def __init__(self, backend, solve, n_positive=None, n_negative=None, precision="double"):
        self.backend = backend
        self._solve = solve
        self.n_positive = n_positive
        self.n_negative = n_negative
        self.precision = precision

    def solve(self, b: np.ndarray) -> np.ndarray:
        x = self._solve(np.ascontiguousarray(b, dtype=float))
        if not np.all(np.isfinite(x)):
            raise SingularFactorization("the factorised matrix is singular (non-finite solve)")
        return x


@functools.cache
def _point_pypardiso_at_mkl() -> None:
    """Set ``PYPARDISO_MKL_RT`` to the environment's libmkl_rt (once per process).

    Without it pypardiso searches ``sys.prefix`` recursively for the library
    on every ``PyPardisoSolver()`` -- one of which its import makes -- which
    is slow in a virtual environment.
    """
    import glob
    import os
    import sys

    if "PYPARDISO_MKL_RT" in os.environ:
        return
    found = sorted(glob.glob(f"{sys.prefix}/lib/libmkl_rt.so*"), key=len)
    if found:
        os.environ["PYPARDISO_MKL_RT"] = found[0]


def _pardiso_solver(single: bool = False):
    """A fresh PyPardisoSolver without pypardiso's recursive library search."""
    _point_pypardiso_at_mkl()  # before the import: pypardiso makes a solver there
    from pypardiso import PyPardisoSolver

    solver = PyPardisoSolver(mtype=-2)
    # PARDISO's defaults set explicitly, except iparm(8) = 0: iterative refinement
    # only when pivots were perturbed. The defaults (iparm(1) = 0) refined every
    # solve twice, which neither Newton (self-correcting) nor shift-invert
    # Lanczos needs from a stable factorisation
    iparm = solver.iparm
    iparm[:] = 0
    iparm[0] = 1  # iparm(1): these values, not the defaults
    iparm[1] = 2  # iparm(2): nested dissection (METIS)
    iparm[7] = 0  # iparm(8): refine only after perturbed pivots
    iparm[9] = 8  # iparm(10): pivot perturbation 1e-8
    iparm[20] = 1  # iparm(21): Bunch-Kaufman pivoting
    iparm[34] = 1  # iparm(35): zero-based indices, as scipy's (see _pardiso_call)
    iparm[27] = int(single)  # iparm(28): single precision (float32 arrays)
    return solver


def _pardiso_call(solver, phase: int, A: sp.csr_matrix, b: np.ndarray) -> np.ndarray:
    """One PARDISO phase on the upper-triangle CSR ``A`` (int32, zero-based).

    ``A.data`` and ``b`` are float32 for a single-precision workspace
    (iparm(28) = 1), float64 otherwise.

    Calls MKL through pypardiso's loaded library directly: its own wrapper
    copies both index arrays to one-based int32 on every call.
    """
    import ctypes

    from pypardiso.pardiso_wrapper import PyPardisoError

    i32 = ctypes.POINTER(ctypes.c_int32)
    dtype = _real(bool(solver.iparm[27]))
    if not (A.data.dtype == b.dtype == dtype):  # ctypes reads the buffers raw
        raise TypeError(f"PARDISO workspace takes {np.dtype(dtype).name} arrays, got "
                        f"{A.data.dtype.name} and {b.dtype.name}")
    real = ctypes.POINTER(np.ctypeslib.as_ctypes_type(dtype))
    x = np.zeros_like(b)
    err = ctypes.c_int32(0)
    solver._mkl_pardiso(
        solver.pt.ctypes.data_as(ctypes.POINTER(solver._pt_type[0])),
        ctypes.byref(ctypes.c_int32(1)), ctypes.byref(ctypes.c_int32(1)),
        ctypes.byref(ctypes.c_int32(solver.mtype)), ctypes.byref(ctypes.c_int32(phase)),
        ctypes.byref(ctypes.c_int32(A.shape[0])), A.data.ctypes.data_as(real),
        A.indptr.ctypes.data_as(i32), A.indices.ctypes.data_as(i32),
        solver.perm.ctypes.data_as(i32), ctypes.byref(ctypes.c_int32(b.shape[1])),
        solver.iparm.ctypes.data_as(i32), ctypes.byref(ctypes.c_int32(solver.msglvl)),
        b.ctypes.data_as(real), x.ctypes.data_as(real), ctypes.byref(err))
    if err.value != 0:
        raise PyPardisoError(err.value)
    return x


def _power_of_two_scale(a: np.ndarray, base: float = 2.0) -> float:
    """base^-round(log_base max |a|), a power of two for base 2 or 4: exact."""
    amax = float(np.max(np.abs(a), initial=0.0))
    if not (amax > 0 and np.isfinite(amax)):
        return 1.0
    return float(base ** -np.round(np.log(amax) / np.log(base)))


def _real(single: bool):
    """The floating-point type of a PARDISO workspace's arrays."""
    return np.float32 if single else np.float64


def _kept(a: np.ndarray) -> np.ndarray:
    """``a`` itself where it is read-only (it cannot change), else a copy."""
    return a if not a.flags.writeable else a.copy()


def _same_pattern(indptr, indices, indptr2, indices2) -> bool:
    """Whether two CSR patterns are equal: the same read-only arrays, or equal ones."""
    if indptr is indptr2 and indices is indices2 and not indices.flags.writeable \
            and not indptr.flags.writeable:
        return True
    return (len(indices) == len(indices2) and np.array_equal(indptr, indptr2)
            and np.array_equal(indices, indices2))


def check_precision(precision, name: str = "precision") -> None:
    """Refuse a factorisation precision other than "double" or "single", by ``name``."""
    if precision not in ("double", "single"):
        raise ValueError(f"{name} = {precision!r} must be 'double' or 'single'")


class SymmetricSolver:
    """Reusable factorisation workspace for a sequence of symmetric matrices.

    With the ``pardiso`` backend the symbolic analysis (fill-reducing ordering)
    is done once per sparsity pattern and reused by every later
    :meth:`factorize` of a matrix with the same pattern (PARDISO phase 22 only).

    Parameters
    ----------
    backend : {"auto", "pardiso", "cholmod", "splu"}
    precision : {"double", "single"}
        Default precision of :meth:`factorize`'s factors. "single" is PARDISO's
        float32 factorisation (module docstring) of the matrix scaled by a
        power of two (any matrix of finite entries fits float32's range); the
        other backends factorise in double precision whatever is asked (see
        ``Factorization.precision``).
        One PARDISO workspace per matrix type and precision.
    """

    def __init__(self, backend: str = "auto", precision: str = "double"):
        check_precision(precision)
        self.precision = precision
        self.backend = available_backends()[0] if backend == "auto" else backend
        if self.backend not in ("pardiso", "cholmod", "splu"):
            raise ValueError(f"unknown factorisation backend {backend!r}")
        self._solvers = {}  # PARDISO workspace per matrix type and precision
        self._patterns = {}
        self._holding = set()  # the workspaces holding a numerical factor
        self._upper_map = None
        self._factored = None  # the matrix of the current PARDISO factorisation
        self.n_analyses = 0
        self.n_factorizations = 0

    def factorize(self, A: sp.spmatrix, require_pd: bool = False,
                  shift: float | np.ndarray = 0.0, precision: str | None = None
                  ) -> Factorization:
        """Factorise ``A + diag(shift)`` (A symmetric, both triangles stored).

        ``shift`` is a number (``A + shift I``) or an (n,) array of diagonal
        shifts. ``precision`` overrides the workspace's default for this
        factorisation.

        Raises
        ------
        NotPositiveDefinite
            With ``require_pd`` when A is not positive definite (not checked by splu).
        SingularFactorization
            When the factorisation breaks down.
        """
        if precision is not None:
            check_precision(precision)  # before the count: a refused call replaces nothing
        A = sp.csr_matrix(A)
        n = A.shape[0]
        self.n_factorizations += 1
        if self.backend == "pardiso":
            single = (precision or self.precision) == "single"
            return self._factorize_pardiso(self._upper(A, shift), n, require_pd, single)
        if np.any(shift):
            A = A + _shift_matrix(shift, n)
        if self.backend == "cholmod":
            from cholespy import CholeskySolverD, MatrixType

            lower = sp.tril(A, format="csc")
            try:
                chol = CholeskySolverD(
                    n,
                    lower.indptr.astype(np.int32),
                    lower.indices.astype(np.int32),
                    lower.data.astype(float),
                    MatrixType.CSC,
                )
            except ValueError as exc:
                if require_pd:
                    raise NotPositiveDefinite(str(exc)) from exc
                return SymmetricSolver("splu").factorize(A)

            def solve(b, chol=chol):
                x = np.zeros_like(b)
                chol.solve(b, x)
                return x

            return Factorization("cholmod", solve, n, 0)
        try:
            lu = spla.splu(A.tocsc(), permc_spec="MMD_AT_PLUS_A")
        except RuntimeError as exc:
            raise SingularFactorization(f"SuperLU factorisation failed: {exc}") from exc
        return Factorization("splu", lu.solve)

    def _upper(self, A: sp.csr_matrix, shift: float) -> sp.csr_matrix:
        """The upper triangle of ``A + shift I`` (sorted CSR), as PARDISO takes it.

        A Newton solve factorises many matrices on one pattern: the selection
        of the upper entries and the diagonal's slots are kept for the last
        pattern seen. A pattern whose index arrays are read-only (those of
        :class:`dcone.assembly.BlockAssembler`, shared by all its matrices) is
        recognised by the arrays themselves and kept by reference; any other
        is compared with a copy kept of it.
        """
        c = self._upper_map
        if not (c is not None and _same_pattern(c[0], c[1], A.indptr, A.indices)):
            if not A.has_canonical_format:  # sorted, duplicates summed
                A = A.copy()
                A.sum_duplicates()
            rows = np.repeat(np.arange(A.shape[0], dtype=np.int32), np.diff(A.indptr))
            keep = A.indices >= rows
            indptr = np.concatenate(([0], np.cumsum(np.bincount(rows[keep],
                                                                minlength=A.shape[0]))))
            del rows
            indptr = indptr.astype(np.int32)
            indices = A.indices[keep].astype(np.int32)
            for a in (indptr, indices):  # shared by every upper triangle made here
                a.flags.writeable = False
            diag = indptr[:-1]  # sorted: each upper row starts at its diagonal
            has_diag = bool(np.all(np.diff(indptr) > 0)
                            and np.array_equal(indices[diag], np.arange(A.shape[0])))
            c = self._upper_map = (_kept(A.indptr), _kept(A.indices), keep, indptr,
                                   indices, diag if has_diag else None)
        _, _, keep, indptr, indices, diag = c
        if diag is None:  # a structurally missing diagonal entry: the slow way
            upper = sp.triu(A + _shift_matrix(shift, A.shape[0]), format="csr")
            upper.sort_indices()
            return upper
        data = A.data[keep].astype(float, copy=False)  # a new array: the selection's
        if np.any(shift):
            data[diag] += shift
        return sp.csr_matrix((data, indices, indptr), shape=A.shape)

    def _factorize_pardiso(self, upper, n, require_pd, single=False):
        from pypardiso.pardiso_wrapper import PyPardisoError

        # a definiteness test by Cholesky (mtype 2; fails with error -4 on an
        # indefinite matrix, cheaper than the LDL^T), else the symmetric-
        # indefinite LDL^T with its inertia (mtype -2); one workspace each
        mtype = 2 if require_pd else -2
        # float32 holds 1e-38 ... 3.4e38: the matrix is scaled by the power of four
        # nearest 1 / max |A| (its Cholesky factor then by a power of two: the
        # same float32 mantissas, the same factor wherever the unscaled matrix
        # was in range), and each right-hand side by a power of two, so that
        # neither overflows nor underflows
        scale = _power_of_two_scale(upper.data, 4.0) if single else 1.0
        dtype = _real(single)
        # contiguous, in the workspace's type: ctypes reads it raw
        if single:  # in place: the upper triangle's values are a copy of its own
            upper.data *= scale
        upper.data = np.ascontiguousarray(upper.data, dtype=dtype)
        key = (mtype, single)
        solver = self._solvers.get(key)
        if solver is None:
            solver = self._solvers[key] = _pardiso_solver(single)
            solver.set_matrix_type(mtype)
        if not (upper.indptr.dtype == upper.indices.dtype == np.int32):
            upper = sp.csr_matrix((upper.data, upper.indices.astype(np.int32),
                                   upper.indptr.astype(np.int32)), shape=upper.shape)
        if not np.all(np.diff(upper.indptr)):
            raise SingularFactorization("the matrix has an empty row")
        old = self._patterns.get(key)
        same = old is not None and _same_pattern(old[0], old[1], upper.indptr, upper.indices)
        # a new factorisation replaces every earlier one (their solves refuse,
        # below), so the other workspaces are released, their analyses too
        # (PARDISO phase -1; the next factorisation there analyses again): the
        # float32 Newton factor and the minimum check's float64 one, and their
        # orderings and symbolic factors (2.3 kB a vertex each on a large
        # lattice), are not held at once -- the largest part of the peak memory
        for other in self._holding - {key}:
            self._release(other)
        self._holding = {key}
        # the matrix of the factorisation this one replaces: its solves refuse
        # from now on, so it need not be held (a lattice's upper triangle in
        # float32 is 0.24 kB a vertex, the previous outer pass's kept through
        # the minimum check otherwise)
        self._factored = None
        rhs = np.zeros((n, 1), dtype=dtype)
        try:
            if not same:
                _pardiso_call(solver, 11, upper, rhs)
                self._patterns[key] = (_kept(upper.indptr), _kept(upper.indices))
                self.n_analyses += 1
            _pardiso_call(solver, 22, upper, rhs)
        except PyPardisoError as exc:
            if mtype == 2 and exc.value == -4:
                raise NotPositiveDefinite("Cholesky factorisation met a non-positive pivot") \
                    from exc
            self._patterns.pop(key, None)
            raise SingularFactorization(f"PARDISO factorisation failed: {exc}") from exc
        if mtype == 2:
            n_pos, n_neg = n, 0
        else:
            n_pos, n_neg = int(solver.iparm[21]), int(solver.iparm[22])
        token = self.n_factorizations
        self._factored = upper  # PARDISO's solves take it (its pointers) too

        def solve(b, solver=solver, token=token):
            if token != self.n_factorizations:
                raise RuntimeError("this factorisation was replaced by a later one")
            upper = self._factored
            rhs = b.reshape(n, -1)
            if not single:
                return _pardiso_call(solver, 33, upper, np.asfortranarray(rhs)).reshape(b.shape)
            # (scale A) y = s b: x = y scale / s
            s = _power_of_two_scale(rhs)
            y = _pardiso_call(solver, 33, upper, np.asfortranarray(rhs * s, dtype=np.float32))
            return (y.astype(float) * (scale / s)).reshape(b.shape)

        return Factorization("pardiso", solve, n_pos, n_neg,
                             "single" if single else "double")

    def _release(self, key) -> None:
        """Free workspace ``key``'s factor and analysis (PARDISO phase -1).

        Where freed memory is kept for reuse (:func:`dcone.runtime.keep_freed_memory`)
        the heap's free pages are then given back (:func:`dcone.runtime.release_freed_memory`):
        the next factor is of the other precision, a different size, which the
        freed one's pages would not hold, so that they would stay resident
        beside it (at R_p = 60 the minimum check's peak is then 70 MB lower).
        """
        from dcone.runtime import release_freed_memory

        real = _real(key[1])
        empty = sp.csr_matrix((np.zeros(0, dtype=real), np.zeros(0, dtype=np.int32),
                               np.zeros(1, dtype=np.int32)), shape=(0, 0))
        _pardiso_call(self._solvers[key], -1, empty, np.zeros((0, 1), dtype=real))
        self._patterns.pop(key, None)
        release_freed_memory()

    def __del__(self):
        for solver in getattr(self, "_solvers", {}).values():
            try:
                solver.free_memory(everything=True)
            except Exception:  # noqa: BLE001 - interpreter shutdown
                pass


def factorize(A: sp.spmatrix, backend: str = "auto", require_pd: bool = False) -> Factorization:
    """Factorise a sparse symmetric matrix once (see :class:`SymmetricSolver`)."""
    solver = SymmetricSolver(backend)
    fac = solver.factorize(A, require_pd)
    fac._owner = solver  # keep the workspace alive as long as the factorisation
    return fac


def lowest_eigenvalues(
    A: sp.spmatrix, k: int = 4, shift: float = 1e-8, backend: str = "auto", tol: float = 1e-6,
    max_shift: float = 1e12, solver: SymmetricSolver | None = None,
):
    """The ``k`` lowest eigenvalues of a sparse symmetric matrix.

    Shift-invert Lanczos (``scipy.sparse.linalg.eigsh``) about ``-s`` on one
    factorisation of ``A + s I``. Where the backend can tell definiteness
    (PARDISO's inertia, CHOLMOD's Cholesky; not SuperLU), ``s`` starts at
    ``shift`` and is raised four-fold until ``A + s I`` is positive definite:
    then every eigenvalue lies above ``-s`` and the ones nearest ``-s`` are the
    lowest, a negative one included. (With a fixed shift
    an eigenvalue far below ``-s`` would be farther from ``-s`` than the small
    positive ones and be missed: a saddle taken for a minimum.) The first ``s``
    sits below the soft modes of interest (1e-11 ... 1e-7 here), so their
    images ``1 / (lambda + s)`` are well separated and Lanczos needs ~20
    solves; ``s`` stays above PARDISO's pivot perturbation (1e-8 relative).

    Parameters
    ----------
    A : (n, n) sparse symmetric matrix
    k : int
    shift : float
        First shift ``s`` (units of A). The Newton minimiser's check passes its
        ``eig_tol`` (1e-10), below the thin sheets' soft modes: at 1e-8 three
        modes at 1.17-1.19e-10 had images within 2e-4 of each other and took
        893 solves instead of 99.
    backend : str
        Factorisation backend (:class:`SymmetricSolver`).
    tol : float
        Accuracy of the eigenvalues relative to the first shift: ``eigsh``
        resolves 1 / (lambda + s) to a relative ``tol shift / s`` (not below
        machine epsilon), so |d lambda| ~ tol shift (1 + lambda / s): ~tol shift
        for the modes that decide a minimum (|lambda| <~ s) whether or not s
        was raised, far below any ``eig_tol``, above a floor of ~eps
        (||A|| + s) from the factorisation itself. 1e-6 rather than 1e-8: the
        same four eigenvalues of the paper lattice's minimum to every printed
        digit in 18-23 instead of 23 solves, and of the FEM d-cone's at mesh 4
        (two soft modes 1 % apart) in 85-91 instead of 119.
    max_shift : float
        Give up (``SingularFactorization``) when ``s`` would exceed this.
    solver : SymmetricSolver, optional
        A workspace to factorise in (the Newton minimiser's: its symbolic
        analysis of the pattern is reused); it replaces that workspace's
        earlier factorisations. Default: a new one for ``backend``.

    Returns
    -------
    values : (k,) array, ascending
    vectors : (n, k) array
    """
    solver = SymmetricSolver(backend) if solver is None else solver
    fac, s = definite_factorization(A, shift, solver, max_shift)
    return shift_invert_eigenvalues(fac, A.shape[0], s, k, shift, tol)


def definite_factorization(A: sp.spmatrix, shift: float, solver: SymmetricSolver,
                           max_shift: float = 1e12, weights: np.ndarray | None = None
                           ) -> tuple[Factorization, float]:
    """The double-precision Cholesky factor of ``A + s M`` at the first ``s`` of
    ``shift, 4 shift, 16 shift, ...`` that is positive definite, and ``s``
    (:func:`lowest_eigenvalues`' first half: a caller that lets go of ``A``
    once it is factorised -- the Newton minimiser's check -- holds only the
    factor through the Lanczos iteration). M is the identity, or diag(``weights``)
    (n,) positive.

    Raises
    ------
    SingularFactorization
        When ``s`` would exceed ``max_shift``.
    """
    s = shift
    while True:
        try:
            # double precision whatever the workspace's default: shift-invert
            # Lanczos needs the inverse to ~tol, not to a float32 factor's error
            shifts = s if weights is None else s * weights
            return solver.factorize(A, require_pd=True, shift=shifts, precision="double"), s
        except NotPositiveDefinite:
            s *= 4.0
        if s > max_shift:
            raise SingularFactorization(f"no shift up to {max_shift:g} makes the matrix definite")


def shift_invert_eigenvalues(fac: Factorization, n: int, s: float, k: int = 4,
                             shift: float = 1e-8, tol: float = 1e-6,
                             weights: np.ndarray | None = None):
    """The ``k`` eigenvalues nearest ``-s`` of the n x n matrix A factorised (with
    its shift ``s``) in ``fac``: shift-invert Lanczos (:func:`lowest_eigenvalues`'
    second half; ``shift`` the first shift tried, which sets the accuracy).

    With ``weights`` (n,) positive, of the generalised problem A v = lambda M v,
    M = diag(weights), ``fac`` being that of A + s M
    (:func:`definite_factorization` with the same ``weights``): eigenvalues
    relative to M, whose signs are A's (Sylvester's law of inertia), and
    eigenvectors M-orthonormal.

    Returns ``(values (k,) ascending, vectors (n, k))``.
    """
    k = min(k, n - 1)
    op = spla.LinearOperator((n, n), matvec=fac.solve, dtype=float)
    M = None if weights is None else spla.LinearOperator(
        (n, n), matvec=lambda x: weights * np.ravel(x), dtype=float)
    # the matrix itself is not needed: in shift-invert mode ARPACK applies only
    # the inverse (``OPinv``); this operator gives eigsh its shape and type
    shape_only = spla.LinearOperator((n, n), matvec=_not_applied, dtype=float)
    # a seeded start vector: ARPACK's own is drawn from OS entropy, which made the
    # eigenvalues' last digits, and so a saddle escape's path, differ run to run
    v0 = np.random.default_rng(0).standard_normal(n)
    vals, vecs = spla.eigsh(shape_only, k=k, M=M, sigma=-s, which="LM", OPinv=op,
                            tol=max(tol * shift / s, np.finfo(float).eps),
                            ncv=min(n, max(2 * k + 4, 12)), v0=v0)
    order = np.argsort(vals)
    return vals[order], vecs[:, order]


def _shift_matrix(shift, n: int) -> sp.csr_matrix:
    """diag(shift) as a sparse matrix: ``shift`` a number or an (n,) array."""
    return sp.diags(np.broadcast_to(np.asarray(shift, dtype=float), (n,)), format="csr")


def _not_applied(x):
    raise RuntimeError("shift-invert Lanczos applied the matrix itself")
