"""Vectorised assembly of the FvK energy, residual and tangent on a fixed mesh.

The reference configuration never changes, so every basis function's gradient
and Hessian at every quadrature point is evaluated once (by scikit-fem) and the
parts of the tangent that do not depend on the state -- the linear membrane
block of u and the whole bending block of w -- are integrated once, and their
sparse values scattered once. Each evaluation then only contracts the
state-dependent terms (compiled contractions and batched matrix products),
the gradient scattered by one ``bincount``, the tangent's blocks added onto
the fixed sparsity pattern's values by one compiled pass.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from dcone.assembly import BlockAssembler


@njit(cache=True)
def _contract_functions(D, x, out):  # pragma: no cover - compiled
    """``out[b, e, q] = sum_i D[i, b, e, q] x[i, e]``: a field's gradient at the
    quadrature points from the element functions' gradients D (n, 2, E, Q)."""
    n, B, E, Q = D.shape
    out[...] = 0.0
    for i in range(n):
        for b in range(B):
            for e in range(E):
                xi = x[i, e]
                for q in range(Q):
                    out[b, e, q] += D[i, b, e, q] * xi


@njit(cache=True)
def _project_functions(D, F, out):  # pragma: no cover - compiled
    """``out[i, e] = sum_{b, q} D[i, b, e, q] F[b, e, q]``: the element forces of
    a flux F (2, E, Q) (weights folded in) on the functions' gradients D."""
    n, B, E, Q = D.shape
    for i in range(n):
        for e in range(E):
            acc = 0.0
            for b in range(B):
                for q in range(Q):
                    acc += D[i, b, e, q] * F[b, e, q]
            out[i, e] = acc


@njit(cache=True)
def _two_term(A, B, a, b, out, offset):  # pragma: no cover - compiled
    """``out[e, i, offset + q] = A[e, i, q] a[e, q] + B[e, i, q] b[e, q]``: a
    pair of per-point coefficients on the element functions' gradient
    components, in one pass (no temporaries)."""
    E, n, Q = A.shape
    for e in range(E):
        for i in range(n):
            for q in range(Q):
                out[e, i, offset + q] = A[e, i, q] * a[e, q] + B[e, i, q] * b[e, q]


@njit(cache=True)
def _scatter_coupled(data, slot, K_uw, K_ww):  # pragma: no cover - compiled
    """Add the state-dependent element blocks into the CSR ``data``: K_uw at
    (u, w) and its transpose at (w, u), K_ww at (w, w), of each element's
    (n_u + n_w)^2 block in ``slot`` (row-major, u dofs first, -1 on a fixed
    dof)."""
    E, m, nw = K_uw.shape
    n = m + nw
    for e in range(E):
        base = e * n * n
        for i in range(m):
            for j in range(nw):
                v = K_uw[e, i, j]
                k = slot[base + i * n + m + j]
                if k >= 0:
                    data[k] += v
                k = slot[base + (m + j) * n + i]
                if k >= 0:
                    data[k] += v
        for i in range(nw):
            row = base + (m + i) * n + m
            for j in range(nw):
                k = slot[row + j]
                if k >= 0:
                    data[k] += K_ww[e, i, j]


