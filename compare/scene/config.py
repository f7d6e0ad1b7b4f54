"""The scene: one validated configuration for a d-cone run.

A scene is a TOML document (or a preset) with the tables below. Unknown keys,
wrong types and out-of-range values are rejected with a message that names the
key and the value (:class:`ConfigError`). The keys ``sheet.shape``,
``sheet.size``, ``sheet.thickness``, ``rim.radius``, ``push.deflection``,
``push.force``, ``solver.method``, ``solver.gtol`` and ``seed`` are a contract.
"""

from __future__ import annotations

import copy
import math
import tomllib
from pathlib import Path
from typing import Any, Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    ValidationError,
    field_validator,
    model_validator,
)

from dcone import params as P
from dcone.moduli import plate_moduli
from dcone.params import SceneParams

PRESETS: dict[str, dict[str, Any]] = {
    # Wang & Witten, Fig. 1: R_p = 60 a, R = 38 a, h = 0.102 a, epsilon = 0.095
    "paper": {
        "sheet": {"shape": "hexagon", "size": 60, "thickness": 0.102},
        "rim": {"radius": 38.0},
        "push": {"deflection": 0.095},
    },
    # a small sheet on which one fold is stable at epsilon = 0.15 (at 0.1 it
    # buckles into two)
    "small": {
        "sheet": {"shape": "hexagon", "size": 20, "thickness": 0.1},
        "rim": {"radius": 13.0},
        "push": {"deflection": 0.15},
    },
}


class ConfigError(ValueError):
    """A scene that cannot be run; the message names the key and the value."""


class _Strict(BaseModel):
    # strict: a string or a bool where a number belongs is an error quoting what
    # the user wrote, not a coerced value; NaN and infinities are never a setting
    model_config = ConfigDict(extra="forbid", strict=True, allow_inf_nan=False,
                              validate_assignment=True)


def _int_or_auto(key: str, v, minimum: int):
    """An ``int | 'auto'`` key, checked before pydantic's coercion (which would take
    True, -1.0 or "-3" as ints)."""
    if v == "auto":
        return v
    if isinstance(v, bool) or not isinstance(v, int) or v < minimum:
        raise ValueError(f"{key} = {_as_written(v)} must be 'auto' or an int >= {minimum}")
    return v


def _number_or_auto(key: str, v, ok, what: str):
    """A ``float | 'auto'`` key's range, checked on the value the user wrote (before
    pydantic's union, whose two messages would otherwise both be shown)."""
    if isinstance(v, (int, float)) and not isinstance(v, bool) and not ok(v):
        raise ValueError(f"{key} = {_as_written(v)} must be 'auto' or {what}")
    return v


class Sheet(_Strict):
    shape: Literal["hexagon", "disk"] = "hexagon"
    size: float = Field(60, gt=0, le=2000, description="hexagon side R_p or disk radius (a); "
                        "a lattice larger than the memory free is refused before the solve")
    thickness: float = Field(0.102, gt=0, description="thickness h (a)")
    spacing: float = Field(1.0, gt=0, description="lattice spacing a")


class Material(_Strict):
    spring: float = Field(1.0, gt=0, description="spring constant k")
    young: float | None = Field(None, gt=0, description="3D Young modulus Y (fem); "
                                "None: the lattice-equivalent plate")
    poisson: float | None = Field(None, gt=-1, lt=0.5, description="Poisson ratio (fem)")
    gaussian_modulus: float | Literal["continuum", "lattice"] = "continuum"


class Edge(_Strict):
    bending: Literal["free", "clamped", "simply_supported"] = "free"
    inplane: Literal["free", "immovable"] = "free"


class Load(_Strict):
    pressure: float = 0.0


