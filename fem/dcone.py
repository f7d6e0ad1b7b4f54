"""The d-cone on the Föppl-von Kármán plate: mesh ladder, starts, and the solve.

The plate counterpart of :func:`lattice.dcone.solve_dcone`: it takes the same
typed parameters (:class:`dcone.params.SceneParams`) and returns a result of
the same shape (``positions``, ``reference``, ``triangles``, ``energy``,
``epsilon``, ``push_force``, ``z_contact``, ... below). The set-up: a gmsh
sheet with the rim circle r = R embedded, the rim as a unilateral penalty on
w along it (the rim at z = 0), the centre pushed by a rigid flat punch of
radius rho (deflection mode) or a force, optionally only the half y >= 0 with
mirror conditions, and a ladder of coarser meshes solved first.
"""

from __future__ import annotations

import time

import numpy as np
from scipy.optimize import OptimizeResult

from dcone.moduli import plate_moduli
from dcone.params import SceneParams

PENETRATION_LIMIT = 0.1  # rim penetration beyond this x h is a failed contact
RIM_PENALTY = 1e4  # the penalty rule: this x D / l^3, l the rim element size


def plate_material(p: SceneParams) -> dict:
    """The plate's moduli (:func:`dcone.moduli.plate_moduli`) of a set-up."""
    m = p.material
    return plate_moduli(p.sheet.thickness, m.spring, m.young, m.poisson, m.gaussian_modulus)


def core_size(p: SceneParams, level: float | None = None) -> float:
    """Element size at the push on the mesh of size ``level`` (default the final one).

    ``mesh.core_size`` if set, scaled with the level (as the rim size); else
    level / 3 for a point push, and for a push disk of radius rho the smaller
    of that and rho / 10: the punch's edge is where the deflection bends most
    sharply (docs/models.md, "The push"). It depends on the level only, not on
    the final mesh, so a continuation ladder's levels are the same meshes
    whatever mesh it ends on: the sizes of a mesh study lie on one branch.
    """
    fs = p.mesh
    level = fs.mesh_size if level is None else level
    if fs.core_size is not None:
        return fs.core_size * level / fs.mesh_size
    rho = p.push.radius
    return min(level / 3, rho / 10) if rho > 0 else level / 3


def rim_stiffness(p: SceneParams, bending: float, rim_len: float) -> float:
    """The rim penalty per unit length: ``rim.stiffness``, else RIM_PENALTY D / l^3
    (1e4 times the bending stiffness of one rim element of length l)."""
    if p.rim.stiffness is not None:
        return float(p.rim.stiffness)
    return RIM_PENALTY * bending / rim_len**3


def rim_strength(p: SceneParams, bending: float) -> float:
    """The rim potential's C_p (energy x length^8): ``rim.strength``, else the
    lattice's first estimate (:func:`fem.rim.estimate_rim_strength`, at the
    push's epsilon -- 0.1 in force mode, as the lattice -- and ``rim.distance``),
    which :func:`fem.rim.calibrate_rim_strength` corrects."""
    if p.rim.strength is not None:
        return float(p.rim.strength)
    from fem.rim import estimate_rim_strength

    eps = p.push.deflection if p.push.deflection is not None else 0.1
    return estimate_rim_strength(bending, eps, p.rim.radius, p.sheet.spacing, p.rim.distance)


def rim_size(p: SceneParams, level: float) -> float:
    """Element size at the rim on the mesh of size ``level``: ``mesh.rim_size`` (or a
    third of ``mesh.mesh_size``) scaled with the level, as the core size is."""
    return (p.mesh.rim_size or p.mesh.mesh_size / 3) * level / p.mesh.mesh_size


def start_contact_height(p: SceneParams) -> float:
    """Where the sheet starts on its rim: rim.distance below the rim circle on the
    potential (its stand-off, refined by :func:`_potential_passes`), on it (0) on the
    penalty."""
    return -p.rim.distance if p.rim.enabled and p.rim.model == "potential" else 0.0


