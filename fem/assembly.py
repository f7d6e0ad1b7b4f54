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
    """

    def __init__(self, basis, young_2d, poisson, bending, gaussian, pressure, free):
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
        self.K_uu = np.einsum("iabeq,jabeq,eq->ije", self.S_GU, self.SGU, dx, optimize=True)
        trH = self.HW[:, 0, 0] + self.HW[:, 1, 1]
        cofH = np.stack([np.stack([self.HW[:, 1, 1], -self.HW[:, 1, 0]], 1),
                         np.stack([-self.HW[:, 0, 1], self.HW[:, 0, 0]], 1)], 1)
        self.K_bend = (D * np.einsum("ieq,jeq,eq->ije", trH, trH, dx, optimize=True)
                       + KG * np.einsum("iabeq,jabeq,eq->ije", cofH, self.HW, dx, optimize=True))
        self.f_q = pressure * np.einsum("ieq,eq->ie", self.VW, dx)
        self.pressure = pressure
        self.assembler = BlockAssembler([self.dofs.T], basis.N, 1, free)
        self.order = np.concatenate([self.iu, self.iw])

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
        bend = 0.5 * np.einsum("ie,ije,je->", xw, self.K_bend, xw)
        load = -float(np.einsum("ie,ie->", self.f_q, xw)) if self.pressure else 0.0
        return float(stretch), float(bend), load

    def gradient(self, x):
        xu, xw, gW, E, N = self.fields(x)
        ru = np.einsum("abeq,iabeq,eq->ie", N, self.SGU, self.dx)
        NgW = np.einsum("abeq,beq->aeq", N, gW)
        rw = (np.einsum("aeq,iaeq,eq->ie", NgW, self.GW, self.dx)
              + np.einsum("ije,je->ie", self.K_bend, xw) - self.f_q)
        g = np.zeros(self.dofs.max() + 1)
        np.add.at(g, self.dofs[self.iu], ru)
        np.add.at(g, self.dofs[self.iw], rw)
        return g

    def hessian(self, x):
        xu, xw, gW, E, N = self.fields(x)
        dx = self.dx
        nl = len(self.order)
        ne = dx.shape[0]
        # d eps / d w_j = sym(grad W x grad phi_j)
        A = 0.5 * (gW[None, :, None] * self.GW[:, None, :]
                   + gW[None, None, :] * self.GW[:, :, None])
        M = np.einsum("iabeq,beq->iaeq", self.S_GU, gW)
        K_uw = np.einsum("iaeq,jaeq,eq->ije", M, self.GW, dx, optimize=True)
        CA = self._stress(A)
        K_ww = (np.einsum("iabeq,jabeq,eq->ije", CA, A, dx, optimize=True)
                + np.einsum("iaeq,abeq,jbeq,eq->ije", self.GW, N, self.GW, dx, optimize=True)
                + self.K_bend)
        Ke = np.empty((nl, nl, ne))
        nu_ = len(self.iu)
        Ke[:nu_, :nu_] = self.K_uu
        Ke[:nu_, nu_:] = K_uw
        Ke[nu_:, :nu_] = np.swapaxes(K_uw, 0, 1)
        Ke[nu_:, nu_:] = K_ww
        # back to the element's local dof order, then (E, L, L) blocks
        inv = np.argsort(self.order)
        Ke = Ke[inv][:, inv]
        return self.assembler.assemble([np.moveaxis(Ke, 2, 0)])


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