class FvKAssembler:
    """Energy, gradient and Hessian of the FvK plate for a vector Lagrange x plate basis.

    Parameters
    ----------
    basis : skfem CellBasis
        ``ElementVector(ElementTriP3()) * ElementTriMorley()`` or ``* ArgyrisElement()``
        (any vector Lagrange u times a scalar w element with value, grad and hess).
    young_2d, poisson, bending, gaussian : float
        Y h, nu, D and kappa_G.
    pressure : float
        Uniform load q along +z.
    free : (N,) bool array
        Degrees of freedom kept in the Hessian.
    extra : sequence of (B, n) int arrays, optional
        Dofs of further element terms added to the tangent (the rim contact's
        facets), so that their blocks land on the same fixed pattern: a sum of
        two sparse matrices would change the pattern with the contact set, and
        each change costs a new symbolic factorisation.
    """

    def __init__(self, basis, young_2d, poisson, bending, gaussian, pressure, free, extra=()):
        self.c = young_2d / (1 - poisson**2)
        self.nu = poisson
        D, KG = bending, gaussian
        self.dx = basis.dx  # (E, Q)
        self.dofs = basis.element_dofs  # (L, E)
        L = self.dofs.shape[0]
        is_w = np.array([np.abs(np.asarray(basis.basis[i][1])).max() > 0
                         or np.abs(basis.basis[i][1].grad).max() > 0 for i in range(L)])
        self.iu = np.flatnonzero(~is_w)
        self.iw = np.flatnonzero(is_w)
        GU = np.stack([basis.basis[i][0].grad for i in self.iu])  # (nu, 2, 2, E, Q)
        # each vector Lagrange function moves one component a: keep only its
        # scalar gradient (nu, 2, E, Q), half of GU (zero on the other half)
        comp = np.argmax(np.abs(GU).max(axis=(2, 3, 4)), axis=1)
        if np.abs(GU[np.arange(len(self.iu)), 1 - comp]).max() > 0:
            raise ValueError("FvKAssembler needs a vector Lagrange u: every u basis "
                             "function moving one component")
        self._u_comp = [np.flatnonzero(comp == a) for a in range(2)]
        self._DU = [np.ascontiguousarray(GU[sel, a]) for a, sel in enumerate(self._u_comp)]
        SGU = 0.5 * (GU + np.swapaxes(GU, 1, 2))
        self.GW = np.stack([basis.basis[i][1].grad for i in self.iw])  # (nw, 2, E, Q)
        HW = np.stack([basis.basis[i][1].hess for i in self.iw])  # (nw, 2, 2, E, Q)
        VW = np.stack([np.asarray(basis.basis[i][1]) for i in self.iw])  # (nw, E, Q)
        dx = self.dx
        S_GU = self._stress(SGU)
        self.K_uu = np.einsum("iabeq,jabeq,eq->eij", S_GU, SGU, dx, optimize=True)
        trH = HW[:, 0, 0] + HW[:, 1, 1]
        cofH = np.stack([np.stack([HW[:, 1, 1], -HW[:, 1, 0]], 1),
                         np.stack([-HW[:, 0, 1], HW[:, 0, 0]], 1)], 1)
        # element-major (E, n, n), as the Hessian's blocks are filled
        self.K_bend = (D * np.einsum("ieq,jeq,eq->eij", trH, trH, dx, optimize=True)
                       + KG * np.einsum("iabeq,jabeq,eq->eij", cofH, HW, dx, optimize=True))
        self.f_q = pressure * np.einsum("ieq,eq->ie", VW, dx)
        self.pressure = pressure
        self._w_const = constant_dofs(basis)[self.dofs[self.iw]]  # (nw, E)
        self._w_count = self._w_const.sum(axis=0)
        # element-major copies for the tangent, sqrt(dx) folded in (state-free):
        # G_a (E, nw, Q) the w gradients, Gr (E, nw, 2Q) both side by side (a
        # copy, not views of Gr's halves: the compiled passes over strided views
        # took 45-48 against 38 ms a tangent), and S_ab (E, nu, Q) the u
        # functions' membrane stresses, S_10 the same array as S_01 (S_GU is
        # symmetric exactly)
        sq = np.sqrt(dx)
        self._G = [np.ascontiguousarray(np.moveaxis(self.GW[:, a] * sq, 1, 0)) for a in range(2)]
        self._Gr = np.concatenate(self._G, axis=2)
        S01 = np.ascontiguousarray(np.moveaxis(S_GU[:, 0, 1] * sq, 1, 0))
        self._S = [[np.ascontiguousarray(np.moveaxis(S_GU[:, a, a] * sq, 1, 0)) if a == b
                    else S01 for b in range(2)] for a in range(2)]
        self._const = None  # CSR data of the state-free blocks (K_uu, bending)
        self.order = np.concatenate([self.iu, self.iw])
        # per local function: the field it moves (0, 1: u_x, u_y; 2: w) and its
        # row in the element blocks (the u functions first, then the w ones)
        self.local_component = np.full(L, 2, dtype=np.int64)
        for a in range(2):
            self.local_component[self.iu[self._u_comp[a]]] = a
        self.local_position = np.empty(L, dtype=np.int64)
        self.local_position[self.order] = np.arange(L)
        self.N = basis.N
        ordered = self.dofs[self.order]  # (u, w) rows: the gradient's and the blocks' order
        self._grad_dofs = ordered.ravel()
        self.n_extra = len(extra)
        self.assembler = BlockAssembler([ordered.T, *extra], basis.N, 1, free)
        self._last = None  # (x, fields(x)) of the last state

    def _stress(self, e):
        tr = e[..., 0, 0, :, :] + e[..., 1, 1, :, :] if e.ndim == 5 else e[0, 0] + e[1, 1]
        out = (1 - self.nu) * e
        if e.ndim == 5:
            out[:, 0, 0] += self.nu * tr
            out[:, 1, 1] += self.nu * tr
        else:
            out[0, 0] += self.nu * tr
            out[1, 1] += self.nu * tr
        return self.c * out

    def fields(self, x):
        """Element values of x, grad w, the strain E and the stress N at the
        quadrature points, the bending forces K_bend x_w and the w dofs they are
        taken of (each element's less its mean height); kept for the last
        x (a Newton evaluation asks for energy, gradient and tangent at one
        state: one computation, not three)."""
        if self._last is not None and np.array_equal(self._last[0], x):
            return self._last[1]
        out = self._fields(x)
        for a in out:
            a.flags.writeable = False  # shared by the callers: read only
        self._last = (np.array(x, copy=True), out)
        return out

    def _fields(self, x):
        xe = x[self.dofs]
        xu, xw = xe[self.iu], xe[self.iw]
        n_e, Q = self.dx.shape
        gU = np.empty((2, 2, n_e, Q))  # gU[a, b] = d u_a / d x_b
        for a in range(2):
            _contract_functions(self._DU[a], xu[self._u_comp[a]], gU[a])
        gW = np.empty((2, n_e, Q))
        _contract_functions(self.GW, xw, gW)
        E = 0.5 * (gU + np.swapaxes(gU, 0, 1)) + 0.5 * gW[:, None] * gW[None, :]
        N = self._stress(E)
        # the bending forces K_bend x_w (ie), the gradient's, and the energy's
        # 1/2 x_w . K_bend x_w, of w less each element's mean height: K_bend
        # annihilates a constant, but the punch's small elements (rho / 10) carry
        # value dofs of the push's height (~3 a) in entries of ~D / l^2, and the
        # quadratic form's cancelling sum of those lost ~1e-8 of the energy
        xr = self._relative_w(xw)
        Kw = np.matmul(self.K_bend, xr.T[:, :, None])[:, :, 0].T
        return xu, xw, gW, E, N, Kw, xr

    def _relative_w(self, xw):
        """Element w dofs (nw, E) less the element's mean height (its value dofs')."""
        return xw - self._w_const * ((self._w_const * xw).sum(axis=0) / self._w_count)

    def energy(self, x):
        """(stretch, bend, pressure work) energies."""
        xu, xw, gW, E, N, Kw, xr = self.fields(x)
        stretch = 0.5 * np.einsum("abeq,abeq,eq->", N, E, self.dx)
        bend = 0.5 * float(np.einsum("ie,ie->", xr, Kw))
        load = -float(np.einsum("ie,ie->", self.f_q, xw)) if self.pressure else 0.0
        return float(stretch), float(bend), load

    def gradient(self, x):
        xu, xw, gW, E, N, Kw, _ = self.fields(x)
        Ndx = N * self.dx  # N is symmetric, so N : sym(grad phi_u) = N_ab d_b phi_a
        ru = np.empty(xu.shape)
        for a in range(2):
            out = np.empty((len(self._u_comp[a]), xu.shape[1]))
            _project_functions(self._DU[a], Ndx[a], out)
            ru[self._u_comp[a]] = out
        NgW = np.einsum("abeq,beq->aeq", Ndx, gW)
        rw = np.empty(xw.shape)
        _project_functions(self.GW, NgW, rw)
        rw += Kw - self.f_q
        return np.bincount(self._grad_dofs, np.concatenate([ru, rw]).ravel(),
                           minlength=self.N)

    def hessian(self, x, extra_blocks=(), scatters=()):
        r"""Tangent on the free dofs (CSR), element blocks by batched matrix products.

        ``extra_blocks``: the (B, n, n) blocks of the ``extra`` terms, added on
        the same pattern. ``scatters``: callables ``s(data, slots)`` that add a
        term over the plate's own elements straight into the CSR data, through
        the slots of the element blocks (:meth:`element_slots`) -- the rim
        potential's (:class:`RimPotential`), on the plate's own pattern.

        Per element and quadrature point both state-dependent parts of K_ww are
        one 2 x 2 form in the test and trial gradients a = grad phi_i,
        b = grad phi_j: with A_i = sym(g a^T), g = grad W, the membrane part
        c [(1 - nu) A_i : A_j + nu tr A_i tr A_j] = a^T [c (1 - nu)/2 |g|^2 I
        + c (1 + nu)/2 g g^T] b, and the geometric part is a^T N b. So K_ww is
        one (E, nw, 2Q) @ (E, 2Q, nw) product with the sum C of the two
        (sqrt(dx) folded into both factors), a third of the flops of the Voigt
        form. The constant parts (K_uu, the bending block) are scattered once;
        each tangent adds K_uw, its transpose and K_ww to a copy of them by one
        compiled pass.
        """
        if len(extra_blocks) != self.n_extra:
            raise ValueError(f"{len(extra_blocks)} extra blocks for {self.n_extra} extra terms")
        xu, xw, gW, E, N, Kw, _ = self.fields(x)
        c, nu = self.c, self.nu
        G0, G1, Gr = self._G[0], self._G[1], self._Gr  # (E, nw, Q), (E, nw, 2Q)
        n_e, n_w, Q = G0.shape
        gx, gy = gW[0], gW[1]  # (E, Q)
        shear = 0.5 * c * (1 - nu) * (gx * gx + gy * gy)
        b = 0.5 * c * (1 + nu)
        c01 = N[0, 1] + b * gx * gy  # N is symmetric exactly (E is)
        CG = np.empty((n_e, n_w, 2 * Q))
        _two_term(G0, G1, N[0, 0] + shear + b * gx * gx, c01, CG, 0)
        _two_term(G0, G1, c01, N[1, 1] + shear + b * gy * gy, CG, Q)
        K_ww = np.matmul(Gr, CG.transpose(0, 2, 1))
        # coupling: (S grad_s phi_u)_ab gW_b . grad phi_w,a
        S = self._S
        M = np.empty((n_e, len(self.iu), 2 * Q))
        _two_term(S[0][0], S[0][1], gx, gy, M, 0)
        _two_term(S[1][0], S[1][1], gx, gy, M, Q)
        K_uw = np.matmul(M, Gr.transpose(0, 2, 1))
        data = self._constant_data().copy()
        _scatter_coupled(data, self.assembler.slots(0), K_uw, K_ww)
        for scatter in scatters:
            scatter(data, self.assembler.slots(0))
        return self.assembler.assemble([None, *extra_blocks], data=data)

    def element_slots(self) -> np.ndarray:
        """(E n^2,) int32: the CSR slot of every entry (e, i, j) of the element
        blocks, rows and columns at :attr:`local_position`, -1 on a fixed dof."""
        return self.assembler.slots(0)

    def _constant_data(self) -> np.ndarray:
        """The CSR data of the state-free blocks, K_uu and the bending block
        (once per assembler)."""
        if self._const is None:
            m = len(self.iu)
            Ke = np.zeros((self.K_uu.shape[0], m + len(self.iw), m + len(self.iw)))
            Ke[:, :m, :m] = self.K_uu
            Ke[:, m:, m:] = self.K_bend
            self._const = self.assembler.assemble([Ke] + [None] * self.n_extra).data
        return self._const