def developable_start(plate, p: SceneParams, fold_angle=None, half_width=None,
                      epsilon=None) -> np.ndarray:
    """The lattice's developable start (:func:`dcone.geometry.developable_cone`),
    projected onto the plate's spaces (at the push, or at ``epsilon`` during a
    load continuation); (N,) dofs."""
    from dcone.geometry import developable_cone
    from fem.assembly import l2_project

    model = plate.model
    R = model.rim_radius
    eps = p.push.deflection if epsilon is None else epsilon
    angle = p.start.fold_angle if fold_angle is None else fold_angle
    hw = p.start.half_width if half_width is None else half_width
    args = (R, eps, start_contact_height(p), angle, hw)

    def disp(q):
        x, y, _ = developable_cone(q[0], q[1], *args)
        return np.array([x - q[0], y - q[1]])

    def height(q):
        return developable_cone(q[0], q[1], *args)[2]

    bu, bw = plate.basis.split_bases()
    x0 = np.zeros(plate.N)
    iu, iw = plate.basis.split_indices()
    x0[iu] = l2_project(bu, disp)
    x0[iw] = l2_project(bw, height)
    x0[plate.centre_w] = model.deflection
    return x0


def _stages(p: SceneParams, mesh) -> list:
    """(mesh size, load fraction) of every stage: the first level at the load
    steps' fractions of the push, then every level at the full push."""
    levels = [] if mesh is not None else list(p.mesh.continuation)
    levels.append(p.mesh.mesh_size)
    return [(levels[0], f) for f in p.mesh.load_steps] + [(lv, 1.0) for lv in levels]


def _stage_plate(p: SceneParams, mat: dict, rim_len: float, fraction: float, lmesh, previous):
    """The plate of one stage: its model (push at ``fraction``, the rim penalty of
    rim elements of length ``rim_len``), and the plate built on ``lmesh`` (or
    ``previous``'s data reused on the same mesh)."""
    from fem.plate import FvKPlate, PlateModel

    R = p.rim.radius if p.rim.enabled else None
    eps = p.push.deflection
    k_rim = 0.0 if R is None else rim_stiffness(p, mat["bending"], rim_len)
    rim_model = p.rim.model
    cp = rim_strength(p, mat["bending"]) if R is not None and rim_model == "potential" else 0.0
    z_contact = start_contact_height(p)  # the push is measured from it
    model = PlateModel(
        **mat, edge_bending=p.edge.bending, edge_inplane=p.edge.inplane,
        pressure=p.load.pressure,
        force=None if p.push.force is None else fraction * p.push.force,
        deflection=None if eps is None else (
            z_contact + fraction * (eps * R) if R is not None else fraction * eps),
        rim_radius=R, rim_height=0.0, rim_stiffness=k_rim, rim_model=rim_model,
        rim_strength=cp, rim_spacing=p.sheet.spacing, element=p.mesh.element)
    plate = previous.with_push(model) if previous is not None else FvKPlate(lmesh, model)
    return plate, k_rim


def _stage_mesh(p: SceneParams, level: float, mesh):
    from fem.mesh import sheet_mesh

    fs = p.mesh
    if mesh is not None and level == fs.mesh_size:
        return mesh
    R = p.rim.radius if p.rim.enabled else None
    return sheet_mesh(p.sheet.shape, float(p.sheet.size), R, level, rim_size(p, level),
                      core_size(p, level), half=fs.symmetry == "mirror",
                      push_radius=p.push.radius, core_grading=fs.core_grading)


def _best_of_starts(p: SceneParams, new, lmesh, x0s, widths, callback, full: float):
    """Solve from every start; the lowest minimum (a failed one only when none
    converges), the iterations and chord steps of all, and each start's record."""
    from fem.plate import solve_plate

    best, iterations, chords, starts = None, 0, 0, []
    R = p.rim.radius if p.rim.enabled else None
    for hw, x0 in zip(widths, x0s, strict=True):
        if x0 is not None:
            # a projected start carries membrane strain the in-plane field can
            # shed at the cost of one linear solve (exact: quadratic in u)
            x0 = new.relax_membrane(new.hold_push(x0), backend=p.solver.backend)
        trial = solve_plate(lmesh, new.model, x0=x0, maxiter=p.mesh.maxiter, callback=callback,
                            eig_check=R is not None, gtol=None, backend=p.solver.backend,
                            plate=new, max_chord=p.mesh.chord_steps,
                            factor_precision=p.solver.factor_precision)
        iterations += int(trial.nit)
        chords += int(trial.nchord)
        if len(x0s) > 1:
            starts.append(dict(half_width=hw, iterations=int(trial.nit),
                               converged=bool(trial.success),
                               energy=float(trial.energy["total"]) * full))
        if best is None or (trial.success, -trial.energy["total"]) > (
                best.success, -best.energy["total"]):
            best = trial
    return best, iterations, chords, starts