class Fem(_Strict):
    mesh_size: float | Literal["auto"] = Field(
        "auto", description="element size away from rim and core (fixed) or of the first "
        "level (adaptive); auto: 3 fixed, min(6, sheet.size / 4) adaptive")
    refinement: Literal["auto", "adaptive", "fixed"] = Field(
        "auto", description="adaptive: re-mesh from an error indicator until fem.tolerance; "
        "auto: adaptive in a d-cone scene (rim, push.deflection), else fixed")
    tolerance: float = Field(0.02, gt=0, lt=1, description="adaptive: the relative error "
                             "of the energy, push force and region integrals to stop at")
    max_levels: int = Field(4, ge=1, le=12, description="adaptive: re-meshed levels after "
                            "the first at most")
    min_size: float | None = Field(None, gt=0, description="adaptive: the smallest element "
                                   "(None: a quarter of the first level's core size)")
    rim_size: float | None = Field(None, gt=0)
    core_size: float | None = Field(None, gt=0)
    core_grading: float | None = Field(
        None, gt=0, description="slope of the element size away from the push (None: "
        "grow to mesh_size over a quarter of the sheet)")
    element: Literal["auto", "p3-morley", "p2-morley", "p3-argyris", "p4-argyris"] = Field(
        "auto", description="auto: p3-argyris, except p3-morley on a supported hexagon; "
        "the argyris elements take a clamped or simply supported edge on the disk only")
    maxiter: int = Field(200, ge=1)
    chord_steps: Literal["auto"] | int = Field(
        "auto", description="chord steps per Newton step (int >= 0); auto: 50 on a full "
                            "sheet with a free in-plane edge, else 0")
    symmetry: Literal["none", "mirror"] = "none"
    continuation: list[float] = Field(
        default_factory=list, description="coarser mesh sizes solved first, coarse to fine")
    start_half_widths: list[float] = Field(
        default_factory=list,
        description="more d-cone starts on the first level (lifted-sector half-widths, rad); "
                    "the lowest minimum is continued")

    start: Literal["developable", "penalty"] = Field(
        "developable", description="the potential-rim plate's start: the developable cone, "
        "or the penalty plate's minimum on the first level's mesh lowered by rim.distance "
        "(solved first); on any other plate the developable cone")
    load_steps: list[float] = Field(
        default_factory=list,
        description="load continuation in the push: fractions of push.deflection (or "
                    "push.force) solved first on the first mesh level, increasing in (0, 1)")

    @field_validator("mesh_size", mode="before")
    @classmethod
    def _mesh_size(cls, v):
        return _number_or_auto("fem.mesh_size", v, lambda x: x > 0, "a size > 0")

    @field_validator("load_steps")
    @classmethod
    def _load_steps(cls, v):
        if any(not 0 < f < 1 for f in v) or any(not a < b for a, b in zip(v, v[1:], strict=False)):
            raise ValueError(f"fem.load_steps = {v!r} must be fractions of the push "
                             "increasing in (0, 1)")
        return v

    @field_validator("chord_steps", mode="before")
    @classmethod
    def _chord_steps(cls, v):
        return _int_or_auto("fem.chord_steps", v, 0)

    @field_validator("start_half_widths")
    @classmethod
    def _start_half_widths(cls, v):
        for hw in v:
            if not 0 < hw < math.pi:
                raise ValueError(f"fem.start_half_widths: {hw!r} is not in (0, pi)")
        return v


class Rim(_Strict):
    enabled: bool = True
    radius: float = Field(38.0, gt=0, description="rim radius R (a)")
    stiffness: float | Literal["auto"] = Field("auto", description="fem contact penalty")
    strength: float | Literal["auto"] = Field("auto", description="C_p, or auto")
    distance: float = Field(1.0, gt=0, le=5, description="target vertex-rim distance (a)")
    model: Literal["auto", "penalty", "potential"] = Field(
        "auto", description="the plate's rim: a stiff penalty on the rim circle, or the "
        "lattice's C_p / d^8 potential as an area density; auto: penalty on the plate, the "
        "potential on the lattice (its only rim)")

    @field_validator("stiffness", mode="before")
    @classmethod
    def _stiffness(cls, v):
        return _number_or_auto("rim.stiffness", v, lambda x: 0 < x < math.inf, "a number > 0")

    @field_validator("strength", mode="before")
    @classmethod
    def _strength(cls, v):
        return _number_or_auto("rim.strength", v, lambda x: 0 < x < math.inf, "a number > 0")