def circle_facet_quadrature(facet_basis, radius: float) -> np.ndarray:
    r"""Move a facet basis's quadrature from the rim's chords onto the rim circle, in place.

    The mesh carries the rim circle :math:`\rho = R` as a polygon of straight
    facets between vertices on the circle; a chord's quadrature points lie up to
    its sagitta :math:`\ell^2 / 8R` inside the circle, so that the contact
    would act on a polygon that changes with every refinement of the rim. Each
    facet's rule is mapped to its arc instead: the rule's fractions t of the
    chord become angles :math:`\theta = \theta_a + t\,(\theta_b - \theta_a)`
    between the facet's end vertices, the points
    :math:`R(\cos\theta, \sin\theta)` and the lengths
    :math:`ds = R\,|\theta_b - \theta_a|\,W_q` (exact for the arc length). The
    basis values there are those of each facet's own element (``tind``),
    continued the sagitta past its edge: the unknowns and their connectivity
    stay those of the chord's element.

    Parameters
    ----------
    facet_basis : skfem FacetBasis
        On the rim's facets; its ``basis`` and ``dx`` are replaced.
    radius : float
        R, the circle's radius about the origin (length).

    Returns
    -------
    (2, F, Q) array
        The quadrature points on the circle.
    """
    fb = facet_basis
    m = fb.mesh
    a = m.p[:, m.facets[0, fb.find]][:, :, None]  # (2, F, 1)
    b = m.p[:, m.facets[1, fb.find]][:, :, None]
    x = np.asarray(fb.mapping.G(fb.X, find=fb.find))  # (2, F, Q) on the chords
    t = np.sum((x - a) * (b - a), axis=0) / np.sum((b - a) ** 2, axis=0)
    ta, tb = np.arctan2(a[1], a[0]), np.arctan2(b[1], b[0])
    span = (tb - ta + np.pi) % (2 * np.pi) - np.pi  # (F, 1), the short way round
    theta = ta + t * span
    X = radius * np.array([np.cos(theta), np.sin(theta)])
    Y = fb.mapping.invF(X, tind=fb.tind)
    fb.basis = [fb.elem.gbasis(fb.mapping, Y, j, tind=fb.tind) for j in range(fb.Nbfun)]
    fb.dx = radius * np.abs(span) * np.broadcast_to(fb.W, (fb.nelems, fb.W.shape[-1]))
    return X