def _stage_starts(p: SceneParams, new, plate, res, same_mesh: bool, fraction: float):
    """The starts of a stage: the previous stage's state (carried over to this
    mesh, :func:`fem.points.transfer`), or on the first the d-cone starts."""
    from fem.points import transfer

    R = p.rim.radius if p.rim.enabled else None
    eps = p.push.deflection
    if plate is not None:
        return [np.array(res.x) if same_mesh else transfer(plate, res.x, new)], [None]
    if R is not None and eps is not None:
        # with the mirror the fold lies on the symmetry line y = 0
        widths = [p.start.half_width, *p.mesh.start_half_widths]
        fold = 0.0 if p.mesh.symmetry == "mirror" else None
        return [developable_start(new, p, fold, hw, epsilon=fraction * eps)
                for hw in widths], widths
    return [None], [None]


def penalty_start_applies(p: SceneParams) -> bool:
    """Whether ``fem.start = "penalty"`` changes the start: on a d-cone scene (a rim,
    ``push.deflection``) whose plate has the potential rim; elsewhere it is the
    developable start."""
    return (p.mesh.start == "penalty" and p.rim.enabled and p.rim.model == "potential"
            and p.push.deflection is not None)


def _penalty_start(p: SceneParams, mat: dict, new, lmesh, level: float, fraction: float,
                   callback, full: float):
    """The potential-rim plate's start from the penalty plate's minimum (``fem.start =
    "penalty"``).

    The penalty plate of the same set-up (``rim.model = "penalty"``) is solved on
    the first stage's mesh ``lmesh`` (of size ``level``) at the same push
    (``fraction`` of it) from its developable starts, as a penalty run's first
    stage is; its state, with w lowered by the stand-off ``rim.distance`` and the
    centre at the potential plate's push, starts the plate ``new`` (also when the
    penalty solve did not converge: its record says so). From the developable start the
    potential-rim plate can fall into several lifted regions where the penalty
    plate keeps one (docs/models.md, "The difference budget").

    Returns
    -------
    x0 : ndarray
        The start of ``new`` (its dofs).
    record : dict
        The penalty stage as a ``continuation`` entry of ``result.json``:
        ``stage`` "penalty start", ``rim_model``, ``mesh_size``, ``dofs``,
        ``iterations``, ``chord_steps``, ``max_chord``, ``factor_precision``,
        ``seconds``, ``converged``, ``energy`` (full sheet), ``lowered_by``.
    """
    from dataclasses import replace

    from fem.assembly import constant_dofs

    t0 = time.perf_counter()
    pp = replace(p, rim=replace(p.rim, model="penalty"))
    pen, _ = _stage_plate(pp, mat, rim_size(p, level), fraction, lmesh, None)
    x0s, widths = _stage_starts(pp, pen, None, None, False, fraction)
    best, iterations, chords, starts = _best_of_starts(pp, pen, lmesh, x0s, widths,
                                                       callback, full)
    x0 = np.array(best.x, dtype=float) - p.rim.distance * constant_dofs(new.basis)
    x0[new.centre_w] = new.model.deflection
    record = dict(stage="penalty start", rim_model="penalty", mesh_size=level,
                  dofs=int(pen.N), iterations=iterations, chord_steps=chords,
                  max_chord=int(best.max_chord), factor_precision=best.factor_precision,
                  seconds=time.perf_counter() - t0, converged=bool(best.success),
                  energy=float(best.energy["total"]) * full, lowered_by=p.rim.distance)
    if starts:
        record["starts"] = starts
    return x0, record


EPS_TOL = 1e-4  # the potential rim: the measured epsilon within this (relative) of the push
DISTANCE_TOL = 0.05  # and the stand-off within this of rim.distance (the lattice's rules)
MAX_RIM_PASSES = 20


