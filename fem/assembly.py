"""Vectorised assembly of the FvK energy, residual and tangent on a fixed mesh.

The reference configuration never changes, so every basis function's gradient
and Hessian at every quadrature point is evaluated once (by scikit-fem) and the
parts of the tangent that do not depend on the state -- the linear membrane
block of u and the whole bending block of w -- are integrated once. Each Newton
step then only contracts the state-dependent terms with ``einsum`` and scatters
them onto a fixed sparsity pattern (one ``bincount``).
"""

from __future__ import annotations

import numpy as np

from dcone.assembly import BlockAssembler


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
        self.GU = np.stack([basis.basis[i][0].grad for i in self.iu])  # (12, 2, 2, E, Q)
        self.SGU = 0.5 * (self.GU + np.swapaxes(self.GU, 1, 2))
        self.GW = np.stack([basis.basis[i][1].grad for i in self.iw])  # (6, 2, E, Q)
        self.HW = np.stack([basis.basis[i][1].hess for i in self.iw])  # (6, 2, 2, E, Q)
        self.VW = np.stack([np.asarray(basis.basis[i][1]) for i in self.iw])  # (6, E, Q)
        dx = self.dx
        self.S_GU = self._stress(self.SGU)
        self.K_uu = np.einsum("iabeq,jabeq,eq->eij", self.S_GU, self.SGU, dx, optimize=True)
        trH = self.HW[:, 0, 0] + self.HW[:, 1, 1]
        cofH = np.stack([np.stack([self.HW[:, 1, 1], -self.HW[:, 1, 0]], 1),
                         np.stack([-self.HW[:, 0, 1], self.HW[:, 0, 0]], 1)], 1)
        # element-major (E, n, n), as the Hessian's blocks are filled
        self.K_bend = (D * np.einsum("ieq,jeq,eq->eij", trH, trH, dx, optimize=True)
                       + KG * np.einsum("iabeq,jabeq,eq->eij", cofH, self.HW, dx, optimize=True))
        self.f_q = pressure * np.einsum("ieq,eq->ie", self.VW, dx)
        self.pressure = pressure
        # element-major copies for the tangent, sqrt(dx) folded in (state-free):
        # G_a (E, nw, Q) the w gradients, Gr (E, nw, 2Q) both side by side, and
        # S_ab (E, nu, Q) the u functions' membrane stresses
        sq = np.sqrt(dx)
        self._G = [np.ascontiguousarray(np.moveaxis(self.GW[:, a] * sq, 1, 0)) for a in range(2)]
        self._Gr = np.concatenate(self._G, axis=2)
        self._S = [[np.ascontiguousarray(np.moveaxis(self.S_GU[:, a, b] * sq, 1, 0))
                    for b in range(2)] for a in range(2)]
        self.order = np.concatenate([self.iu, self.iw])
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
        quadrature points; kept for the last x (a Newton evaluation asks for
        energy, gradient and tangent at one state: one computation, not three)."""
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
        gU = np.einsum("iabeq,ie->abeq", self.GU, xu)
        gW = np.einsum("iaeq,ie->aeq", self.GW, xw)
        E = 0.5 * (gU + np.swapaxes(gU, 0, 1)) + 0.5 * gW[:, None] * gW[None, :]
        N = self._stress(E)
        return xu, xw, gW, E, N

    def energy(self, x):
        """(stretch, bend, pressure work) energies."""
        xu, xw, gW, E, N = self.fields(x)
        stretch = 0.5 * np.einsum("abeq,abeq,eq->", N, E, self.dx)
        bend = 0.5 * np.einsum("ie,eij,je->", xw, self.K_bend, xw)
        load = -float(np.einsum("ie,ie->", self.f_q, xw)) if self.pressure else 0.0
        return float(stretch), float(bend), load

    def gradient(self, x):
        xu, xw, gW, E, N = self.fields(x)
        ru = np.einsum("abeq,iabeq,eq->ie", N, self.SGU, self.dx)
        NgW = np.einsum("abeq,beq->aeq", N, gW)
        rw = (np.einsum("aeq,iaeq,eq->ie", NgW, self.GW, self.dx)
              + np.einsum("eij,je->ie", self.K_bend, xw) - self.f_q)
        return np.bincount(self._grad_dofs, np.concatenate([ru, rw]).ravel(),
                           minlength=self.N)

    def hessian(self, x, extra_blocks=()):
        """Tangent on the free dofs (CSR), element blocks by batched matrix products.

        ``extra_blocks``: the (B, n, n) blocks of the ``extra`` terms, added on
        the same pattern.

        Per element and quadrature point the membrane part of K_ww is
        c [(1 - nu) A_i : A_j + nu tr A_i tr A_j] with A_i = sym(grad W x grad phi_i),
        written in Voigt form (xx, yy, sqrt 2 xy) so that each block is one
        (E, n, k) @ (E, k, n) product with sqrt(dx) folded into both factors.
        """
        xu, xw, gW, E, N = self.fields(x)
        c, nu = self.c, self.nu
        G0, G1, Gr = self._G[0], self._G[1], self._Gr  # (E, nw, Q), (E, nw, 2Q)
        gx, gy = gW[0][:, None, :], gW[1][:, None, :]  # (E, 1, Q)
        a0, a1 = gx * G0, gy * G1
        V = np.concatenate([a0, a1, np.sqrt(0.5) * (gx * G1 + gy * G0)], axis=2)
        T = a0 + a1
        K_ww = c * ((1 - nu) * np.matmul(V, V.transpose(0, 2, 1))
                    + nu * np.matmul(T, T.transpose(0, 2, 1)))
        # geometric part: grad phi_i . N grad phi_j
        n00, n01 = N[0, 0][:, None, :], N[0, 1][:, None, :]
        n10, n11 = N[1, 0][:, None, :], N[1, 1][:, None, :]
        NG = np.concatenate([n00 * G0 + n01 * G1, n10 * G0 + n11 * G1], axis=2)
        K_ww += np.matmul(Gr, NG.transpose(0, 2, 1))
        K_ww += self.K_bend
        # coupling: (S grad_s phi_u)_ab gW_b . grad phi_w,a
        S = self._S
        M = np.concatenate([S[0][0] * gx + S[0][1] * gy, S[1][0] * gx + S[1][1] * gy], axis=2)
        K_uw = np.matmul(M, Gr.transpose(0, 2, 1))
        # blocks in (u, w) order, the order the assembler's dof map is kept in
        Ke = np.concatenate([np.concatenate([self.K_uu, K_uw], axis=2),
                             np.concatenate([K_uw.transpose(0, 2, 1), K_ww], axis=2)], axis=1)
        if len(extra_blocks) != self.n_extra:
            raise ValueError(f"{len(extra_blocks)} extra blocks for {self.n_extra} extra terms")
        return self.assembler.assemble([Ke, *extra_blocks])


class RimContact:
    r"""The rim's unilateral contact penalty with its basis values tabulated once.

    :math:`U = \tfrac{k_r}{2}\int_{rim} \max(w - h_r, 0)^2\,ds` over the rim's
    mesh edges, on the facet basis's quadrature. The w values at the rim's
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


def l2_project(basis, f, backend: str = "auto") -> np.ndarray:
    r"""L2 projection of a field onto a scikit-fem basis, vectorised.

    Solves M c = b with M_ij = \int phi_i . phi_j and b_i = \int f . phi_i on the
    basis's own quadrature: the same answer as ``basis.project(f)``, but the
    element matrices come from one contraction of the tabulated basis values
    instead of a generic form per pair of local functions (Argyris: 441 pairs),
    and M is factorised by :func:`dcone.linalg.factorize` instead of SuperLU.
    Measured (small scene, mesh 1.5): Argyris w 10.9 s -> 1.75 s, P3 u 3.1 -> 1.1 s,
    equal to scikit-fem's to 6e-12.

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