class RimContact:
    r"""The rim's unilateral contact penalty with its basis values tabulated once.

    :math:`U = \tfrac{k_r}{2}\int_{rim} \max(w - h_r, 0)^2\,ds` over the rim
    circle, on the facet basis's quadrature (mapped onto the circle by
    :func:`circle_facet_quadrature`). The w values at the rim's
    quadrature points are one sparse product ``B x`` (B: (F Q, N), the w part
    of every basis function there), so the energy and the gradient
    :math:`k_r B^T (ds \cdot gap)` are a few sparse products, and the tangent
    :math:`k_r \sum_q ds_q [w_q > h_r]\, b_q b_q^T` is one (F, n, n) block per
    rim facet over its element's n w dofs (``connectivity``), added on the
    plate's fixed pattern -- instead of three generic scikit-fem forms (each
    re-interpolating the state) and a sparse sum whose pattern changed with
    the contact set (a new symbolic factorisation each time).

    Parameters
    ----------
    facet_basis : skfem FacetBasis
        On the rim's facets, of the plate's (u, w) element: component 1 is w.
    stiffness, height : float
        k_r (force per length^2) and h_r (length).
    """

    def __init__(self, facet_basis, stiffness: float, height: float):
        import scipy.sparse as sp

        fb = facet_basis
        vals = np.stack([np.asarray(fb.basis[i][1]) for i in range(fb.Nbfun)])  # (L, F, Q)
        iw = np.flatnonzero(np.abs(vals).max(axis=(1, 2)) > 0)  # the w functions
        self.V = vals[iw]  # (n, F, Q)
        self.connectivity = np.ascontiguousarray(fb.element_dofs[iw].T)  # (F, n)
        n, F, Q = self.V.shape
        rows = np.broadcast_to(np.arange(F * Q).reshape(1, F, Q), self.V.shape)
        cols = np.broadcast_to(self.connectivity.T[:, :, None], self.V.shape)
        self.B = sp.csr_matrix((self.V.ravel(), (rows.ravel(), cols.ravel())),
                               shape=(F * Q, fb.N))
        self.ds = np.asarray(fb.dx)  # (F, Q)
        self.stiffness = float(stiffness)
        self.height = float(height)

    def gap(self, x: np.ndarray) -> np.ndarray:
        """max(w - h_r, 0) at the rim's quadrature points, (F, Q)."""
        return np.maximum(self.B @ x - self.height, 0.0).reshape(self.ds.shape)

    def energy(self, x: np.ndarray) -> float:
        gap = self.gap(x)
        return 0.5 * self.stiffness * float(np.sum(self.ds * gap * gap))

    def gradient(self, x: np.ndarray) -> np.ndarray:
        return self.stiffness * (self.B.T @ (self.ds * self.gap(x)).ravel())

    def blocks(self, x: np.ndarray) -> np.ndarray:
        """Tangent blocks (F, n, n) on ``connectivity``."""
        active = (self.B @ x > self.height).reshape(self.ds.shape) * self.ds * self.stiffness
        return np.einsum("ifq,jfq,fq->fij", self.V, self.V, active, optimize=True)