def _potential_passes(p: SceneParams, res, callback, full: float):
    """The lattice's outer passes on the final plate with the potential rim.

    Until both hold: the centre is moved so that epsilon measured from the
    force-weighted contact height (:func:`fem.rim.potential_contact_height`,
    the lattice's rule) is ``push.deflection``; with ``rim.strength`` unset,
    C_p <- C_p (d_target / d_min)^9 until the stand-off is within
    DISTANCE_TOL of ``rim.distance``. Each pass re-solves from the last state.

    Returns the last solve and one record per pass.
    """
    from dataclasses import replace

    from fem.plate import solve_plate
    from fem.rim import potential_contact_height, rim_distance_min

    R, eps, target = p.rim.radius, p.push.deflection, p.rim.distance
    plate, passes, nit = res.plate, [], 0
    for k in range(MAX_RIM_PASSES + 1):  # the last pass only measures the last solve
        z_c = potential_contact_height(plate, res.x)
        d_min = rim_distance_min(plate, res.x)
        eps_meas = (res.centre_deflection - z_c) / R
        ok_eps = abs(eps_meas - eps) <= EPS_TOL * eps
        ok_d = p.rim.strength is not None or abs(d_min - target) <= DISTANCE_TOL * target
        passes.append(dict(rim_pass=k, C_p=float(plate.model.rim_strength), epsilon=eps_meas,
                           z_contact=z_c, min_rim_distance=d_min, iterations=nit,
                           energy=float(res.energy["total"]) * full))
        if (ok_eps and ok_d) or not res.success or k == MAX_RIM_PASSES:
            break
        if not ok_d:
            plate = plate.with_rim_strength(plate.model.rim_strength * (target / d_min) ** 9)
        plate = plate.with_push(replace(plate.model, deflection=z_c + eps * R))
        x0 = plate.hold_push(res.x)
        res = solve_plate(plate.mesh, plate.model, x0=x0, maxiter=p.mesh.maxiter,
                          callback=callback, eig_check=True, gtol=None,
                          backend=p.solver.backend, plate=plate,
                          max_chord=p.mesh.chord_steps,
                          factor_precision=p.solver.factor_precision)
        nit = int(res.nit)
    if res.success and not (ok_eps and ok_d):
        res.success = False
        res.message = (f"the potential rim's passes did not settle epsilon / C_p in "
                       f"{MAX_RIM_PASSES} passes")
    elif not res.success:
        res.message = f"{res.message} (potential rim pass {k})"
    return res, passes


def level_quantities(p: SceneParams, level) -> dict:
    """The quantities whose convergence stops the adaptive levels, without measures
    from outside the plate: name -> (value, scale), the error being relative to
    the scale.

    Parameters
    ----------
    p : dcone.params.SceneParams
    level : OptimizeResult
        One level's full-sheet view (:func:`level_view`).

    Returns
    -------
    dict
        ``energy`` and ``push_force`` (the full sheet's), each against its own size.
    """
    e, f = float(level.energy["total"]), float(level.push_force)
    return dict(energy=(e, abs(e)), push_force=(f, abs(f)))


def _push_force(p: SceneParams, res, full: float) -> float:
    """The push's force on the full sheet: the punch's reaction in deflection
    mode, else the force applied."""
    return full * res.reaction if p.push.force is None else float(p.push.force)


def level_view(p: SceneParams, res) -> OptimizeResult:
    """One level's state on the full sheet, for ``quantities``: ``reference``,
    ``positions``, ``triangles``, ``curvature_fields`` (:func:`_surface`),
    ``energy`` {total}, ``push_force`` and ``plate``."""
    _, ref, pts, tri, fields = _surface(p, res)
    full = 2.0 if p.mesh.symmetry == "mirror" else 1.0
    return OptimizeResult(reference=ref, positions=pts, triangles=tri, curvature_fields=fields,
                          energy=dict(total=full * float(res.energy["total"])),
                          push_force=_push_force(p, res, full), plate=res.plate)


def _size_rule(p: SceneParams, first_mesh_size: float):
    """:class:`fem.adapt.SizeRule` of a scene: elements between ``fem.min_size``
    (default a quarter of the first level's core size) and the first level's
    bulk size."""
    from fem.adapt import SizeRule

    floor = p.mesh.min_size or core_size(p, first_mesh_size) / 4
    return SizeRule(min_size=floor, max_size=first_mesh_size)


def _adapted_mesh(p: SceneParams, res, rule):
    """The next level's gmsh mesh from the indicator of the solved ``res``."""
    from fem.adapt import error_indicator, next_sizes, triangle_sizes, vertex_sizes
    from fem.mesh import sheet_mesh

    m = res.plate.mesh
    eta = error_indicator(res.plate, res.x)
    h = next_sizes(triangle_sizes(m.points, m.triangles), eta["eta"], rule)
    sizes = vertex_sizes(m.points, m.triangles, h, rule.grading)
    R = p.rim.radius if p.rim.enabled else None
    if R is not None:
        cap = _rim_cap(p, rule, _rim_length(m, rule.max_size))
        sizes = np.minimum(sizes, cap + rule.grading * np.abs(np.hypot(*m.points.T) - R))
    new = sheet_mesh(p.sheet.shape, float(p.sheet.size), R, rule.max_size,
                     half=p.mesh.symmetry == "mirror", push_radius=p.push.radius,
                     background=(m.points, m.triangles, sizes))
    return new, eta