class Push(_Strict):
    deflection: float | None = Field(None, description="epsilon = d / R")
    force: float | None = Field(None, description="push force F (k a)")
    xi: float = Field(0.1, gt=0, description="width of the centring factor G (a)")
    radius: float | Literal["auto"] = Field(
        "auto", description="radius rho of the push: a rigid flat punch glued to the sheet "
        "(a); 0: a point; auto: the plate's the sheet thickness in a d-cone scene pushed by a "
        "deflection, else (and on the lattice) a point")

    @field_validator("radius", mode="before")
    @classmethod
    def _radius(cls, v):
        return _number_or_auto("push.radius", v, lambda x: 0 <= x < math.inf, "a number >= 0")


class Solver(_Strict):
    method: Literal["newton", "cg", "lbfgs"] = "newton"
    gtol: float = Field(1e-8, gt=0, lt=1, description="max-norm of the net force (k a)")
    maxiter: int = Field(500, ge=1)
    max_step: float = Field(0.3, gt=0, description="Newton step cap per coordinate (a)")
    backend: Literal["auto", "pardiso", "cholmod", "splu"] = "auto"
    threads: Literal["auto"] | int = Field(
        "auto", description="threads of the factorisations (MKL); auto: the cores free "
        "when the run starts, one in a sweep's worker")
    factor_precision: Literal["single", "double"] = Field(
        "single", description="precision of the Newton steps' factorisations (pardiso): "
        "single = float32 with a double-precision residual check, falling back to double; "
        "the minimum check is double either way")


    @field_validator("threads", mode="before")
    @classmethod
    def _threads(cls, v):
        return _int_or_auto("solver.threads", v, 1)


class Start(_Strict):
    shape: Literal["developable", "lifted_cone"] = "developable"
    fold_angle: float = Field(0.12, ge=-math.pi, le=math.pi, description="lifted-sector angle")
    half_width: float | Literal["auto"] = Field(
        "auto", description="lifted-sector half-width (rad); auto: 1.0 lattice, 0.7 fem")
    amplitude: float = Field(2.2, ge=0)
    width: float = Field(0.7, gt=0)
    noise: float = Field(1e-3, ge=0)

    @field_validator("half_width", mode="before")
    @classmethod
    def _half_width(cls, v):
        return _number_or_auto("start.half_width", v, lambda x: 0 < x < math.pi, "in (0, pi)")


# the lifted-sector half-width of the developable start per model: the lattice's
# gives one fold in the paper and small scenes; the plate's lies near its lifted
# region, so its take-off points need not slide along the rim into a higher
# minimum (docs/models.md, "Solver")
START_HALF_WIDTH = {"lattice": 1.0, "fem": 0.7, "ideal": 1.0}


