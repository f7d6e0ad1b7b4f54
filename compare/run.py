"""Map a scene onto a model, run it, and collect the result contract."""

from __future__ import annotations

import numpy as np

from compare.config import Scene
from compare.measures import dcone_measures
from compare.shape import cone_slope


def run_lattice(scene: Scene, callback=None):
    """Solve the scene on the spring lattice.

    Returns
    -------
    result : dict
        The ``result.json`` contract (without provenance and wall time).
    surface : dict
        ``points`` (N, 3) deformed, ``triangles`` (M, 3), ``reference`` (N, 3).
    """
    import lattice
    from lattice.dcone import continuum_moduli, solve_dcone

    lat = lattice.hexagon(scene.sheet.size, scene.sheet.spacing)
    cp = None if scene.rim.strength == "auto" else float(scene.rim.strength)
    sol = solve_dcone(
        lat,
        R=scene.rim.radius,
        h=scene.sheet.thickness,
        epsilon=scene.push.deflection,
        force=scene.push.force,
        k=scene.material.spring,
        a=scene.sheet.spacing,
        C_p=cp,
        rim_distance=scene.rim.distance,
        xi=scene.push.xi,
        method=scene.solver.method,
        gtol=scene.solver.gtol,
        maxiter=scene.solver.maxiter,
        max_step=scene.solver.max_step,
        seed=scene.seed,
        start=scene.start.shape,
        fold_angle=scene.start.fold_angle,
        half_width=scene.start.half_width,
        amplitude=scene.start.amplitude,
        width=scene.start.width,
        noise=scene.start.noise,
        backend=scene.solver.backend,
        callback=callback,
    )
    x = sol.positions
    R = scene.rim.radius
    meas = dcone_measures(lat.points, x, lat.triangles, R, sol.epsilon)
    slope = cone_slope(lat.points, x, R, meas["buckled_axis_deg"])
    moduli = continuum_moduli(sol.k, sol.J, sol.a)
    result = dict(
        model="lattice",
        converged=bool(sol.success),
        message=sol.message,
        iterations=int(sol.iterations),
        function_evaluations=int(sol.nfev),
        hessian_evaluations=int(sol.nhev),
        outer_iterations=int(sol.outer_iterations),
        wall_seconds=float(sol.wall_seconds),
        force_norm_inf=float(sol.force_norm_inf),
        energy=sol.energy,
        epsilon=float(sol.epsilon),
        epsilon_prescribed=sol.epsilon_prescribed,
        push_mode=sol.mode,
        push_force=float(sol.push_force),
        min_rim_distance=float(sol.min_rim_distance),
        z_contact=float(sol.z_contact),
        z_centre=float(sol.z_centre),
        cone_slope=slope,
        profile_slope_OP=meas["profile_slope_OP"],
        lifted_regions=meas["lifted_regions"],
        aperture_deg=meas["aperture_deg"],
        buckled_axis_deg=meas["buckled_axis_deg"],
        takeoff_deg=meas["takeoff_deg"],
        curvature=meas["curvature"],
        hessian_lowest_eigenvalues=sol.hessian_lowest_eigenvalues,
        parameters=dict(
            k=sol.k, J=sol.J, h=sol.h, C_p=sol.C_p, xi=sol.xi, R=R, R_p=lat.side, a=sol.a,
            method=sol.method, seed=scene.seed, gtol=scene.solver.gtol,
            backend=sol.backend, F=scene.push.force, epsilon=scene.push.deflection,
            young_2d=moduli["young_2d"], poisson=moduli["poisson"],
            bending_modulus=moduli["bending"], gaussian_modulus=moduli["gaussian"],
        ),
        history=sol.history,
        counts=dict(vertices=lat.n_vertices, triangles=len(lat.triangles),
                    edges=len(lat.edges), boundary=int(lat.boundary.sum())),
    )
    surface = dict(points=x, triangles=lat.triangles, reference=lat.points,
                   point_data=dict(deficit=meas["fields"]["deficit"], K=meas["fields"]["K"]),
                   fields=meas["fields"])
    return result, surface


def run_scene(scene: Scene, callback=None):
    """Dispatch on ``scene.model``."""
    if scene.model == "lattice":
        return run_lattice(scene, callback)
    raise ValueError(f"model = {scene.model!r} is not available")


def json_ready(obj):
    """Numpy scalars and arrays to plain Python for ``json.dump``."""
    if isinstance(obj, dict):
        return {k: json_ready(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_ready(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, float) and not np.isfinite(obj):
        return None
    return obj
