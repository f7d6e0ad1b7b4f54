r"""Föppl–von Kármán plate in displacement form, solved by Newton's method.

Unknowns: in-plane displacement u (vector P2/P3/P4 Lagrange) and deflection w
(Argyris, conforming C1, or Morley, non-conforming), one mixed scikit-fem
space. Energy per reference area

.. math::
    W = \tfrac12 N:\varepsilon + \tfrac{D}{2}(\operatorname{tr}\kappa)^2
        + \kappa_G \det\kappa,\qquad
    \varepsilon = \operatorname{sym}\nabla u + \tfrac12\nabla w\otimes\nabla w,\quad
    \kappa = \nabla\nabla w,\\
    N = \frac{Y_{2D}}{1-\nu^2}\,[(1-\nu)\,\varepsilon + \nu\,\operatorname{tr}\varepsilon\,I],

minus the work of a uniform pressure q and a centre force F, plus the rim:
a unilateral penalty on the embedded rim circle (``rim_model="penalty"``), or
the lattice's rim repulsion as an area density over the sheet
(``rim_model="potential"``, :class:`fem.assembly.RimPotential`). The centre
push acts at the centre vertex or, when the mesh embeds a push circle of
radius rho, through that disk: a rigid flat punch (w = w(0) and grad w = 0 on
r <= rho) in deflection mode, a uniform pressure of resultant F on r <= rho in
force mode. The residual and the tangent are written out by hand (no
autodiff); the Newton minimiser is :func:`dcone.newton.newton_minimize`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from fem.mesh import SheetMesh


@dataclass
class PlateModel:
    """Material, boundary conditions and loads of one plate problem.

    Attributes
    ----------
    young_2d, poisson : float
        Stretching modulus Y h and Poisson ratio.
    bending : float
        Bending modulus D (kappa).
    gaussian : float or None
        Gaussian-curvature modulus kappa_G; None -> -(1 - nu) D.
    edge_bending : {"free", "clamped", "simply_supported"}
    edge_inplane : {"free", "immovable"}
    pressure : float
        Uniform load q along +z.
    force : float or None
        Centre force F along +z: at the centre vertex, or spread uniformly over
        the push disk when the mesh has one.
    deflection : float or None
        Prescribed centre deflection w(0) (the reaction is reported). With a
        push circle in the mesh (``SheetMesh.push_radius`` > 0) the whole disk
        is held flat at this height (a rigid punch glued to the sheet).
    rim_radius : float or None
        Rim circle (contact unilateral: w <= rim_height there).
    rim_height : float
    rim_stiffness : float
        Penalty stiffness per unit length of rim (``rim_model="penalty"``).
    rim_model : {"penalty", "potential"}
        The rim: the penalty on w along the rim circle r = R, or the lattice's
        potential (C_p / A_v) / [(rho - R)^2 + w^2]^4 per reference area
        over the whole sheet, rho = |X + u| (:mod:`fem.rim`).
    rim_strength : float
        The potential's C_p (energy x length^8; the lattice's rim.strength).
    rim_spacing : float
        The lattice spacing a of the potential (length): its area per vertex
        A_v = sqrt(3) a^2 / 2, and the stand-off its quadrature resolves.
    element : {"p3-morley", "p2-morley", "p3-argyris", "p4-argyris"}
        In-plane Lagrange degree and the w element (:data:`ELEMENTS`). With
        Morley, P3 is free of membrane locking for inextensible modes (P2
        locks: tests/test_fem_plate.py). Argyris (conforming: its energy bounds
        the continuum's from above) takes any edge; a clamped or simply
        supported one on a circle only, the disk's
        (:class:`fem.argyris.CircleEdge`: the conditions on the circle, the
        boundary triangles curved).
    fix_deflection : bool
        Hold every w dof at its start value (in-plane problem only; for tests).
    """

    young_2d: float
    poisson: float
    bending: float
    gaussian: float | None = None
    edge_bending: str = "free"
    edge_inplane: str = "free"
    pressure: float = 0.0
    force: float | None = None
    deflection: float | None = None
    rim_radius: float | None = None
    rim_height: float = 0.0
    rim_stiffness: float = 0.0
    rim_model: str = "penalty"
    rim_strength: float = 0.0
    rim_spacing: float = 1.0
    element: str = "p3-morley"
    fix_deflection: bool = False
    extra: dict = field(default_factory=dict)

    @property
    def kappa_g(self) -> float:
        return -(1.0 - self.poisson) * self.bending if self.gaussian is None else self.gaussian


RIM_MODELS = ("penalty", "potential")

# fem.element -> (in-plane Lagrange degree, deflection element, quadrature order).
# The order is exact for the energy with Morley (4 with P2, 6 with P3); with
# Argyris (P5 w) the bending is exact from 6 and the membrane's (grad w)^4 would
# need 16 -- 8 is the measured compromise (docs/models.md).
ELEMENTS = {
    "p3-morley": (3, "morley", 6),
    "p2-morley": (2, "morley", 4),
    "p3-argyris": (3, "argyris", 8),
    "p4-argyris": (4, "argyris", 8),
}


def _cof(k):
    """Cofactor of a 2x2 tensor field (2, 2, ...): d det(k) / dk."""
    return np.array([[k[1, 1], -k[1, 0]], [-k[0, 1], k[0, 0]]])


def _sym_outer(a, b):
    o = np.einsum("i...,j...->ij...", a, b)
    return 0.5 * (o + np.swapaxes(o, 0, 1))


class FvKPlate:
    """The discretised plate: bases, dof maps and the energy with derivatives.

    Parameters
    ----------
    mesh : SheetMesh
    model : PlateModel
    intorder : int, optional
        Quadrature order; default from :data:`ELEMENTS`.
    """

    def __init__(self, mesh: SheetMesh, model: PlateModel, intorder: int | None = None):
        from skfem import (
            Basis,
            ElementTriMorley,
            ElementTriP2,
            ElementTriP3,
            ElementTriP4,
            ElementVector,
            FacetBasis,
            MeshTri,
        )

        if model.element not in ELEMENTS:
            raise ValueError(f"fem.element must be one of {sorted(ELEMENTS)}, got "
                             f"{model.element!r}")
        lag_degree, plate_element, default_order = ELEMENTS[model.element]
        Lag = {2: ElementTriP2, 3: ElementTriP3, 4: ElementTriP4}[lag_degree]
        from fem.argyris import ArgyrisElement
        from fem.assembly import circle_facet_quadrature

        Plate = {"morley": ElementTriMorley, "argyris": ArgyrisElement}[plate_element]
        self.conforming = plate_element == "argyris"
        if intorder is None:
            intorder = default_order

        self.mesh = mesh
        self.model = model
        m = MeshTri(np.asarray(mesh.points, dtype=float).T.copy(),
                    np.asarray(mesh.triangles, dtype=np.int64).T.copy())
        self.skmesh = m
        self._facet_index = None
        # a fresh element per mesh: Morley and Argyris cache their bases on the instance
        elem = ElementVector(Lag()) * Plate()
        self.intorder = intorder
        self.basis = Basis(m, elem, intorder=intorder)
        self.circle_edge = self._circle_edge(mesh, m)
        self.N = self.basis.N
        self.w_nodal = self.basis.nodal_dofs[2]
        self.u_nodal = self.basis.nodal_dofs[:2]
        self.w_dofs = np.asarray(self.basis.split_indices()[1])
        self.centre = int(mesh.centre)
        self.centre_w = int(self.w_nodal[self.centre])
        # the push: the centre's w dof, or every w dof of the push disk (vertex
        # values; the derivatives there, Argyris's slopes and curvatures; the
        # normal slopes at the midpoints of edges in the disk)
        inside = np.zeros(len(mesh.points), dtype=bool)
        inside[mesh.push_vertices()] = True
        self.push_w = np.asarray(self.w_nodal[inside], dtype=np.int64)
        edges_in = inside[m.facets].all(axis=0)
        w_derivs = np.asarray(self.basis.nodal_dofs[3:], dtype=np.int64)  # (0 or 5, V)
        self.push_slopes = np.concatenate([
            w_derivs[:, inside].ravel() if mesh.push_radius > 0 else np.zeros(0, np.int64),
            np.asarray(self.basis.get_dofs(np.flatnonzero(edges_in))
                       .facet.get("u_n^2", np.zeros(0, dtype=np.int64)),
                       dtype=np.int64).ravel()])
        self._push_inside = inside
        self._push_load = self._push_load_of(model.force)
        if model.rim_model not in RIM_MODELS:
            raise ValueError(f"rim.model must be one of {RIM_MODELS}, got {model.rim_model!r}")
        self.rim_basis = self.rim_points = None
        if model.rim_model == "penalty" and model.rim_radius is not None and \
                len(mesh.rim_edges) and model.rim_stiffness > 0:
            # the same element instance: its per-mesh basis data is set up once
            self.rim_basis = FacetBasis(m, elem,
                                        facets=self.facets_of(mesh.rim_edges),
                                        intorder=intorder)
            # the contact on the circle itself, not on the mesh's polygon
            self.rim_points = circle_facet_quadrature(self.rim_basis, model.rim_radius)
            self._carry(self.rim_basis)
        self.fixed = self._fixed_dofs()
        self.free = np.setdiff1d(np.arange(self.N), self.fixed)
        self._forms()
        from fem.assembly import FvKAssembler, RimContact

        mask = np.zeros(self.N, dtype=bool)
        mask[self.free] = True
        self.rim = None if self.rim_basis is None else \
            RimContact(self.rim_basis, model.rim_stiffness, model.rim_height)
        self.fast = FvKAssembler(self.basis, model.young_2d, model.poisson, model.bending,
                                 model.kappa_g, model.pressure, mask,
                                 extra=() if self.rim is None else [self.rim.connectivity])
        if model.rim_model == "potential" and model.rim_radius is not None and \
                model.rim_strength > 0:
            self.rim = self._rim_potential(elem)

    def _circle_edge(self, mesh, skmesh):
        """Argyris with a supported edge: the edge's change of basis
        (:class:`fem.argyris.CircleEdge`), applied to :attr:`basis`; else None.

        Raises
        ------
        ValueError
            When the outer boundary is not a circle about the origin (the hexagon).
        """
        from fem.argyris import CircleEdge, circle_radius

        if not self.conforming or self.model.edge_bending == "free":
            return None
        facets = self.facets_of(mesh.outer_edges)
        radius = circle_radius(skmesh.p, np.unique(skmesh.facets[:, facets]))
        if radius is None:
            raise ValueError(f"fem.element {self.model.element!r} with edge.bending "
                             f"{self.model.edge_bending!r} needs a circular edge (sheet.shape "
                             "'disk'); use p3-morley on the hexagon")
        edge = CircleEdge(self.basis, facets, radius)
        edge.apply(self.basis)
        return edge

    def _carry(self, basis):
        """A further basis on this mesh (the rim's, the push disk's) in the
        supported edge's dofs (:meth:`fem.argyris.CircleEdge.apply`), in place;
        it integrates over the straight triangles (it lives inside)."""
        if self.circle_edge is not None:
            self.circle_edge.apply(basis, curved=False)
        return basis

    @property
    def has_rotation_mode(self) -> bool:
        r"""Whether the tangent has the in-plane rigid rotation as an exact zero mode.

        The FvK energy is invariant under u -> u + theta (-y, x) (sym grad of it
        vanishes; w is unchanged), so with a free in-plane edge on the full sheet
        -- only the centre's u held, which removes the translations -- the
        tangent is singular at every state (lowest eigenvalue ~ -5e-17 at the
        paper d-cone's minimum). The mirror half (no normal displacement on
        y = 0) and an immovable edge have no such mode.
        """
        return self.model.edge_inplane == "free" and not self.mesh.is_half

    def _rim_potential(self, elem):
        """The rim potential on this mesh (:func:`fem.rim.potential_bases`: each
        element on the quadrature its distance from the rim needs)."""
        from fem.assembly import RimPotential
        from fem.rim import AREA_PER_VERTEX, potential_bases

        md = self.model
        a = float(md.rim_spacing)
        bases = [self._carry(b) for b in potential_bases(
            self.skmesh, elem, np.asarray(self.mesh.points, dtype=float),
            np.asarray(self.mesh.triangles), md.rim_radius, a)]
        return RimPotential(bases, self.fast.local_component, self.fast.local_position,
                            md.rim_radius, md.rim_strength / (AREA_PER_VERTEX * a * a))

    @property
    def rim_is_potential(self) -> bool:
        """Whether the rim is the potential (:class:`fem.assembly.RimPotential`)."""
        return self.rim is not None and self.model.rim_model == "potential"

    def with_push(self, model: PlateModel) -> FvKPlate:
        """This plate under another push of the same kind (a load step).

        ``model`` may differ from :attr:`model` in ``deflection`` or ``force``
        only, and not in which of the two is given (that changes the fixed
        dofs); everything tabulated -- bases, the assembler's pattern and
        constant blocks, the rim's basis values -- is shared, only the push's
        load vector is rebuilt.

        Raises
        ------
        ValueError
            When ``model`` differs in anything else.
        """
        import copy
        from dataclasses import asdict

        old, new = asdict(self.model), asdict(model)
        changed = sorted(k for k in old if old[k] != new[k])
        if not set(changed) <= {"deflection", "force"} or \
                (old["deflection"] is None) != (new["deflection"] is None) or \
                (old["force"] is None) != (new["force"] is None):
            raise ValueError(f"with_push changes the push's size only, not {changed}")
        plate = copy.copy(self)
        plate.model = model
        plate._push_load = self._push_load_of(model.force)
        return plate

    def with_rim_strength(self, strength: float) -> FvKPlate:
        """This plate with the rim potential at another C_p (a calibration pass).

        Everything tabulated is shared, as in :meth:`with_push`; only the
        potential's density C_p / A_v changes.

        Raises
        ------
        ValueError
            When the plate's rim is not the potential.
        """
        import copy
        from dataclasses import replace

        if not self.rim_is_potential:
            raise ValueError("with_rim_strength needs the rim potential (rim_model "
                             "'potential' with rim_strength > 0)")
        if not strength > 0:
            raise ValueError(f"rim strength must be > 0, got {strength!r}")
        plate = copy.copy(self)
        plate.model = replace(self.model, rim_strength=float(strength))
        plate.rim = self.rim.with_density(self.rim.density * strength / self.model.rim_strength)
        return plate

    def _push_load_of(self, force: float | None) -> np.ndarray | None:
        """Force mode: the push as a load vector, F at the centre's vertex value
        (the vertex value dof is the point value in both elements) or spread
        over the push disk; None in deflection mode."""
        if not force:
            return None
        if self.mesh.push_radius > 0:
            return self._pad_load(self._push_inside, force)
        return np.bincount([self.centre_w], [force], minlength=self.N)

    def _pad_load(self, inside: np.ndarray, force: float) -> np.ndarray:
        """Load vector (N,) of a uniform pressure of resultant F on the push disk.

        ``inside`` (vertices,) marks the disk's vertices; its triangles are those
        with all three inside (the polygon the embedded circle bounds), and the
        pressure is F over their area, so that the resultant is F exactly.
        """
        from skfem import Basis, LinearForm

        cells = np.flatnonzero(inside[self.skmesh.t].all(axis=0))
        sub = self._carry(Basis(self.skmesh, self.basis.elem, intorder=self.intorder,
                                elements=cells))
        q = force / float(sub.dx.sum())

        @LinearForm
        def pad(v, z, _):
            return q * z

        return pad.assemble(sub)

    def facets_of(self, edges) -> np.ndarray:
        """scikit-fem facet indices of mesh ``edges`` (E, 2)."""
        if self._facet_index is None:
            self._facet_index = {tuple(sorted(e)): i for i, e in enumerate(self.skmesh.facets.T)}
        return np.array([self._facet_index[tuple(sorted(e))] for e in edges], dtype=np.int64)

    def _fixed_dofs(self):
        b = self.basis
        bf = self.facets_of(self.mesh.outer_edges)
        bd = b.get_dofs(bf)
        fixed = []
        md = self.model
        if md.edge_inplane == "immovable":
            fixed += [bd.nodal["u^1^1"], bd.nodal["u^2^1"], bd.facet["u^1^1"], bd.facet["u^2^1"]]
        elif md.edge_inplane != "free":
            raise ValueError(f"edge.inplane must be 'free' or 'immovable', got {md.edge_inplane!r}")
        else:
            fixed.append(self.u_nodal[:, self.centre])  # in-plane translation
        fixed += self._edge_bending_dofs(bd)
        if self.mesh.is_half:
            # mirror about y = 0: no normal displacement, no normal slope (w even
            # in y: with Argyris also w_y = w_xy = 0 at the line's vertices)
            sd = b.get_dofs(self.facets_of(self.mesh.symmetry_edges))
            fixed += [sd.nodal["u^2^1"], sd.facet["u^2^1"], sd.facet["u_n^2"]]
            if self.conforming:
                fixed += [sd.nodal["u_y^2"], sd.nodal["u_xy^2"]]
        if md.deflection is not None:
            fixed += [self.push_w, self.push_slopes]
        if md.fix_deflection:
            fixed.append(self.w_dofs)
        return np.unique(np.concatenate([np.ravel(f) for f in fixed]).astype(np.int64))

    def _edge_bending_dofs(self, bd) -> list:
        r"""The w dofs the edge condition holds at zero (``bd``: the edge's dofs).

        Morley: w at the vertices (both), the normal slopes (clamped). Argyris,
        in the circle's frame of :class:`fem.argyris.CircleEdge` (slots
        u_x, u_y, u_xx, u_xy, u_yy hold w_n, w_t, w_nn, w_nt, w_tt - kappa w_n):
        clamped w = w_n = w_t = w_nt = w_tt - kappa w_n = 0 and the arc's normal
        slope; simply supported w = w_t = w_tt - kappa w_n = 0 (w = 0 along
        the circle and its first two arc-length derivatives, docs/models.md).
        """
        edge = self.model.edge_bending
        if edge not in ("free", "clamped", "simply_supported"):
            raise ValueError(f"edge.bending must be 'free', 'clamped' or 'simply_supported', "
                             f"got {edge!r}")
        if edge == "free":
            return []
        names = ["u^2"]
        if self.conforming:
            names += ["u_y^2", "u_yy^2"] + (["u_x^2", "u_xy^2"] if edge == "clamped" else [])
        out = [bd.nodal[n] for n in names]
        return out + ([bd.facet["u_n^2"]] if edge == "clamped" else [])

    def _forms(self):
        from skfem import BilinearForm, Functional, LinearForm
        from skfem.helpers import dd, grad, sym_grad, trace

        md = self.model
        Y, nu, D, KG = md.young_2d, md.poisson, md.bending, md.kappa_g
        c = Y / (1 - nu**2)
        eye = np.eye(2)[:, :, None, None]

        def stress(e):
            return c * ((1 - nu) * e + nu * trace(e) * eye)

        def strain(U, W):
            return sym_grad(U) + 0.5 * np.einsum("i...,j...->ij...", grad(W), grad(W))

        def ddot(a, b):
            return np.einsum("ij...,ij...->...", a, b)

        @Functional
        def stretch(p):
            e = strain(*p["prev"])
            return 0.5 * ddot(stress(e), e)

        @Functional
        def bend(p):
            k = dd(p["prev"][1])
            return 0.5 * D * trace(k) ** 2 + KG * (k[0, 0] * k[1, 1] - k[0, 1] * k[1, 0])

        @LinearForm
        def residual(v, z, p):
            U, W = p["prev"]
            n = stress(strain(U, W))
            k = dd(W)
            return (ddot(n, sym_grad(v) + _sym_outer(grad(W), grad(z)))
                    + D * trace(k) * trace(dd(z)) + KG * ddot(_cof(k), dd(z))
                    - md.pressure * z)

        @BilinearForm
        def tangent(u, w, v, z, p):
            U, W = p["prev"]
            n = stress(strain(U, W))
            de_trial = sym_grad(u) + _sym_outer(grad(W), grad(w))
            de_test = sym_grad(v) + _sym_outer(grad(W), grad(z))
            return (ddot(stress(de_trial), de_test) + ddot(n, _sym_outer(grad(w), grad(z)))
                    + D * trace(dd(w)) * trace(dd(z)) + KG * ddot(_cof(dd(w)), dd(z)))

        kr, hr = md.rim_stiffness, md.rim_height

        @Functional
        def rim_energy(p):
            gap = np.maximum(p["prev"][1] - hr, 0.0)
            return 0.5 * kr * gap**2

        @LinearForm
        def rim_residual(v, z, p):
            return kr * np.maximum(p["prev"][1] - hr, 0.0) * z

        @BilinearForm
        def rim_tangent(u, w, v, z, p):
            return kr * (p["prev"][1] > hr) * w * z

        self._f = dict(stretch=stretch, bend=bend, residual=residual,
                       tangent=tangent, rim_energy=rim_energy, rim_residual=rim_residual,
                       rim_tangent=rim_tangent)

    def energy_terms(self, x: np.ndarray) -> dict:
        """``stretch``, ``bend``, ``rim``, ``push`` (and ``pressure``) energies of state x."""
        stretch, bend, load = self.fast.energy(x)
        out = dict(stretch=stretch, bend=bend, pressure=load)
        out["rim"] = self.rim.energy(x) if self.rim is not None else 0.0
        out["push"] = -float(self._push_load @ x) if self._push_load is not None else 0.0
        return out

    def gradient(self, x: np.ndarray) -> np.ndarray:
        g = self.fast.gradient(x)
        if self.rim is not None:
            g = g + self.rim.gradient(x)
        if self._push_load is not None:
            g = g - self._push_load
        return g

    def hessian(self, x: np.ndarray) -> sp.csr_matrix:
        """Tangent on the free dofs."""
        if self.rim_is_potential:
            return self.fast.hessian(x, scatters=[self.rim.blocks(x)])
        return self.fast.hessian(x, () if self.rim is None else [self.rim.blocks(x)])

    def reference_forms(self, x: np.ndarray):
        """(stretch, bend), gradient and full tangent from the plain scikit-fem forms.

        Slow; kept as the independent check of :mod:`fem.assembly` in the tests.
        """
        f = self._f
        ip = self.basis.interpolate(x)
        e = (float(f["stretch"].assemble(self.basis, prev=ip)),
             float(f["bend"].assemble(self.basis, prev=ip)))
        g = f["residual"].assemble(self.basis, prev=ip)
        K = f["tangent"].assemble(self.basis, prev=ip).tocsr()
        return e, g, K

    def objective(self, base: np.ndarray):
        """``fun(y, order)`` on the free dofs for :func:`dcone.newton.newton_minimize`
        (``order=0``: the energy alone)."""
        free = self.free

        def fun(y, order=1):
            x = base.copy()
            x[free] = y
            e = sum(self.energy_terms(x).values())
            if order == 0:
                return e  # the energy alone: ~60 % of energy + gradient
            g = self.gradient(x)[free]
            if order < 2:
                return e, g
            return e, g, self.hessian(x)

        return fun

    def relax_membrane(self, x: np.ndarray, backend: str = "auto") -> np.ndarray:
        """The in-plane displacement that minimises the energy at fixed deflection.

        The FvK stretching energy is quadratic in u at fixed w (the strain
        sym grad u + grad w grad w / 2 is affine in u) and, with the penalty
        rim, no other term depends on u, so one Newton step on the free u dofs
        is exact: u <- u - K_uu^{-1} g_u (with the rim potential, which depends
        on u through rho = |X + u|, the same step is a Newton step). A start
        built or transferred for w carries membrane strain that a thin sheet
        pays ~ (R/h)^2 times more for than bending; this removes the part of it
        that u can remove.

        Parameters
        ----------
        x : (N,) array
            State; its w dofs are kept.

        Returns
        -------
        (N,) array
        """
        from dcone.linalg import factorize

        is_u = np.ones(self.N, dtype=bool)
        is_u[self.w_dofs] = False
        sel = is_u[self.free]  # free u dofs, in the order of the free dofs
        if not sel.any():
            return np.array(x, dtype=float)
        K = self.hessian(x)[sel][:, sel]
        g = self.gradient(x)[self.free][sel]
        # a tiny shift for a rigid in-plane mode a free edge may leave
        shift = 1e-12 * max(float(np.max(np.abs(K.diagonal()))), 1e-300)
        fac = factorize(K + shift * sp.identity(K.shape[0], format="csr"), backend=backend)
        out = np.array(x, dtype=float)
        out[self.free[sel]] -= fac.solve(g)
        return out

    def initial(self) -> np.ndarray:
        return self.hold_push(np.zeros(self.N))

    def hold_push(self, x: np.ndarray) -> np.ndarray:
        """``x`` with the push's w dofs at the prescribed deflection (deflection mode)."""
        x = np.array(x, dtype=float)
        if self.model.deflection is not None:
            x[self.push_w] = self.model.deflection
            x[self.push_slopes] = 0.0
        return x

    def push_reaction(self, x: np.ndarray) -> float:
        """d E / d w(0): the force the push exerts on the sheet along +z.

        In deflection mode the derivative of the energy with respect to a rigid
        move of the push (all its vertex values together); in force mode the
        applied force.
        """
        if self.model.deflection is None:
            return float(self.model.force or 0.0)
        return float(self.gradient(x)[self.push_w].sum())

    def deflection_at_vertices(self, x: np.ndarray) -> np.ndarray:
        return x[self.w_nodal]

    def displacement_at_vertices(self, x: np.ndarray) -> np.ndarray:
        return x[self.u_nodal].T


# First shift of the Newton search, relative to the tangent's largest diagonal
# entry, for the plate's zero modes: the in-plane rigid rotation of a full sheet
# with a free in-plane edge, and the tilts of a sheet off its rim about a held
# centre. There an unshifted Cholesky fails or succeeds on round-off (~eps ||K||,
# 2e-16 of the diagonal); each failure costs a factorisation, and a round-off
# pivot can send a step along a tilt into the rim. 1e-14 is ~50x the round-off
# and ~1/100 of the d-cone's soft modes (docs/models.md, "Solver"). In single
# precision a shift this small is below float32's resolution of the diagonal;
# the matrix's rounding does the same. Not the lattice's
# lattice.dcone.FIRST_SHIFT (1e-8).
ROTATION_SHIFT = 1e-14

# Chord steps per Newton step (``newton_minimize(max_chord=...)``) where the
# d-cone's fold is free to slide in azimuth -- the full sheet with a free
# in-plane edge (``has_rotation_mode``); none elsewhere (``max_chord=None``).
# The slow slide to the fold's equilibrium azimuth is the soft, anharmonic
# valley where the lattice's chord steps pay; its length, not the plate's size,
# decides (docs/benchmarks.md, "Chord steps on the full sheet").
CHORD_STEPS = 50


def default_gtol(plate: FvKPlate, x: np.ndarray) -> float:
    """Newton's stopping force for the plate from state ``x``: 1e-10 of the loads
    or of the start's out-of-balance force. :func:`solve_plate` also keeps it
    above 1000 times the gradient's round-off floor (``gtol_floor`` of
    :func:`dcone.newton.newton_minimize`)."""
    model, mesh = plate.model, plate.mesh
    g = plate.objective(x)(x[plate.free], 1)[1]
    scale = max(abs(model.force or 0.0),
                abs(model.pressure) * np.ptp(mesh.points[:, 0]) ** 2,
                float(np.max(np.abs(g), initial=0.0)), 1e-300)
    return 1e-10 * scale


def solve_plate(mesh: SheetMesh, model: PlateModel, x0=None, gtol=None, maxiter=100,
                callback=None, eig_check=False, backend="auto", plate=None, max_chord=None,
                factor_precision="single"):
    """Minimise the plate energy from ``x0`` (default: flat, centre at its deflection).

    ``plate`` reuses an :class:`FvKPlate` already built for ``mesh`` and ``model``
    (its set-up, the precomputed basis data, is the costly part). ``max_chord``:
    chord steps per Newton step (:func:`dcone.newton.newton_minimize`); None:
    ``CHORD_STEPS`` on a plate with the in-plane rotation mode (the full sheet
    with a free in-plane edge, where a d-cone's fold slides in azimuth), else
    none. ``factor_precision``: of the
    Newton steps' factorisations (:func:`dcone.newton.newton_minimize`).

    Returns
    -------
    OptimizeResult
        ``x`` (all dofs), ``plate`` (:class:`FvKPlate`), ``energy`` dict,
        ``centre_deflection``, ``reaction`` (:meth:`FvKPlate.push_reaction`),
        ``max_chord`` (the chord steps per Newton step used), ``gtol`` (the
        stopping force asked for), plus the
        minimiser's fields (``nchord``: chord steps taken).
    """
    from dcone.newton import newton_minimize

    plate = FvKPlate(mesh, model) if plate is None else plate
    x = plate.initial() if x0 is None else plate.hold_push(x0)
    fun = plate.objective(x)
    floor = 0.0
    if gtol is None:
        gtol, floor = default_gtol(plate, x), 1e3
    if max_chord is None:
        max_chord = CHORD_STEPS if plate.has_rotation_mode else 0
    max_chord = int(max_chord)
    res = newton_minimize(fun, x[plate.free], gtol=gtol, maxiter=maxiter,
                          eig_check=eig_check, callback=callback, backend=backend,
                          max_chord=max_chord, gtol_floor=floor,
                          first_shift=ROTATION_SHIFT, shift_scaling="diagonal",
                          factor_precision=factor_precision)
    x[plate.free] = res.x
    res.x = x
    res.plate = plate
    res.max_chord = max_chord
    res.gtol = float(gtol)
    res.energy = plate.energy_terms(x)
    res.energy["total"] = float(sum(res.energy.values()))
    res.centre_deflection = float(x[plate.centre_w])
    res.reaction = plate.push_reaction(x)
    return res