class Scene(_Strict):
    model: Literal["lattice", "fem", "ideal"] = "lattice"
    seed: int = Field(0, ge=0)
    sheet: Sheet = Sheet()
    material: Material = Material()
    rim: Rim = Rim()
    push: Push = Push()
    solver: Solver = Solver()
    start: Start = Start()
    edge: Edge = Edge()
    load: Load = Load()
    fem: Fem = Fem()

    def push_radius(self) -> float:
        """``push.radius`` with ``auto`` resolved (a): on the plate the thickness h
        in a d-cone scene in deflection mode (a plate cannot resolve a narrower
        push), else 0 (a point push); on the lattice 0 (its centre vertex)."""
        r = self.push.radius
        if r != "auto":
            return float(r)
        dcone = self.rim.enabled and self.push.deflection is not None
        return float(self.sheet.thickness) if dcone and self.model == "fem" else 0.0

    def rim_model(self) -> str:
        """``rim.model`` with ``auto`` resolved: the potential on the lattice (its only
        rim) and the ideal cone (whose rim is a constraint), the penalty on the plate."""
        if self.rim.model != "auto":
            return self.rim.model
        return "penalty" if self.model == "fem" else "potential"

    def plate_element(self) -> str:
        """``fem.element`` with ``auto`` resolved: the conforming P3 x Argyris
        plate (the d-cone: its energy converges from above, Morley's does not
        converge at the push; on a supported disk O(h^4) against Morley's
        O(h^2): docs/models.md), except on a supported hexagon, where Argyris
        has no edge conditions and the Morley plate is used."""
        el = self.fem.element
        if el != "auto":
            return el
        supported_hexagon = self.edge.bending != "free" and self.sheet.shape != "disk"
        return "p3-morley" if supported_hexagon else "p3-argyris"

    def plate_refinement(self) -> str:
        """``fem.refinement`` with ``auto`` resolved: adaptive in a d-cone scene (a
        rim and a prescribed push), fixed elsewhere (the verification plates)."""
        if self.fem.refinement != "auto":
            return self.fem.refinement
        return "adaptive" if self.rim.enabled and self.push.deflection is not None else "fixed"

    def plate_mesh_size(self) -> float:
        """``fem.mesh_size`` with ``auto`` resolved (a): 3 on a fixed mesh, the first
        level's min(6, sheet.size / 4) when adaptive."""
        ms = self.fem.mesh_size
        if ms != "auto":
            return float(ms)
        return min(6.0, self.sheet.size / 4) if self.plate_refinement() == "adaptive" else 3.0

    def plate_bending_modulus(self) -> float:
        """The plate's bending modulus D (:func:`dcone.moduli.plate_moduli`)."""
        m = self.material
        return plate_moduli(self.sheet.thickness, m.spring, m.young, m.poisson)["bending"]

    def params(self) -> SceneParams:
        """The scene as the numerical core's typed parameters, every ``auto``
        resolved for ``model`` (:mod:`dcone.params`)."""
        sh, m, r, pu, so, st, fs = (self.sheet, self.material, self.rim, self.push,
                                    self.solver, self.start, self.fem)

        def given(v):
            return None if v == "auto" else float(v)

        return SceneParams(
            sheet=P.Sheet(sh.shape, float(sh.size), sh.thickness, sh.spacing),
            material=P.Material(m.spring, m.young, m.poisson, m.gaussian_modulus),
            rim=P.Rim(r.enabled, r.radius, given(r.stiffness), given(r.strength), r.distance,
                      self.rim_model()),
            push=P.Push(pu.deflection, pu.force, pu.xi, self.push_radius()),
            solver=P.Solver(so.method, so.gtol, so.maxiter, so.max_step, so.backend,
                            so.factor_precision),
            start=P.Start(st.shape, st.fold_angle, self.start_half_width(), st.amplitude,
                          st.width, st.noise, self.seed),
            edge=P.Edge(self.edge.bending, self.edge.inplane),
            load=P.Load(self.load.pressure),
            mesh=P.PlateMesh(
                self.plate_mesh_size(), fs.rim_size, fs.core_size, fs.core_grading,
                self.plate_element(), fs.maxiter,
                None if fs.chord_steps == "auto" else fs.chord_steps, fs.symmetry,
                tuple(fs.continuation), tuple(fs.start_half_widths), tuple(fs.load_steps),
                self.plate_refinement(), fs.tolerance, fs.max_levels, fs.min_size,
                fs.start),
        )

    def start_half_width(self) -> float:
        """``start.half_width`` with ``auto`` resolved for the scene's model (rad)."""
        hw = self.start.half_width
        return START_HALF_WIDTH[self.model] if hw == "auto" else float(hw)

    @model_validator(mode="after")
    def _physics(self):
        d, f = self.push.deflection, self.push.force
        if self.model == "lattice" or self.rim.enabled or not self.load.pressure:
            if (d is None) == (f is None):
                raise ValueError("push: give exactly one of push.deflection or push.force")
        elif d is not None and f is not None:
            raise ValueError("push: give at most one of push.deflection or push.force")
        if self.model == "lattice":
            self._lattice_only()
        elif self.model == "ideal":
            self._ideal_only()
        else:
            self._fem_only()
        return self

    def _ideal_only(self):
        d = self.push.deflection
        if self.sheet.shape != "hexagon":
            raise ValueError(f"sheet.shape = {self.sheet.shape!r}: the ideal cone is drawn on "
                             "the lattice's hexagon")
        if self.sheet.size != int(self.sheet.size) or self.sheet.size < 2:
            raise ValueError(f"sheet.size = {self.sheet.size!r}: the ideal cone's hexagon side "
                             "is a whole number of spacings, at least 2")
        if not self.rim.enabled or d is None:
            raise ValueError("model = 'ideal' is the d-cone on its rim pushed by push.deflection "
                             "(rim.enabled = true, no push.force)")
        if not 0 < d <= 0.25:
            raise ValueError(f"push.deflection = {d!r} is outside (0, 0.25]")
        inscribed = self.sheet.size * self.sheet.spacing * math.sqrt(3) / 2
        if not self.rim.radius < inscribed:
            raise ValueError(f"rim.radius = {self.rim.radius!r} must lie inside the sheet "
                             f"(below {inscribed:.4g})")

    def _fem_only(self):
        if self.sheet.shape == "disk":
            inscribed = self.sheet.size
        else:
            inscribed = self.sheet.size * math.sqrt(3) / 2
        if self.rim.enabled and not self.rim.radius < inscribed:
            raise ValueError(f"rim.radius = {self.rim.radius!r} must lie inside the sheet "
                             f"(below {inscribed:.4g})")
        mesh_size = self.plate_mesh_size()
        if mesh_size > self.sheet.size / 2:
            raise ValueError(f"fem.mesh_size = {mesh_size!r} is too coarse for "
                             f"sheet.size = {self.sheet.size!r} (at most half of it)")
        if self.fem.symmetry == "mirror" and self.push.deflection is None:
            raise ValueError("fem.symmetry = 'mirror' needs push.deflection (the d-cone scene)")
        levels = list(self.fem.continuation) + [mesh_size]
        if any(not b < a for a, b in zip(levels, levels[1:], strict=False)) or levels[0] > \
                self.sheet.size / 2:
            raise ValueError(f"fem.continuation = {self.fem.continuation!r} must be mesh sizes "
                             f"decreasing to fem.mesh_size = {mesh_size!r}, each at "
                             f"most half of sheet.size")
        rho, inside = self.push_radius(), self.rim.radius if self.rim.enabled else inscribed
        if not rho < inside / 4:
            raise ValueError(f"push.radius = {rho!r} must be below a quarter of the "
                             f"{'rim radius' if self.rim.enabled else 'sheet'} ({inside / 4:.4g})")
        if self.plate_element().endswith("argyris") and self.edge.bending != "free" and \
                self.sheet.shape != "disk":
            raise ValueError(f"fem.element = {self.fem.element!r} with edge.bending = "
                             f"{self.edge.bending!r} needs sheet.shape = 'disk' (Argyris holds a "
                             f"supported edge on a circle), got {self.sheet.shape!r}")
        d = self.push.deflection
        if d is not None and not 0 < d <= 0.25 and self.rim.enabled:
            raise ValueError(f"push.deflection = {d!r} is outside (0, 0.25]")
        g = self.material.gaussian_modulus
        if not isinstance(g, str):
            D = self.plate_bending_modulus()
            if not -2 * D < g < 0:
                raise ValueError(f"material.gaussian_modulus = {g!r} must lie in (-2 D, 0) = "
                                 f"({-2 * D:.4g}, 0): outside it the bending energy "
                                 "(D/2)(c1 + c2)^2 + kappa_G c1 c2 is not positive")

    def _lattice_only(self):
        d, f = self.push.deflection, self.push.force
        if self.sheet.shape != "hexagon":
            raise ValueError(f"sheet.shape = {self.sheet.shape!r}: the lattice is a hexagon")
        if self.sheet.size != int(self.sheet.size) or self.sheet.size < 2:
            raise ValueError(f"sheet.size = {self.sheet.size!r}: the lattice's hexagon side "
                             "is a whole number of spacings, at least 2")
        if not self.rim.enabled:
            raise ValueError("rim.enabled = false: the lattice d-cone always has its rim")
        if self.material.young is not None or self.material.poisson is not None:
            raise ValueError("material.young / material.poisson are fem keys; the lattice's "
                             "moduli follow from material.spring and sheet.thickness")
        if d is not None and not 0 < d <= 0.25:
            raise ValueError(f"push.deflection = {d!r} is outside (0, 0.25] (lattice validity)")
        if f is not None and not f > 0:
            raise ValueError(f"push.force = {f!r} must be positive")
        rho = self.push_radius()
        if rho > 0 and f is not None:
            raise ValueError(f"push.radius = {rho!r}: the lattice's punch needs "
                             "push.deflection (its force potential acts on the centre vertex)")
        if not rho < self.rim.radius / 4:
            raise ValueError(f"push.radius = {rho!r} must be below a quarter of the rim radius "
                             f"({self.rim.radius / 4:.4g})")
        a = self.sheet.spacing
        if self.sheet.thickness >= a:
            raise ValueError(
                f"sheet.thickness = {self.sheet.thickness!r} must be below the lattice "
                f"spacing {a!r} (the lattice is a thin plate only for h < a)"
            )
        inscribed = self.sheet.size * a * math.sqrt(3) / 2
        if not self.rim.radius < inscribed - 2 * a:
            raise ValueError(
                f"rim.radius = {self.rim.radius!r} must lie inside the sheet: below "
                f"{inscribed - 2 * a:.4g} (inscribed radius of sheet.size = {self.sheet.size} "
                f"minus 2 a)"
            )
        if self.rim.radius < 3 * a:
            raise ValueError(f"rim.radius = {self.rim.radius!r} must be at least 3 a")
        if self.rim.model == "penalty":
            raise ValueError("rim.model = 'penalty': the lattice's rim is its C_p / d^8 "
                             "potential (the penalty is the plate's)")