@njit(cache=True)
def _scatter_element_blocks(K, pos, cells, slot, n, data):  # pragma: no cover - compiled
    """Add blocks K (E, L, L) of elements ``cells`` into the CSR ``data``: entry
    (i, j) at row and column ``pos`` of that element's (n, n) block in ``slot``
    (row-major, -1 on a fixed dof)."""
    E, L, _ = K.shape
    for e in range(E):
        base = cells[e] * n * n
        for i in range(L):
            row = base + pos[i] * n
            for j in range(L):
                k = slot[row + pos[j]]
                if k >= 0:
                    data[k] += K[e, i, j]


class RimPotential:
    r"""The lattice's rim repulsion as an area density over the whole sheet.

    .. math::
        U = \int_\Omega \frac{c}{q^4}\,dA,\qquad
        q = (\rho - R)^2 + w^2,\quad \rho = |X + u(X)|,\quad c = C_p / A_v,

    the lattice's :math:`\sum_i C_p / [(\rho_i - R)^2 + z_i^2]^4` with the sum over
    vertices replaced by an integral over the reference sheet at the lattice's
    area per vertex :math:`A_v = \sqrt3 a^2 / 2`. It depends on the values (not
    the derivatives) of u and w, so with the values of every local function
    tabulated at the quadrature points, per point (g = (u_x, u_y, w) its
    argument, n = p / rho, s = rho - R)

    .. math::
        \partial_g U = \phi'\,\nabla q,\quad
        \partial_g^2 U = \phi''\,\nabla q\,\nabla q^T + \phi'\,\nabla^2 q,\qquad
        \nabla q = 2\,(s\,n, w),\quad
        \nabla^2 q = 2\,\mathrm{diag}\big(n n^T + \tfrac{s}{\rho}(I - n n^T), 1\big),

    :math:`\phi = c q^{-4}`, :math:`\phi' = -4 c q^{-5}`, :math:`\phi'' = 20 c q^{-6}`:
    the energy, the gradient (one ``bincount``) and the tangent, added straight
    into the plate's CSR data through the slots of its own element blocks
    (:meth:`FvKAssembler.hessian`'s ``scatters``: no sparsity pattern of its
    own, so the factorisation's symbolic analysis is the penalty's). The elements
    come in groups, each on its own quadrature rule (fine near the rim, coarse
    far from it: :func:`fem.rim.potential_bases`). On the axis rho is floored at
    ``rho_min`` (the in-plane direction n is undefined there; the potential is
    ~c R^-8 there, far below round-off of the other terms).

    Parameters
    ----------
    bases : sequence of skfem CellBasis
        Of the plate's (u, w) element on subsets of its elements (``tind``),
        each with its own quadrature; together they cover the sheet once.
    component : (L,) int array
        The field each local function moves: 0, 1 (u_x, u_y) or 2 (w)
        (:attr:`FvKAssembler.local_component`).
    position : (L,) int array
        Each local function's row in the plate's element blocks
        (:attr:`FvKAssembler.local_position`).
    radius : float
        Rim radius R (length).
    density : float
        c = C_p / A_v (energy x length^6).
    rho_min : float
    """

    CHUNK = 2048  # elements per batched product of the tangent

    def __init__(self, bases, component, position, radius: float, density: float,
                 rho_min: float = 1e-12):
        perm = np.argsort(np.asarray(component), kind="stable")  # u_x, u_y, then w
        self.comp = np.ascontiguousarray(np.asarray(component)[perm], dtype=np.int64)
        self.pos = np.ascontiguousarray(np.asarray(position)[perm], dtype=np.int64)
        edges = np.searchsorted(self.comp, [0, 1, 2, 3])
        self._slices = [slice(edges[a], edges[a + 1]) for a in range(3)]
        self.groups = [self._tabulate(b, perm) for b in bases if b.nelems]
        self.radius = float(radius)
        self.density = float(density)
        self.rho_min = float(rho_min)
        self.n_points = int(sum(g["dx"].size for g in self.groups))
        self._last = None

    def with_density(self, density: float) -> RimPotential:
        """The same potential at another c = C_p / A_v, sharing the tabulated bases."""
        import copy

        out = copy.copy(self)
        out.density = float(density)
        out._last = None
        return out

    def _tabulate(self, basis, perm) -> dict:
        """One group's data: cells (E,), dofs (E, L), values W (E, L, Q), the
        reference points X (2, E, Q) and weights dx (E, Q)."""
        vals = []
        for i, c in zip(perm, self.comp, strict=True):
            v = np.asarray(basis.basis[i][0])[c] if c < 2 else np.asarray(basis.basis[i][1])
            vals.append(v)
        cells = np.arange(basis.nelems) if basis.tind is None else basis.tind
        return dict(cells=np.asarray(cells, dtype=np.int64),
                    dofs=np.ascontiguousarray(basis.element_dofs[perm].T),
                    W=np.ascontiguousarray(np.stack(vals, axis=1)),
                    X=np.asarray(basis.global_coordinates()), dx=np.asarray(basis.dx))

    def point_values(self, x: np.ndarray) -> list:
        """Per group, the deformed in-plane position p = X + u (2, E, Q) and w (E, Q)."""
        out = []
        for g in self.groups:
            xe = x[g["dofs"]]  # (E, L)
            v = [np.einsum("ekq,ek->eq", g["W"][:, s], xe[:, s]) for s in self._slices]
            out.append((g["X"] + np.stack(v[:2]), v[2]))
        return out

    def fields(self, x: np.ndarray) -> list:
        """Per group: q (E, Q), the point gradient G = d phi / d g (3, E, Q) and
        the point Hessian H (3, 3, E, Q), both times dx; kept for the last x."""
        if self._last is not None and np.array_equal(self._last[0], x):
            return self._last[1]
        out = []
        c = self.density
        with np.errstate(divide="ignore", over="ignore", invalid="ignore"):
            for g, (p, w) in zip(self.groups, self.point_values(x), strict=True):
                rho = np.maximum(np.hypot(p[0], p[1]), self.rho_min)
                n = p / rho
                s = rho - self.radius
                q = s * s + w * w
                d1 = -4.0 * c * q**-5 * g["dx"]
                d2 = 20.0 * c * q**-6 * g["dx"]
                dq = 2.0 * np.stack([s * n[0], s * n[1], w])  # (3, E, Q)
                H = d2 * dq[:, None] * dq[None, :]
                t = s / rho
                for a in range(2):
                    for b in range(2):
                        H[a, b] += 2.0 * d1 * ((1.0 - t) * n[a] * n[b] + t * (a == b))
                H[2, 2] += 2.0 * d1
                out.append((q, d1 * dq, H))
        self._last = (np.array(x, copy=True), out)
        return out

    def energy(self, x: np.ndarray) -> float:
        with np.errstate(divide="ignore", over="ignore"):
            return float(sum(np.sum(self.density * q**-4 * g["dx"])
                             for g, (q, _, _) in zip(self.groups, self.fields(x), strict=True)))

    def gradient(self, x: np.ndarray) -> np.ndarray:
        out = np.zeros(len(x))
        for g, (_, G, _) in zip(self.groups, self.fields(x), strict=True):
            ge = np.concatenate([np.einsum("ekq,eq->ek", g["W"][:, s], G[a])
                                 for a, s in enumerate(self._slices)], axis=1)
            out += np.bincount(g["dofs"].ravel(), ge.ravel(), minlength=len(x))
        return out

    def blocks(self, x: np.ndarray):
        r"""The tangent as a scatter ``s(data, slots)`` (:meth:`FvKAssembler.hessian`).

        Per component pair (a, b) the element blocks
        :math:`K_{ab} = W_a\,\mathrm{diag}(H_{ab}\,dx)\,W_b^T` are one batched
        matrix product, in chunks of :attr:`CHUNK` elements (a bounded
        temporary), scattered onto the plate's pattern by one compiled pass.
        """
        fields = self.fields(x)

        def scatter(data, slot):
            n = L = len(self.pos)
            sl = self._slices
            for g, (_, _, H) in zip(self.groups, fields, strict=True):
                W = g["W"]
                for start in range(0, len(W), self.CHUNK):
                    part = slice(start, start + self.CHUNK)
                    Wc = W[part]
                    K = np.empty((len(Wc), L, L))
                    for a in range(3):
                        for b in range(a, 3):
                            blk = np.matmul(Wc[:, sl[a]] * H[a, b, part][:, None, :],
                                            Wc[:, sl[b]].transpose(0, 2, 1))
                            K[:, sl[a], sl[b]] = blk
                            if a != b:
                                K[:, sl[b], sl[a]] = blk.transpose(0, 2, 1)
                    _scatter_element_blocks(K, self.pos, g["cells"][part], slot, n, data)

        return scatter