def _rim_cap(p: SceneParams, rule, rim_now: float) -> float:
    """The largest element on the rim circle at the next adaptive level.

    The first level's rim size (the contact line's measures, lift-off and the
    rim reaction, sample the circle by azimuth), and no more than the rim's
    boundary-layer width sqrt(h R) once the levels have come down to it: the
    sheet bends over the rim in a layer of that width (docs/models.md,
    "Adaptive refinement"), which a recovery estimator cannot see on elements
    much wider than the layer. From the first level's size the cap comes down
    by the rule's largest refinement per level (``rule.shrink``), so that no
    level's Newton solve starts with a rim penalty much stiffer than the last's.
    """
    first = rim_size(p, rule.max_size)
    layer = float(np.sqrt(p.sheet.thickness * p.rim.radius))
    if p.mesh.rim_size is not None or layer >= first:
        return first
    return max(layer, min(first, rim_now * rule.shrink))


def _rim_length(mesh, fallback: float) -> float:
    """The median length of the mesh's rim edges (``fallback`` without a rim)."""
    if not len(mesh.rim_edges):
        return fallback
    e = mesh.points[mesh.rim_edges]
    return float(np.median(np.linalg.norm(e[:, 0] - e[:, 1], axis=1)))


def _adapt(p: SceneParams, mat: dict, res, history: list, callback, full: float,
           quantities=None):
    """Adaptive levels after the first (the ladder's last stage, solved in ``res``).

    Each level: the indicator of the last solve (:func:`fem.adapt.error_indicator`)
    sizes a new gmsh mesh (:func:`fem.adapt.next_sizes`), the state is carried
    over (:func:`fem.points.transfer`) and re-solved; ``quantities(p, view)``
    (default :func:`level_quantities`) is read on every level and the levels
    stop once :func:`fem.adapt.sequence_errors` puts every one within
    ``mesh.tolerance`` of its extrapolated limit, or after ``mesh.max_levels``,
    or at a level whose solve fails (the previous level is then the answer).

    Returns
    -------
    res : OptimizeResult
        The last level's solve.
    record : dict
        ``tolerance``, ``met``, ``max_levels``, ``levels`` [{``level``, ``dofs``,
        ``triangles``, ``min_size``, ``indicator``, ``quantities``, ``seconds``,
        ``iterations``}], ``errors`` (name -> :func:`fem.adapt.level_errors`),
        ``summary`` (a line naming the largest estimated error), ``failed_level``
        (None, or {``level``, ``dofs``, ``message``} of a level whose solve did
        not converge: the levels stop there and the last converged one is the
        result).
    k_rim : float
        The rim penalty on the last mesh.
    """
    from fem.adapt import sequence_errors, triangle_sizes
    from fem.points import PlateField, transfer

    quantities = quantities or level_quantities
    rule = _size_rule(p, p.mesh.mesh_size)
    tol = p.mesh.tolerance

    def record(k, r, seconds, iterations):
        m = r.plate.mesh
        q = {n: [float(v), float(s)] for n, (v, s) in quantities(p, level_view(p, r)).items()}
        return dict(level=k, dofs=int(r.plate.N), triangles=len(m.triangles),
                    min_size=float(triangle_sizes(m.points, m.triangles).min()),
                    quantities=q, seconds=seconds, iterations=iterations)

    first_rim = _rim_length(res.plate.mesh, rule.max_size)
    levels = [record(0, res, history[-1]["seconds"], history[-1]["iterations"])]
    errors, k_rim, met, failed = {}, res.plate.model.rim_stiffness, False, None
    for k in range(1, p.mesh.max_levels + 1):
        t0 = time.perf_counter()
        lmesh, eta = _adapted_mesh(p, res, rule)
        levels[-1]["indicator"] = eta["total"]
        # the solved level's fields alone (not its plate) while the next is built
        source = PlateField.of(res.plate, res.x)
        _release(res)
        # one problem on every level: the first level's rim penalty, not one
        # stiffened with each level's rim elements (fem.rim_stiffness's rule)
        new, k_rim = _stage_plate(p, mat, first_rim, 1.0, lmesh, None)
        x0 = transfer(source, None, new)
        del source
        best, nit, chords, _ = _best_of_starts(p, new, lmesh, [x0], [None], callback, full)
        seconds = time.perf_counter() - t0
        history.append(dict(mesh_size=None, level=k, dofs=int(new.N), iterations=nit,
                            chord_steps=chords, max_chord=int(best.max_chord),
                            factor_precision=best.factor_precision, seconds=seconds,
                            converged=bool(best.success),
                            energy=float(best.energy["total"]) * full))
        if not best.success:
            # the last converged level stands; the failed one is reported
            failed = dict(level=k, dofs=int(new.N), message=str(best.message))
            del new, best
            _restore(res)
            break
        res = best
        levels.append(record(k, res, seconds, nit))
        errors = sequence_errors(levels)
        if all(e["error"] <= tol for e in errors.values()):
            met = True
            break
    summary = _adapt_summary(errors, tol, met, len(levels) - 1)
    if failed is not None:
        summary += (f"; level {failed['level']} ({failed['dofs']} dofs) did not converge "
                    f"({failed['message']}): the result is level {len(levels) - 1}'s")
        k_rim = res.plate.model.rim_stiffness
    return res, dict(tolerance=tol, met=met, max_levels=p.mesh.max_levels, levels=levels,
                     errors=errors, summary=summary, failed_level=failed), k_rim