def _format_error(exc: ValidationError) -> str:
    lines = []
    for err in exc.errors():
        loc = ".".join(str(p) for p in err["loc"] if not str(p).startswith("function-"))
        # pydantic appends the union member's type to loc; keep the key
        loc = loc.replace(".float", "").replace(".literal['auto']", "")
        msg = err["msg"].removeprefix("Value error, ")
        if err["type"] == "extra_forbidden":
            lines.append(f"unknown key {loc!r}")
        elif loc and err["type"] != "value_error":
            lines.append(f"{loc} = {_as_written(err.get('input'))}: {msg}")
        else:
            lines.append(msg)
    return "; ".join(dict.fromkeys(lines))


def _as_written(v) -> str:
    """A value as the user wrote it in TOML (``true``, ``"20"``), for messages."""
    if isinstance(v, dict):
        return "{" + ", ".join(f"{k} = {_as_written(x)}" for k, x in v.items()) + "}"
    try:
        return _toml_value(v)
    except TypeError:
        return repr(v)


def deep_merge(base: dict, over: dict) -> dict:
    out = copy.deepcopy(base)
    for key, val in over.items():
        if isinstance(val, dict) and isinstance(out.get(key), dict):
            out[key] = deep_merge(out[key], val)
        else:
            out[key] = copy.deepcopy(val)
    return out