def constant_dofs(basis) -> np.ndarray:
    """The dofs (N,) of the state u = 0, w = 1 of a mixed (u, w) basis: 1 at w's
    value dofs, 0 at its derivative dofs and at u's (the L2 projection of 1,
    rounded: every element here has point-value and derivative dofs)."""
    from fem.points import component_basis

    _, iw = basis.split_indices()
    out = np.zeros(basis.N)
    out[iw] = np.round(l2_project(component_basis(basis, 1), lambda x: np.ones_like(x[0])))
    return out


def l2_project(basis, f, backend: str = "auto") -> np.ndarray:
    r"""L2 projection of a field onto a scikit-fem basis, vectorised.

    Solves M c = b with M_ij = \int phi_i . phi_j and b_i = \int f . phi_i on the
    basis's own quadrature: the same answer as ``basis.project(f)``, but the
    element matrices come from one contraction of the tabulated basis values
    instead of a generic form per pair of local functions (Argyris: 441 pairs),
    and M is factorised by :func:`dcone.linalg.factorize` instead of SuperLU.
    Several times faster than ``basis.project`` for an Argyris w (~6x on the
    small scene at mesh 1.5), and equal to it to 6e-12.

    Parameters
    ----------
    basis : skfem CellBasis
        A scalar or 2-vector basis (one component of a split mixed basis).
    f : callable
        ``f(x)`` at the global quadrature points x (2, E, Q) -> (E, Q) or (2, E, Q).

    Returns
    -------
    (N,) array
        The projection's dofs.
    """
    import scipy.sparse as sp

    from dcone.linalg import factorize

    phi = np.stack([np.asarray(basis.basis[i][0]) for i in range(basis.Nbfun)])
    dx = basis.dx
    fq = np.asarray(f(basis.global_coordinates()))
    if phi.ndim == 3:  # scalar: (L, E, Q)
        Me = np.einsum("ieq,jeq,eq->eij", phi, phi, dx, optimize=True)
        be = np.einsum("ieq,eq,eq->ie", phi, fq, dx, optimize=True)
    else:  # vector: (L, 2, E, Q)
        Me = np.einsum("iceq,jceq,eq->eij", phi, phi, dx, optimize=True)
        be = np.einsum("iceq,ceq,eq->ie", phi, fq, dx, optimize=True)
    dofs = basis.element_dofs  # (L, E)
    rows = np.broadcast_to(dofs.T[:, :, None], Me.shape).ravel()
    cols = np.broadcast_to(dofs.T[:, None, :], Me.shape).ravel()
    M = sp.csr_matrix((Me.ravel(), (rows, cols)), shape=(basis.N, basis.N))
    b = np.bincount(dofs.ravel(), be.ravel(), minlength=basis.N)
    return factorize(M, backend=backend, require_pd=True).solve(b)