def _release(res) -> None:
    """Let go of a solved level's plate and Newton factor before the next level
    is built (two Argyris plates and a factor at once set the ladder's peak
    memory), keeping the mesh and model that rebuild it (:func:`_restore`)."""
    res.factorization = None
    res.plate_source = (res.plate.mesh, res.plate.model)
    res.plate = None


def _restore(res) -> None:
    """Rebuild the plate :func:`_release` let go of (the level stands as the result)."""
    from fem.plate import FvKPlate

    res.plate = FvKPlate(*res.plate_source)


def _adapt_summary(errors: dict, tol: float, met: bool, levels: int) -> str:
    """One line: the tolerance met, or which quantity kept it from being met."""
    if not errors:
        return f"fem.tolerance = {tol:g}: no level after the first was solved"
    name, worst = max(errors.items(), key=lambda kv: kv[1]["error"])
    state = "met" if met else "NOT met"
    return (f"fem.tolerance = {tol:g} {state} after {levels} adaptive level(s); "
            f"largest estimated error {100 * worst['error']:.2g} % ({name}, {worst['method']})")


def solve_ladder(p: SceneParams, callback=None, mesh=None, quantities=None):
    """Build the plate of every stage and minimise it, each from the previous.

    With ``mesh.continuation`` the coarser meshes are solved first, each
    started from the previous solution (:func:`fem.points.transfer`); every
    projected start is first relaxed in-plane
    (:meth:`fem.plate.FvKPlate.relax_membrane`). With ``mesh.load_steps`` the
    first level is solved first at those fractions of the push. With ``mesh.start
    = "penalty"`` on a potential-rim d-cone the first stage starts from the penalty
    plate's minimum on its mesh (:func:`_penalty_start`, recorded as the first
    entry of ``levels``). ``mesh``
    replaces the scene's gmsh mesh (tests). With ``mesh.refinement =
    "adaptive"`` the last of these is the first level of :func:`_adapt`, whose
    stopping test reads ``quantities`` (:func:`level_quantities`'s signature).

    Returns
    -------
    res : OptimizeResult
        :func:`fem.plate.solve_plate`'s result of the last stage, with
        ``levels`` (every stage's mesh size, dofs, iterations, chord steps,
        seconds, convergence and full-sheet energy; a penalty start's stage
        first), ``full_sheet`` (2 on a
        mirror half, else 1) and ``adaptivity`` (:func:`_adapt`'s record, None
        on a fixed mesh).
    mat : dict
        The plate's moduli.
    k_rim : float
        The rim penalty on the final mesh.
    """
    full = 2.0 if p.mesh.symmetry == "mirror" else 1.0
    mat = plate_material(p)
    stages = _stages(p, mesh)
    history, res, plate, lmesh, k_rim = [], None, None, None, 0.0
    for i, (level, fraction) in enumerate(stages):
        t0 = time.perf_counter()
        same_mesh = i > 0 and stages[i - 1][0] == level  # a load step keeps its mesh
        if not same_mesh:
            lmesh = _stage_mesh(p, level, mesh)
        new, k_rim = _stage_plate(p, mat, rim_size(p, level), fraction, lmesh,
                                  plate if same_mesh else None)
        if plate is None and penalty_start_applies(p):
            x0, record = _penalty_start(p, mat, new, lmesh, level, fraction, callback, full)
            history.append(record)
            t0 += record["seconds"]  # the stage's own seconds, not its start's
            x0s, widths = [x0], [None]
        else:
            x0s, widths = _stage_starts(p, new, plate, res, same_mesh, fraction)
        best, iterations, chords, starts = _best_of_starts(p, new, lmesh, x0s, widths,
                                                           callback, full)
        plate, res = new, best
        history.append(dict(mesh_size=level, dofs=int(plate.N), iterations=iterations,
                            chord_steps=chords, max_chord=int(res.max_chord),
                            factor_precision=res.factor_precision,
                            seconds=time.perf_counter() - t0, converged=bool(res.success),
                            energy=float(res.energy["total"]) * full))
        if p.mesh.load_steps:
            history[-1]["load_fraction"] = fraction
        if starts:
            history[-1]["starts"] = starts
        if not res.success:
            if fraction < 1.0:
                res.message = (f"{res.message} (load step {fraction!r} of the push, "
                               f"fem.mesh_size = {level!r})")
            elif level != p.mesh.mesh_size:
                res.message = f"{res.message} (continuation level fem.mesh_size = {level!r})"
            break
    adaptivity = None
    if res.success and p.mesh.refinement == "adaptive":
        res, adaptivity, k_rim = _adapt(p, mat, res, history, callback, full, quantities)
    if res.success and p.rim.enabled and p.rim.model == "potential" and \
            p.push.deflection is not None:
        res, passes = _potential_passes(p, res, callback, full)
        history[-1]["rim_passes"] = passes
        history[-1]["iterations"] += sum(q["iterations"] for q in passes)
        history[-1]["converged"] = bool(res.success)
        history[-1]["energy"] = float(res.energy["total"]) * full
    res.levels = history
    res.full_sheet = full
    res.adaptivity = adaptivity
    return res, mat, k_rim