def parse_override(item: str) -> tuple[list[str], Any]:
    """``"rim.radius=30"`` -> (["rim", "radius"], 30.0); values are TOML literals,
    a bare word is a string."""
    if "=" not in item:
        raise ConfigError(f"--set {item!r}: expected key=value")
    key, raw = item.split("=", 1)
    key, raw = key.strip(), raw.strip()
    if not key:
        raise ConfigError(f"--set {item!r}: empty key")
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw
    return key.split("."), value


def apply_override(doc: dict, path: list[str], value: Any) -> dict:
    doc = copy.deepcopy(doc)
    node = doc
    for part in path[:-1]:
        nxt = node.setdefault(part, {})
        if not isinstance(nxt, dict):
            raise ConfigError(f"--set {'.'.join(path)}: {part!r} is not a table")
        node = nxt
    node[path[-1]] = value
    return doc


def read_toml(path: str | Path, what: str) -> dict:
    """Parse a TOML file; a missing or malformed file is a :class:`ConfigError`."""
    p = Path(path)
    if p.is_dir():
        raise ConfigError(f"{what} {str(p)!r} is a directory, not a TOML file")
    if not p.is_file():
        raise ConfigError(f"{what} {str(p)!r} not found")
    try:
        return tomllib.loads(p.read_text())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{what} {str(p)!r} is not valid TOML: {exc}") from exc
    except OSError as exc:
        raise ConfigError(f"{what} {str(p)!r} cannot be read: {exc.strerror}") from exc


