"""Typed parameters of a d-cone solve, shared by both models.

Frozen dataclasses that mirror the scene's config tables (the user guide's
"Configuration keys"), with every ``auto`` resolved for the model that solves
it: the numerical core takes these, never the validated config itself, so it
depends on nothing but numpy and scipy. :meth:`compare.config.Scene.params`
builds them from a validated scene; a library user builds them directly.
Lengths are in lattice spacings a, energies in k a^2, forces in k a.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields, replace


@dataclass(frozen=True)
class Sheet:
    """``[sheet]``: outline, hexagon side R_p (or disk radius), thickness h, spacing a."""

    shape: str = "hexagon"
    size: float = 60.0
    thickness: float = 0.102
    spacing: float = 1.0


@dataclass(frozen=True)
class Material:
    """``[material]``: spring constant k; the plate's Y, nu and kappa_G (None: the
    lattice-equivalent plate, :func:`dcone.moduli.plate_moduli`)."""

    spring: float = 1.0
    young: float | None = None
    poisson: float | None = None
    gaussian_modulus: float | str = "continuum"


@dataclass(frozen=True)
class Rim:
    """``[rim]``: the container of radius R in the plane z = 0.

    ``strength`` is the lattice's C_p (None: calibrated to put the nearest
    vertex ``distance`` from the rim); ``stiffness`` the plate's penalty per
    length (None: the plate's rule).
    """

    enabled: bool = True
    radius: float = 38.0
    stiffness: float | None = None
    strength: float | None = None
    distance: float = 1.0
    model: str = "penalty"


@dataclass(frozen=True)
class Push:
    """``[push]``: exactly one of the deflection epsilon = d / R and the force F;
    the force potential's centring width xi; the plate's push-disk radius rho
    (resolved: 0 is a point)."""

    deflection: float | None = None
    force: float | None = None
    xi: float = 0.1
    radius: float = 0.0


@dataclass(frozen=True)
class Solver:
    """``[solver]``: minimiser, stopping force (max-norm, k a), limits, factorisation."""

    method: str = "newton"
    gtol: float = 1e-8
    maxiter: int = 500
    max_step: float = 0.3
    backend: str = "auto"
    factor_precision: str = "single"


@dataclass(frozen=True)
class Start:
    """``[start]``: the symmetry-breaking start (half-width resolved, rad) and the
    seed of its noise."""

    shape: str = "developable"
    fold_angle: float = 0.12
    half_width: float = 1.0
    amplitude: float = 2.2
    width: float = 0.7
    noise: float = 1e-3
    seed: int = 0


@dataclass(frozen=True)
class Edge:
    """``[edge]``: the plate's outer-edge conditions on w and on u."""

    bending: str = "free"
    inplane: str = "free"


@dataclass(frozen=True)
class Load:
    """``[load]``: the plate's uniform pressure q along +z."""

    pressure: float = 0.0


@dataclass(frozen=True)
class PlateMesh:
    """``[fem]``: the plate's mesh, element (resolved) and Newton settings.

    ``chord_steps`` None: the plate's rule (:func:`fem.plate.solve_plate`).
    ``refinement`` "adaptive": ``mesh_size`` is the first level's, re-meshed
    from the error indicator (:mod:`fem.adapt`) until ``tolerance`` or
    ``max_levels``; ``min_size`` None: a quarter of the first level's core size.
    ``start`` "penalty": a potential-rim d-cone starts from the penalty plate's
    minimum on the first level's mesh, lowered by ``rim.distance``
    (:func:`fem.dcone.solve_ladder`); "developable" (and on any other plate): the
    developable start.
    """

    mesh_size: float = 3.0
    rim_size: float | None = None
    core_size: float | None = None
    core_grading: float | None = None
    element: str = "p3-argyris"
    maxiter: int = 200
    chord_steps: int | None = None
    symmetry: str = "none"
    continuation: tuple[float, ...] = ()
    start_half_widths: tuple[float, ...] = ()
    load_steps: tuple[float, ...] = ()
    refinement: str = "fixed"
    tolerance: float = 0.02
    max_levels: int = 4
    min_size: float | None = None
    start: str = "developable"


@dataclass(frozen=True)
class SceneParams:
    """One d-cone set-up for either model: the config's tables, resolved."""

    sheet: Sheet = field(default_factory=Sheet)
    material: Material = field(default_factory=Material)
    rim: Rim = field(default_factory=Rim)
    push: Push = field(default_factory=Push)
    solver: Solver = field(default_factory=Solver)
    start: Start = field(default_factory=Start)
    edge: Edge = field(default_factory=Edge)
    load: Load = field(default_factory=Load)
    mesh: PlateMesh = field(default_factory=PlateMesh)

    @classmethod
    def from_tables(cls, **tables: dict) -> SceneParams:
        """A set-up from tables of keys, the rest at their defaults:
        ``SceneParams.from_tables(rim=dict(radius=13.0), push=dict(deflection=0.15))``."""
        return cls().updated(**tables)

    def updated(self, **tables: dict) -> SceneParams:
        """A copy with the given keys of each table replaced:
        ``p.updated(solver=dict(gtol=1e-10), rim=dict(strength=2e-6))``."""
        known = {f.name for f in fields(self)}
        unknown = set(tables) - known
        if unknown:
            raise TypeError(f"unknown table(s) {sorted(unknown)}; known: {sorted(known)}")
        return replace(self, **{name: replace(getattr(self, name), **keys)
                                for name, keys in tables.items()})