def _penetration(p: SceneParams, res, w) -> float:
    """Largest w above the rim on the rim circle; past PENETRATION_LIMIT x h the
    penalty let the sheet through, which fails the solve (it is no answer)."""
    mesh = res.plate.mesh
    if not p.rim.enabled or not len(mesh.rim_edges):
        return 0.0
    penetration = float(max(np.max(w[np.unique(mesh.rim_edges)]) - res.plate.model.rim_height,
                            0.0))
    if penetration > PENETRATION_LIMIT * p.sheet.thickness and res.success:
        res.success = False
        res.message = (f"the rim penalty let the sheet through the rim (penetration "
                       f"{penetration:.3g} a > {PENETRATION_LIMIT:g} h): raise rim.stiffness")
    return penetration


def element_hessian_K(plate, x) -> np.ndarray:
    """det(grad grad w) of the deflection field per triangle (mean over quadrature points)."""
    from fem.points import component_basis

    bw = component_basis(plate.basis, 1)
    iw = plate.basis.split_indices()[1]
    hess = bw.interpolate(x[iw]).hess  # (2, 2, E, Q)
    return (hess[0, 0] * hess[1, 1] - hess[0, 1] * hess[1, 0]).mean(axis=1)


def _surface(p: SceneParams, res):
    """The deformed P1 surface of the full sheet and the continuum curvature fields."""
    from fem.curvature import slope_map_curvature

    plate, mesh = res.plate, res.plate.mesh
    w = plate.deflection_at_vertices(res.x)
    u = plate.displacement_at_vertices(res.x)
    ref = np.column_stack([mesh.points, np.zeros(len(mesh.points))])
    pts = np.column_stack([mesh.points + u, w])
    tri = mesh.triangles
    curv = slope_map_curvature(plate, res.x)
    abs_K, K_vertex, int_K = curv["int_abs_K"], curv["K_vertex"], curv["int_K"]
    K_morley = element_hessian_K(plate, res.x)
    if p.mesh.symmetry == "mirror":
        from fem.mesh import mirror_surface

        ref, pts, tri, source = mirror_surface(ref, pts, tri)
        abs_K, K_morley = np.concatenate([abs_K, abs_K]), np.concatenate([K_morley, K_morley])
        int_K = np.concatenate([int_K, int_K])
        K_vertex = K_vertex[source]
    return w, ref, pts, tri, dict(slope=curv["slope"], int_abs_K=abs_K, int_K=int_K,
                                  K_vertex=K_vertex, K_element=K_morley)


def _rim_reaction(p: SceneParams, res):
    """The rim's force per radian of material azimuth over the full sheet, or
    None without a rim: (azimuth_deg (B,), force_per_radian (B,))."""
    from fem.rim import rim_reaction_per_azimuth

    if not p.rim.enabled:
        return None
    az, f = rim_reaction_per_azimuth(res.plate, res.x)
    if p.mesh.symmetry == "mirror":  # the half y >= 0 and its image
        az, f = np.concatenate([az, -az]), np.concatenate([f, f])
    return az, f