def load_scene(
    path: str | Path | None = None,
    preset: str | None = None,
    overrides: list[str] | None = None,
    model: str | None = None,
) -> Scene:
    """Resolve a scene: defaults, then the preset, the file, ``--model`` and ``--set``.

    Raises
    ------
    ConfigError
        For a missing file, bad TOML, an unknown preset, key, type or value.
    """
    base: dict = {}
    if preset is not None:
        if preset not in PRESETS:
            raise ConfigError(f"unknown preset {preset!r}; known: {', '.join(sorted(PRESETS))}")
        base = copy.deepcopy(PRESETS[preset])
    user: dict = {} if path is None else read_toml(path, "config file")
    if model is not None:
        user["model"] = model
    for item in overrides or []:
        key, value = parse_override(item)
        user = apply_override(user, key, value)
    upush = user.get("push")
    if isinstance(upush, dict) and "force" in upush and "deflection" not in upush:
        # a force given by the user replaces the preset's deflection
        base.get("push", {}).pop("deflection", None)
    doc = deep_merge(base, user)
    return validate_scene(doc)


def validate_scene(doc: dict) -> Scene:
    if not isinstance(doc, dict):
        raise ConfigError("a scene must be a table")
    loaded = isinstance(doc.get("load"), dict) and doc["load"].get("pressure")
    if "push" not in doc and not loaded:
        # the paper's deflection, unless the plate is loaded by a pressure instead
        doc = deep_merge(doc, {"push": {"deflection": PRESETS["paper"]["push"]["deflection"]}})
    try:
        return Scene.model_validate(doc)
    except ValidationError as exc:
        raise ConfigError(_format_error(exc)) from None


def to_toml(data: dict, prefix: str = "") -> str:
    """Serialise a nested dict of scalars to TOML (None values are omitted)."""
    scalars, tables = [], []
    for key, val in data.items():
        if isinstance(val, dict):
            tables.append((key, val))
        elif val is not None:
            scalars.append(f"{key} = {_toml_value(val)}")
    out = []
    if scalars:
        if prefix:
            out.append(f"[{prefix}]")
        out.extend(scalars)
        out.append("")
    for key, val in tables:
        out.append(to_toml(val, f"{prefix}.{key}" if prefix else key))
    return "\n".join(out)


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {v!r} to TOML")
