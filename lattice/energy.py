"""Energy terms of the Seung-Nelson d-cone (paper Sec. II.A), each with its
analytic gradient and Hessian.

Every term is a pure function of the vertex positions ``x`` (N, 3) returning a
:class:`Term`: the energy, the gradient (N, 3) and, when ``hessian=True``,
dense per-element Hessian blocks that :class:`dcone.assembly.BlockAssembler`
scatters into one sparse matrix. Units: lengths in lattice spacings a, energies
in k a^2.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dcone.assembly import scatter_rows


@dataclass(frozen=True)
class Term:
    """One energy term and its derivatives.

    Attributes
    ----------
    energy : float
    gradient : (N, 3) array
    blocks : (B, 3n, 3n) array or None
        Hessian block of each element over its ``n`` vertices (xyz interleaved).
    vertices : (B, n) int array or None
        The vertices each block acts on.
    """

    energy: float
    gradient: np.ndarray
    blocks: np.ndarray | None = None
    vertices: np.ndarray | None = None


def _cross_matrix(v: np.ndarray) -> np.ndarray:
    """[v]x such that [v]x w = v x w, shape (..., 3, 3)."""
    z = np.zeros(v.shape[:-1])
    return np.stack(
        [
            np.stack([z, -v[..., 2], v[..., 1]], -1),
            np.stack([v[..., 2], z, -v[..., 0]], -1),
            np.stack([-v[..., 1], v[..., 0], z], -1),
        ],
        -2,
    )


def stretching_energy(
    x: np.ndarray, edges: np.ndarray, k: float = 1.0, a: float = 1.0, hessian: bool = False
) -> Term:
    r"""Spring energy :math:`E_s = \frac{k}{2}\sum_{\langle ij\rangle}(|r_i - r_j| - a)^2`.

    Parameters
    ----------
    x : (N, 3) array
        Vertex positions.
    edges : (E, 2) int array
        Springs.
    k : float
        Spring constant (energy / length^2).
    a : float
        Rest length.
    hessian : bool
        Also return the (E, 6, 6) Hessian blocks.
    """
    i, j = edges[:, 0], edges[:, 1]
    d = x[j] - x[i]
    length = np.linalg.norm(d, axis=1)
    stretch = length - a
    energy = 0.5 * k * float(stretch @ stretch)
    u = d / length[:, None]
    f = (k * stretch)[:, None] * u
    grad = scatter_rows(np.concatenate([j, i]), np.concatenate([f, -f]), len(x))
    if not hessian:
        return Term(energy, grad)
    uu = u[:, :, None] * u[:, None, :]
    ratio = (1.0 - a / length)[:, None, None]
    kb = k * (uu + ratio * (np.eye(3) - uu))
    blocks = np.empty((len(edges), 6, 6))
    blocks[:, :3, :3] = kb
    blocks[:, 3:, 3:] = kb
    blocks[:, :3, 3:] = -kb
    blocks[:, 3:, :3] = -kb
    return Term(energy, grad, blocks, edges)


# y = P x maps the hinge's vertices (i, j, k, l) to its edge vectors
# (a1, b1, a2, b2) = (xj - xi, xk - xi, xi - xj, xl - xj).
_P = np.kron(
    np.array(
        [[-1, 1, 0, 0], [-1, 0, 1, 0], [1, -1, 0, 0], [0, -1, 0, 1]],
        dtype=float,
    ),
    np.eye(3),
)


def bending_energy(x: np.ndarray, hinges: np.ndarray, J: float, hessian: bool = False) -> Term:
    r"""Dihedral energy :math:`E_b = J\sum_{\rm hinges}(1 - \hat n_1\cdot\hat n_2)`.

    For the hinge ``(i, j, k, l)`` the normals are those of the triangles
    ``(i, j, k)`` and ``(j, i, l)``: :math:`m_1 = (x_j - x_i)\times(x_k - x_i)`,
    :math:`m_2 = (x_i - x_j)\times(x_l - x_j)`, :math:`\hat n = m/|m|`.

    Parameters
    ----------
    x : (N, 3) array
    hinges : (H, 4) int array
    J : float
        Hinge stiffness (energy); the continuum bending modulus is sqrt(3) J / 2.
    hessian : bool
        Also return the (H, 12, 12) Hessian blocks.
    """
    xi, xj, xk, xl = (x[hinges[:, c]] for c in range(4))
    a1, b1 = xj - xi, xk - xi
    a2, b2 = xi - xj, xl - xj
    m1 = np.cross(a1, b1)
    m2 = np.cross(a2, b2)
    s1 = np.linalg.norm(m1, axis=1)
    s2 = np.linalg.norm(m2, axis=1)
    n1 = m1 / s1[:, None]
    n2 = m2 / s2[:, None]
    f = np.einsum("hc,hc->h", n1, n2)
    energy = J * float(np.sum(1.0 - f))
    g1 = (n2 - f[:, None] * n1) / s1[:, None]  # d f / d m1
    g2 = (n1 - f[:, None] * n2) / s2[:, None]
    # d f / d (a1, b1, a2, b2)
    fa1, fb1 = np.cross(b1, g1), np.cross(g1, a1)
    fa2, fb2 = np.cross(b2, g2), np.cross(g2, a2)
    dfi = -fa1 - fb1 + fa2
    dfj = fa1 - fa2 - fb2
    grad = scatter_rows(hinges.T, -J * np.concatenate([dfi, dfj, fb1, fb2]), len(x))
    if not hessian:
        return Term(energy, grad)
    nh = len(hinges)
    eye = np.eye(3)
    n11 = n1[:, :, None] * n1[:, None, :]
    n22 = n2[:, :, None] * n2[:, None, :]
    n12 = n1[:, :, None] * n2[:, None, :]
    n21 = np.swapaxes(n12, 1, 2)
    fc = f[:, None, None]
    hm = np.empty((nh, 6, 6))
    hm[:, :3, :3] = (3 * fc * n11 - n12 - n21 - fc * eye) / (s1**2)[:, None, None]
    hm[:, 3:, 3:] = (3 * fc * n22 - n21 - n12 - fc * eye) / (s2**2)[:, None, None]
    h12 = (eye - n11 - n22 + fc * n12) / (s1 * s2)[:, None, None]
    hm[:, :3, 3:] = h12
    hm[:, 3:, :3] = np.swapaxes(h12, 1, 2)
    # Jacobian of (m1, m2) with respect to y = (a1, b1, a2, b2)
    jm = np.zeros((nh, 6, 12))
    jm[:, :3, 0:3] = -_cross_matrix(b1)
    jm[:, :3, 3:6] = _cross_matrix(a1)
    jm[:, 3:, 6:9] = -_cross_matrix(b2)
    jm[:, 3:, 9:12] = _cross_matrix(a2)
    hy = np.einsum("hki,hkl,hlj->hij", jm, hm, jm, optimize=True)
    # curvature of the bilinear map (a, b) -> a x b contracted with g
    g1x, g2x = _cross_matrix(g1), _cross_matrix(g2)
    hy[:, 0:3, 3:6] -= g1x
    hy[:, 3:6, 0:3] += g1x
    hy[:, 6:9, 9:12] -= g2x
    hy[:, 9:12, 6:9] += g2x
    blocks = -J * (_P.T @ hy @ _P)
    return Term(energy, grad, blocks, hinges)


def rim_potential(
    x: np.ndarray, R: float, C_p: float, hessian: bool = False, rho_min: float = 1e-12
) -> Term:
    r"""Rim potential :math:`U_{\rm rim} = \sum_i C_p / [(\rho_i - R)^2 + z_i^2]^4`,
    :math:`\rho_i = \sqrt{x_i^2 + y_i^2}`: a steep repulsion from the circle
    :math:`x^2 + y^2 = R^2,\ z = 0`.

    The potential has a kink on the axis (rho = 0), where its in-plane gradient
    is undefined; there rho is floored at ``rho_min``. Its size there is
    ~C_p R^-8, far below round-off of the other terms.

    Parameters
    ----------
    x : (N, 3) array
    R : float
        Rim (container) radius.
    C_p : float
        Strength (energy x length^8).
    hessian : bool
        Also return the (N, 3, 3) Hessian blocks.
    """
    rho = np.maximum(np.hypot(x[:, 0], x[:, 1]), rho_min)
    d = rho - R
    s = d * d + x[:, 2] ** 2
    inv = 1.0 / s
    energy = C_p * float(np.sum(inv**4))
    xh = x[:, :2] / rho[:, None]
    ds = np.empty_like(x)
    ds[:, :2] = 2 * d[:, None] * xh
    ds[:, 2] = 2 * x[:, 2]
    grad = (-4 * C_p * inv**5)[:, None] * ds
    if not hessian:
        return Term(energy, grad)
    d2s = np.zeros((len(x), 3, 3))
    xx = xh[:, :, None] * xh[:, None, :]
    d2s[:, :2, :2] = 2 * (xx + (d / rho)[:, None, None] * (np.eye(2) - xx))
    d2s[:, 2, 2] = 2.0
    blocks = C_p * (
        (20 * inv**6)[:, None, None] * ds[:, :, None] * ds[:, None, :]
        - (4 * inv**5)[:, None, None] * d2s
    )
    return Term(energy, grad, blocks, np.arange(len(x))[:, None])


def push_potential(
    x: np.ndarray, centre: int, F: float, xi: float = 0.1, a: float = 1.0, hessian: bool = False
) -> Term:
    r"""The paper's centre push :math:`U = -(z_1 + a)\,G(x_1, y_1)\,F`,
    :math:`G = [(1 + (x_1/\xi)^2)(1 + (y_1/\xi)^2)]^{-1}`.

    It pushes the centre vertex along +z with force ~F and holds it near the
    axis with in-plane stiffness ~2 (z_1 + a) F / xi^2.

    Parameters
    ----------
    x : (N, 3) array
    centre : int
        Index of the pushed vertex.
    F : float
        Force (energy / length).
    xi : float
        Width of the confining factor G.
    a : float
        Lattice spacing (offset of the lever arm).
    hessian : bool
        Also return the (1, 3, 3) Hessian block.
    """
    x1, y1, z1 = x[centre]
    p = 1.0 / (1.0 + (x1 / xi) ** 2)
    q = 1.0 / (1.0 + (y1 / xi) ** 2)
    dp = -2 * x1 / xi**2 * p**2
    dq = -2 * y1 / xi**2 * q**2
    lever = z1 + a
    energy = -lever * p * q * F
    grad = np.zeros_like(x)
    grad[centre] = [-lever * F * dp * q, -lever * F * p * dq, -F * p * q]
    if not hessian:
        return Term(energy, grad)
    d2p = -2 * p**2 / xi**2 + 8 * x1**2 * p**3 / xi**4
    d2q = -2 * q**2 / xi**2 + 8 * y1**2 * q**3 / xi**4
    h = -F * np.array(
        [
            [lever * d2p * q, lever * dp * dq, dp * q],
            [lever * dp * dq, lever * p * d2q, p * dq],
            [dp * q, p * dq, 0.0],
        ]
    )
    return Term(energy, grad, h[None], np.array([[centre]]))