def solve_dcone(p: SceneParams, callback=None, mesh=None, quantities=None) -> OptimizeResult:
    """Solve the plate d-cone (or any plate scene) of the set-up ``p``.

    Parameters
    ----------
    p : dcone.params.SceneParams
        The set-up (the same object :func:`lattice.dcone.solve_dcone` takes).
    callback : callable, optional
        Progress ``callback(info)`` of every Newton step.
    mesh : fem.mesh.SheetMesh, optional
        Replaces the final level's gmsh mesh (tests).
    quantities : callable, optional
        ``quantities(p, view) -> {name: (value, scale)}`` read on every adaptive
        level (default :func:`level_quantities`).

    Returns
    -------
    OptimizeResult
        The shape both models share: ``positions`` (N, 3) the deformed P1
        surface (x + u, y + v, w) of the full sheet, ``reference`` (N, 3),
        ``triangles`` (M, 3), ``energy`` {stretch, bend, rim, push, total} of the
        full sheet, ``success``, ``message``, ``iterations``, ``nfev``, ``nhev``,
        ``force_norm_inf``, ``gtol``, ``epsilon`` (measured from the rim height;
        None outside a d-cone), ``epsilon_prescribed``, ``mode``,
        ``push_force``, ``z_contact``, ``z_centre``, ``min_rim_distance``,
        ``hessian_lowest_eigenvalues``, ``outer_iterations``, ``history`` (the
        stages), ``factor_precision``, ``wall_seconds``; and the plate's own:
        ``centre_deflection``, ``rim_penetration``, ``rim_stiffness``,
        ``material``, ``plate``, ``x`` (dofs), ``max_chord``, ``full_sheet``,
        ``rim_reaction`` (the rim's force per radian at each material azimuth,
        degrees; None without a rim), ``curvature_fields`` (``slope``,
        per-triangle ``int_K``, ``int_abs_K`` and ``K_element``, per-vertex
        ``K_vertex``), ``adaptivity`` (:func:`_adapt`'s record, or None).
    """
    from dcone.geometry import rim_gap

    t0 = time.perf_counter()
    res, mat, k_rim = solve_ladder(p, callback, mesh, quantities)
    w, ref, pts, tri, fields = _surface(p, res)
    penetration = _penetration(p, res, w)
    R = p.rim.radius if p.rim.enabled else None
    eps = p.push.deflection
    half = res.full_sheet
    e = res.energy
    potential = R is not None and p.rim.model == "potential"
    if potential:
        from fem.rim import potential_contact_height, rim_distance_min

        z_contact = potential_contact_height(res.plate, res.x)
        d_min = rim_distance_min(res.plate, res.x)
    else:
        z_contact = float(res.plate.model.rim_height) if R is not None else 0.0
        d_min = float(rim_gap(pts, R).min()) if R is not None else None
    if eps is not None:
        mode = "deflection"
    elif p.push.force is not None:
        mode = "force"
    else:
        mode = "none"
    return OptimizeResult(
        positions=pts, reference=ref, triangles=tri,
        energy={k: half * v for k, v in dict(
            stretch=e["stretch"], bend=e["bend"], rim=e["rim"], push=e["push"] + e["pressure"],
            total=e["total"]).items()},
        success=bool(res.success), message=str(res.message),
        iterations=int(sum(lv["iterations"] for lv in res.levels)),
        nfev=int(res.nfev), nhev=int(res.nhev),
        force_norm_inf=float(res.gradient_norm), gtol=float(res.gtol),
        epsilon=(float((res.centre_deflection - z_contact) / R)
                 if R is not None and eps is not None else None),
        epsilon_prescribed=eps, mode=mode,
        push_force=_push_force(p, res, half),
        z_contact=z_contact, z_centre=float(res.centre_deflection),
        min_rim_distance=d_min,
        hessian_lowest_eigenvalues=res.lowest_eigenvalues,
        outer_iterations=len(res.levels), history=res.levels,
        factor_precision=res.factor_precision,
        wall_seconds=time.perf_counter() - t0,
        centre_deflection=res.centre_deflection, rim_penetration=penetration,
        rim_stiffness=k_rim, material=mat, plate=res.plate, x=res.x,
        max_chord=int(res.max_chord), full_sheet=half, curvature_fields=fields,
        rim_reaction=_rim_reaction(p, res), adaptivity=res.adaptivity,
    )
