r"""Model-agnostic measures of a d-cone's fold: the generator-slope profile and
what follows from it.

A developable cone is ``X(r, phi) = r u(phi)``: the material ray at azimuth phi
maps to a straight generator of unit direction u. Its shape is the profile
``psi(theta)`` of the generators' slope below the horizontal, theta the
azimuth of the generator (of its horizontal projection) measured from the
fold axis, the middle of the buckled region. In the small-slope ideal d-cone
(E. Cerda & L. Mahadevan, Phys. Rev. Lett. 80, 2358 (1998)) the sheet
touches the rim on the contact arc, ``psi = epsilon`` for
``|theta| >= theta1`` (theta1 = 69.5 deg), and the fold rises smoothly (C^2)
to ``psi(0) = 3.825 epsilon``; the bending energy is
``(kappa / 2) ln(R_p / R_c) epsilon^2 I`` with the cone bending integral
:math:`I = \int(\psi+\psi'')^2\,d\theta/\epsilon^2` (133.23 on the ideal).

Sign convention. Both models push the centre along +z with the rim in the
plane z = 0, so z falls outwards and ``psi = -dz/d(horizontal distance)``
along a generator is positive. The fold is steeper than the cone of slope
epsilon (``psi > epsilon``): it falls below that cone, away from the apex,
i.e. below the rim's plane at r = R, and so leaves the rim; it "lifts" only
in the frame of a sheet pushed down through a ring. This is the ideal
package's convention (``ideal.small_slope``: unit generator
``(cos a cos theta, cos a sin theta, -sin a)``, ``tan a = psi``, theta the
generator's own azimuth). A push along -z needs ``deformed * (1, 1, -1)``.

Everything here is a pure function of numpy arrays: reference (material)
positions (N, 3) with z = 0 (or (N, 2)), deformed positions (N, 3), and
optionally the triangles (M, 3). Angles are in degrees, slopes, I and the
strains are dimensionless, and the radii enter only as fractions of the rim
radius R, so no measure depends on the lattice spacing or on the element
size.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import minimize_scalar
from scipy.spatial import ConvexHull, Delaunay, cKDTree

#: default material radii of the profiles, as fractions of R (the fourth,
#: midway from R to the sheet's inscribed edge, is added by :func:`fold_radii`)
RADII_OVER_R = (0.5, 0.8, 1.0)
#: half-length of the stretch of material ray that the slope is fitted on, / r
DELTA_OVER_R = 0.05
#: ... but at least this many local mesh edges (the gradient of a linear
#: interpolant is O(h) wrong: the stretch must span several triangles)
EDGE_SPAN = 3.0
#: sample points along that stretch, and rays per azimuth bin
RAY_SAMPLES = 9
RAYS_PER_BIN = 3
#: the contact value is the median profile at |theta| >= this (deg from the axis)
CONTACT_FROM_DEG = 120.0
#: part of the fold's rise (0: contact, 1: peak) that the take-off fit uses
RISE_WINDOW = (0.1, 0.9)
#: a fold rises at least this far above the contact value (units of epsilon)
MIN_RISE = 0.05
#: spectral cut-off: a band's power must exceed this x the noise floor
SNR = 3.0
#: the cut-off is never below this wavenumber (the fold's n ~ 3.8 needs k ~ 10)
K_MIN = 8
#: and never above this one (see :func:`spectral_cutoff`)
K_CAP = 20
SLOPES = ("tangent", "sine")


def fold_radii(reference: np.ndarray, R: float) -> tuple[float, ...]:
    """The default profile radii: 0.5 R, 0.8 R, R and midway from R to the edge.

    The edge radius is that of the largest disk about the origin inside the
    convex hull of the sheet (R_p sqrt(3) / 2 for a hexagon of side R_p); the
    fourth radius is dropped when the rim is not inside it.

    Parameters
    ----------
    reference : (N, 2) or (N, 3) array
    R : float
        Rim radius.

    Returns
    -------
    tuple of float
        Material radii, in the units of ``reference``.
    """
    xy = np.asarray(reference, dtype=float)[:, :2]
    hull = ConvexHull(xy)
    # facets n . x + c <= 0 with unit n: the distance of the origin is -c
    inscribed = float(np.min(-hull.equations[:, 2]))
    radii = [f * R for f in RADII_OVER_R]
    if inscribed > R:
        radii.append(0.5 * (R + inscribed))
    return tuple(float(r) for r in radii)


def measurable_radii(reference: np.ndarray, triangles: np.ndarray, R: float,
                     delta: float = DELTA_OVER_R) -> tuple[float, ...]:
    """:func:`fold_radii` less those whose fitted stretch of ray (:func:`_half_spans`:
    a few local edge lengths on a coarse mesh) would leave the sheet."""
    xy = np.asarray(reference, dtype=float)[:, :2]
    tri = np.asarray(triangles)
    inscribed = float(np.min(-ConvexHull(xy).equations[:, 2]))
    radii = np.array(fold_radii(xy, R))
    spans = _half_spans(xy, tri, radii, delta)
    return tuple(float(r) for r, h in zip(radii, spans, strict=True) if r + h < inscribed)


def bin_centres(bin_deg: float = 1.0) -> np.ndarray:
    """Centres of the azimuth bins, ``k bin_deg`` in (-180, 180], ascending [deg].

    ``360 / bin_deg`` must be an integer; bin k covers ``theta_k +- bin_deg / 2``,
    so the fold axis is a bin centre.
    """
    n = 360.0 / bin_deg
    if not bin_deg > 0 or abs(n - round(n)) > 1e-9:
        raise ValueError(f"bin_deg must divide 360, got {bin_deg!r}")
    n = int(round(n))
    return (np.arange(n) - (n - 1) // 2) * float(bin_deg)


def _locate(xy: np.ndarray, tri: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Containing triangle's vertices (Q, 3) and barycentric weights (Q, 3) of each point.

    The candidates are the triangles with the 8, then 32, nearest centroids;
    the one whose smallest barycentric coordinate is largest wins. A point off
    the sheet raises.
    """
    tree = cKDTree(xy[tri].mean(axis=1))
    best_t = np.zeros(len(q), dtype=np.int64)
    best_w = np.zeros((len(q), 3))
    todo = np.arange(len(q))
    for k in (8, 32):
        k = min(k, len(tri))
        _, cand = tree.query(q[todo], k=k)
        cand = cand.reshape(len(todo), k)
        a, b, c = (xy[tri[cand, j]] for j in range(3))
        v0, v1, v2 = b - a, c - a, q[todo, None, :] - a
        det = v0[..., 0] * v1[..., 1] - v0[..., 1] * v1[..., 0]
        l1 = (v2[..., 0] * v1[..., 1] - v2[..., 1] * v1[..., 0]) / det
        l2 = (v0[..., 0] * v2[..., 1] - v0[..., 1] * v2[..., 0]) / det
        w = np.stack([1.0 - l1 - l2, l1, l2], axis=-1)
        pick = np.argmax(w.min(axis=-1), axis=1)
        rows = np.arange(len(todo))
        best_t[todo], best_w[todo] = cand[rows, pick], w[rows, pick]
        todo = todo[best_w[todo].min(axis=1) < -1e-9]
        if not len(todo):
            return tri[best_t], best_w
    raise ValueError("profile points off the sheet: lower the radii or delta")


def _half_spans(xy: np.ndarray, tri: np.ndarray, radii: np.ndarray, delta: float) -> np.ndarray:
    """Half-length of the fitted stretch of ray at each radius: ``max(delta r, EDGE_SPAN h)``,
    h the mean edge length of the triangles whose centroid lies within 10 % of r."""
    p = xy[tri]
    edges = np.linalg.norm(p - np.roll(p, 1, axis=1), axis=2).mean(axis=1)
    rc = np.hypot(*p.mean(axis=1).T)
    out = []
    for r in radii:
        near = np.abs(rc - r) <= 0.1 * r
        h = edges[near].mean() if near.any() else edges.mean()
        out.append(max(delta * r, EDGE_SPAN * h))
    return np.array(out)


class NotACone(ValueError):
    """The surface is no cone about the push: its generators' azimuth does not
    increase with the material one."""


def _to_deformed_azimuth(theta: np.ndarray, T: np.ndarray, axis_deg: float) -> np.ndarray:
    """Tangents of densely sampled rays (in material order) interpolated, per
    component and periodically, to the bins ``theta`` of the generators' own
    azimuth ``atan2(T_y, T_x)``."""
    gen = np.degrees(np.unwrap(np.arctan2(T[:, 1], T[:, 0]))) - axis_deg
    if not np.all(np.diff(gen) > 0):
        raise NotACone("the generators' azimuth does not increase with the material one")
    return np.column_stack([np.interp(theta, gen, T[:, j], period=360.0) for j in range(3)])


def generator_tangents(reference, deformed, axis_deg, radii, bin_deg=1.0, triangles=None,
                       delta=DELTA_OVER_R, azimuth="deformed") -> dict:
    r"""Tangent ``dX/dr`` of the deformed surface along material rays, per azimuth bin.

    Material rays at azimuths ``theta_k + (j - 1) bin_deg / 3`` from the axis
    (theta_k the bin centres, j = 0, 1, 2: ``RAYS_PER_BIN`` per bin) are
    sampled at ``RAY_SAMPLES`` material radii evenly spaced on ``[r - l, r + l]``,
    ``l = max(delta r, EDGE_SPAN h)`` with h the mean edge length of the
    triangles near r (the gradient of a linear interpolant is O(h) wrong, so
    the fit spans several triangles); the deformed position of each sample is the
    linear (barycentric) interpolation of the vertices' deformed positions on
    the material triangle containing it. A least-squares line
    :math:`X(s) = X_0 + s\,T` through the samples of a ray (s the material
    radius) gives its tangent T (exact on a cone, whose generators are
    straight). ``azimuth="deformed"`` interpolates the rays' tangents (linearly,
    per component) to the bin centres of the generators' own azimuth
    ``atan2(T_y, T_x)`` from the axis, the ideal's theta; ``"material"`` averages
    the three rays of each material bin. The two differ by the azimuthal
    stretch of the fold, O(slope^2), which is not small at epsilon = 0.095:
    on the ideal the take-off's material azimuth is 69.9 deg for
    theta1 = 69.5 deg, and the material-azimuth profile, distorted by the
    stretch, reads an aperture of 141.7 deg and I = 130.6 instead of 138.7
    and 133.2.

    Parameters
    ----------
    reference : (N, 2) or (N, 3) array
        Material positions.
    deformed : (N, 3) array
        Deformed positions.
    axis_deg : float
        Fold axis azimuth [deg].
    radii : sequence of float
        Material radii, in the units of ``reference``.
    bin_deg : float
        Bin width [deg], dividing 360.
    triangles : (M, 3) int array, optional
        The mesh (default: a Delaunay triangulation of the material points,
        right for a convex sheet).
    delta : float
        Half-length of the fitted stretch over r (default 0.05; at least
        ``EDGE_SPAN`` = 3 local edges).
    azimuth : {"deformed", "material"}

    Returns
    -------
    dict
        ``{r: (theta_deg, T)}``: bin centres (B,) [deg from the axis,
        ascending, in (-180, 180]] and tangents (B, 3), deformed length per
        material length.
    """
    if azimuth not in ("deformed", "material"):
        raise ValueError(f"azimuth must be 'deformed' or 'material', got {azimuth!r}")
    xy = np.asarray(reference, dtype=float)[:, :2]
    x = np.asarray(deformed, dtype=float)
    tri = Delaunay(xy).simplices if triangles is None else np.asarray(triangles)
    theta = bin_centres(bin_deg)
    m = RAYS_PER_BIN * len(theta)
    ray = np.radians(theta[0] + axis_deg + (np.arange(m) - (RAYS_PER_BIN - 1) / 2)
                     * bin_deg / RAYS_PER_BIN)
    s = np.linspace(-1.0, 1.0, RAY_SAMPLES)
    span = _half_spans(xy, tri, np.asarray(radii, dtype=float), float(delta))
    rr = np.asarray(radii, dtype=float)[:, None] + span[:, None] * s  # (nr, S)
    q = np.stack([rr[:, None, :] * np.cos(ray)[None, :, None],
                  rr[:, None, :] * np.sin(ray)[None, :, None]], axis=-1)
    idx, w = _locate(xy, tri, q.reshape(-1, 2))
    X = np.einsum("qj,qjk->qk", w, x[idx]).reshape(len(rr), m, RAY_SAMPLES, 3)
    ds = (rr - rr.mean(axis=1, keepdims=True))[:, None, :, None]
    T = ((X - X.mean(axis=2, keepdims=True)) * ds).sum(axis=2) / (ds * ds).sum(axis=2)
    out = {}
    for r, Tr in zip(radii, T, strict=True):
        if azimuth == "material":
            Tb = Tr.reshape(len(theta), RAYS_PER_BIN, 3).mean(axis=1)
        else:
            Tb = _to_deformed_azimuth(theta, Tr, float(axis_deg))
        out[float(r)] = (theta, Tb)
    return out


def slope_of(T: np.ndarray, slope: str = "tangent") -> np.ndarray:
    """Generator slope below the horizontal from tangents (B, 3).

    ``"tangent"``: ``psi = -T_z / sqrt(T_x^2 + T_y^2)`` (tan of the angle below
    horizontal, the ideal package's psi); ``"sine"``: ``psi = -T_z / |T|``.
    """
    T = np.asarray(T, dtype=float)
    if slope == "tangent":
        return -T[:, 2] / np.hypot(T[:, 0], T[:, 1])
    if slope == "sine":
        return -T[:, 2] / np.linalg.norm(T, axis=1)
    raise ValueError(f"slope must be one of {SLOPES}, got {slope!r}")


def generator_slopes(reference, deformed, R, axis_deg, radii=None, bin_deg=1.0, *,
                     triangles=None, delta=DELTA_OVER_R, slope="tangent",
                     azimuth="deformed") -> dict:
    r"""The generator slope profile psi(theta) at material radii r.

    ``psi = -T_z / |T_h|`` with T the tangent ``dX/dr`` of the deformed surface
    along material rays (:func:`generator_tangents`: a least-squares line
    through 9 linearly interpolated points on ``r +- l``,
    ``l = max(delta r, 3 h)``, h the local edge length; three rays per bin,
    taken to the bins of the generators' own azimuth) and ``T_h`` its
    horizontal part: the tangent of the generator's angle below the
    horizontal, positive where z falls outwards.
    ``slope="sine"`` gives ``-T_z / |T|`` instead (the height drop per deformed
    length); the two differ by ``sqrt(1 + psi^2)``, 0.45 % on the contact arc
    and 6 % at the fold's peak at epsilon = 0.095.

    Parameters
    ----------
    reference : (N, 2) or (N, 3) array
        Material positions (z = 0).
    deformed : (N, 3) array
    R : float
        Rim radius (for the default radii).
    axis_deg : float
        Fold axis azimuth [deg]; theta is measured from it.
    radii : sequence of float, optional
        Material radii (default :func:`fold_radii`: 0.5 R, 0.8 R, R and midway
        from R to the sheet's inscribed edge).
    bin_deg : float
        Azimuth bin [deg], dividing 360.
    triangles : (M, 3) int array, optional
        The mesh (default: Delaunay of the material points).
    delta : float
        Half-length of the fitted stretch of ray over r (at least 3 edges).
    slope : {"tangent", "sine"}
    azimuth : {"deformed", "material"}
        theta: the generator's own azimuth (the ideal's) or the material one.

    Returns
    -------
    dict
        ``{r: (theta_deg, psi)}``, both (360 / bin_deg,): bin centres
        ``k bin_deg`` in (-180, 180] ascending, and the dimensionless slope.
    """
    if radii is None:
        radii = fold_radii(reference, R)
    tangents = generator_tangents(reference, deformed, axis_deg, radii, bin_deg, triangles, delta,
                                  azimuth)
    return {r: (th, slope_of(T, slope)) for r, (th, T) in tangents.items()}


def _periodic_step(theta_deg: np.ndarray, n: int) -> float:
    """The grid step [rad] of a uniform periodic sampling of the full circle."""
    th = np.asarray(theta_deg, dtype=float)
    if th.ndim != 1 or len(th) != n or n < 80:
        raise ValueError("need a 1-D azimuth grid of >= 80 points (bins <= 4.5 deg) "
                         "matching the data")
    d = np.diff(th)
    step = 360.0 / n
    if np.abs(d - step).max() > 1e-6 * step:
        raise ValueError("theta_deg must be ascending, uniform and cover 360 deg once")
    return np.radians(step)


def spectral_cutoff(coefficients: np.ndarray, k_max: int | None = None) -> tuple[int, float]:
    r"""Low-pass cut-off and noise floor of a periodic profile's spectrum.

    ``coefficients`` are ``c_k = rfft(f) / N`` (k = 0 ... N / 2). The noise
    floor :math:`\sigma_c^2` is the smallest mean power of the 10-mode bands
    of the upper half of the spectrum (N / 4 <= k < N / 2), where a d-cone
    profile, C^2 with jumps of psi''', has ``|c_k| ~ k^-4`` and only noise is
    left: the smallest band, because interpolation on a mesh leaves coloured
    noise (aliased bands near k ~ 120 on the lattice at 0.5 R), not white; for
    white noise it reads ~0.6 x the mean. The cut-off K is one below the first
    k >= ``K_MIN`` at which the power averaged over the five modes
    ``k - 2 ... k + 2`` falls below ``SNR`` x the floor, and at most
    ``K_CAP`` = 20: beyond it the ideal profile holds only 0.04 of its
    I = 133.23, while mesh interpolation leaves errors whose ``k^4``-weighted
    power grows (1e-9 per mode at k = 20-40 on the lattice at 0.5 R).

    Returns
    -------
    k_max : int
    noise : float
        :math:`\sigma_c^2`, in the units of ``|c_k|^2``.
    """
    c = np.asarray(coefficients)
    n = 2 * (len(c) - 1)
    power = np.abs(c) ** 2
    upper = power[n // 4:n // 2]
    noise = float(upper[:len(upper) // 10 * 10].reshape(-1, 10).mean(axis=1).min())
    if k_max is not None:
        return int(k_max), noise
    band = np.convolve(power, np.ones(5) / 5.0, mode="same")
    top = min(K_CAP, n // 4)
    low = np.flatnonzero(band[K_MIN:top + 1] < SNR * noise)
    return (top if not len(low) else max(K_MIN, K_MIN + int(low[0]) - 1)), noise


def cone_bending_integral(theta_deg, psi, epsilon, k_max: int | None = None) -> float:
    r"""The cone bending integral :math:`I = \int_{-\pi}^{\pi}(\psi+\psi'')^2\,d\theta/\epsilon^2`.

    Spectral: with :math:`c_k` the Fourier coefficients of ``psi / epsilon`` on
    the uniform periodic grid, :math:`\psi+\psi'' \to (1-k^2)c_k` and by Parseval

    .. math:: I = 2\pi\sum_{|k|\le K}(1-k^2)^2\,(|c_k|^2-\sigma_c^2),

    the low-pass cut-off K and the noise floor per mode :math:`\sigma_c^2`
    from :func:`spectral_cutoff` (the subtraction removes white noise's mean
    contribution to the retained modes). Finite differences
    would multiply bin-to-bin noise by ~ 4 / h^2 (1.3e4 at 1 deg); the
    low-pass keeps the modes above the noise. On the ideal profile
    (``psi'''`` jumps by the point force P = 38.7 at +-theta1, so
    :math:`|c_k| \approx P/(\pi k^4)`) the neglected tail is
    :math:`\approx 2P^2/(3\pi K^3)`: 0.04 at the cap K = 20 (I = 133.19),
    0.3 at K = 10.

    Parameters
    ----------
    theta_deg : (B,) array
        Uniform ascending grid over the full circle [deg] (:func:`bin_centres`).
    psi : (B,) array
        Generator slope (dimensionless).
    epsilon : float
        The slope's scale (the measured rim slope).
    k_max : int, optional
        Cut-off wavenumber (default: automatic).

    Returns
    -------
    float
        I, dimensionless (units of epsilon^2; the bending energy is
        ``(I / 2) kappa epsilon^2 ln(R_p / R_c)``).
    """
    f = np.asarray(psi, dtype=float) / float(epsilon)
    _periodic_step(theta_deg, len(f))
    c = np.fft.rfft(f) / len(f)
    K, noise = spectral_cutoff(c, k_max)
    k = np.arange(K + 1)
    weight = np.where(k == 0, 1.0, 2.0) * (1.0 - k * k) ** 2
    return float(2 * np.pi * np.sum(weight * (np.abs(c[:K + 1]) ** 2 - noise)))


def _lowpass(values: np.ndarray, K: int, derivative: int = 0) -> np.ndarray:
    """Periodic low-pass (modes |k| <= K) of the columns, or its theta derivative."""
    n = len(values)
    c = np.fft.rfft(values, axis=0)
    k = np.arange(c.shape[0])
    c[k > K] = 0.0
    c *= ((1j * k) ** derivative).reshape(-1, *([1] * (c.ndim - 1)))
    return np.fft.irfft(c, n=n, axis=0)


def isometry_defect(theta_deg, directions, k_max: int | None = None) -> float:
    r"""Length of the curve of generator directions on the unit sphere, / 2 pi - 1.

    For a cone ``X = r u(phi)`` the material circle of radius r maps to a curve
    of length ``r L``, ``L = \oint|du/d\phi|\,d\phi``, so ``L / 2 pi - 1`` is
    the relative hoop strain of the generators' directions, and by
    Gauss-Bonnet ``2 pi - L`` is the Gaussian curvature at the apex: 0 for a
    cone isometric to the flat sheet (developable), whatever the
    parametrisation. On a surface that is not a cone (generators bent near
    the core or the rim) it is not an isometry measure: on the lattice's
    paper-scene d-cone it reads +5e-4 to +1.4e-3 where the circles' own
    stretch, :func:`hoop_strain`, is -2e-5 to -1.3e-4. ``u = T / |T|`` from
    :func:`generator_tangents` at one radius; the length is

    .. math:: L = \oint \frac{\sqrt{|v|^2|v'|^2-(v\cdot v')^2}}{|v|^2}\,d\phi
              - 2\pi\sum_{k=1}^{K}k^2\sigma_z^2,

    ``v`` the low-pass (|k| <= K) of u, the speed of ``v / |v|`` integrated by
    the periodic trapezoid rule (spectrally accurate), K from
    :func:`spectral_cutoff` of ``u_z`` and :math:`\sigma_z^2` its noise floor:
    the subtraction removes the length that white noise across the curve
    (along z, to O(slope)) adds. A polygon through the 1-deg samples would
    read noise as length: ``sigma^2 / h^2`` (1e-2 for sigma = 2e-3 rad).

    Parameters
    ----------
    theta_deg : (B,) array
        Uniform ascending azimuths over the full circle [deg] (any
        parametrisation of the closed curve: the generators' or the material).
    directions : (B, 3) array
        Generator directions (normalised here).
    k_max : int, optional

    Returns
    -------
    float
        ``L / (2 pi) - 1``, dimensionless.
    """
    u = np.asarray(directions, dtype=float)
    u = u / np.linalg.norm(u, axis=1, keepdims=True)
    h = _periodic_step(theta_deg, len(u))
    K, noise = spectral_cutoff(np.fft.rfft(u[:, 2]) / len(u), k_max)
    v, dv = _lowpass(u, K), _lowpass(u, K, 1)
    vv = np.einsum("ij,ij->i", v, v)
    speed = np.sqrt(np.maximum(vv * np.einsum("ij,ij->i", dv, dv)
                               - np.einsum("ij,ij->i", v, dv) ** 2, 0.0)) / vv
    k = np.arange(1, K + 1)
    length = speed.sum() * h - 2 * np.pi * np.sum(k * k) * noise
    return float(length / (2 * np.pi) - 1.0)


def hoop_strain(reference, deformed, radii, triangles=None, points: int = 1080) -> dict:
    r"""Relative stretch of material circles: deformed length / (2 pi r) - 1.

    Each circle of material radius r is sampled at ``points`` equally spaced
    azimuths, mapped by linear interpolation on the material triangles, and
    the deformed polygon's length divided by the material polygon's (so that
    the chord error of the sampling cancels to O(h^2 k^2), h = 2 pi / points,
    k the deformed circle's curvature relative to the material one's). The
    exact isometry measure for any surface; on a cone ``X = r u`` it equals
    :func:`isometry_defect`.

    Parameters
    ----------
    reference : (N, 2) or (N, 3) array
    deformed : (N, 3) array
    radii : sequence of float
        Material radii.
    triangles : (M, 3) int array, optional
        Default: Delaunay of the material points.
    points : int

    Returns
    -------
    dict
        ``{r: strain}``, dimensionless.
    """
    xy = np.asarray(reference, dtype=float)[:, :2]
    x = np.asarray(deformed, dtype=float)
    tri = Delaunay(xy).simplices if triangles is None else np.asarray(triangles)
    phi = 2 * np.pi * np.arange(points) / points
    out = {}
    for r in radii:
        q = float(r) * np.column_stack([np.cos(phi), np.sin(phi)])
        idx, w = _locate(xy, tri, q)
        X = np.einsum("qj,qjk->qk", w, x[idx])
        deformed_length = np.linalg.norm(np.roll(X, -1, axis=0) - X, axis=1).sum()
        out[float(r)] = float(deformed_length / (points * 2 * r * np.sin(np.pi / points)) - 1.0)
    return out


def _hinge_fit(t: np.ndarray, y: np.ndarray, t_from: float) -> float:
    r"""Take-off theta1 > t_from [rad] of ``y = c3 (theta1 - t)^3 + c4 (theta1 - t)^4``.

    Variable projection: for each theta1 the c's are linear least squares; the
    residual is scanned on 0.25-deg steps up to 60 deg past ``t_from`` and the
    best step refined (bounded Brent).
    """
    def residual(t1):
        x = np.clip(t1 - t, 0.0, None)
        A = np.column_stack([x**3, x**4])
        coef, *_ = np.linalg.lstsq(A, y, rcond=None)
        return float(np.sum((A @ coef - y) ** 2))

    grid = t_from + np.radians(np.arange(0.0, 60.0, 0.25))
    best = int(np.argmin([residual(g) for g in grid]))
    lo, hi = grid[max(best - 1, 0)], grid[min(best + 1, len(grid) - 1)]
    if hi <= lo:
        return float(grid[best])
    return float(minimize_scalar(residual, bounds=(lo, hi), method="bounded",
                                 options=dict(xatol=1e-7)).x)


def _side_takeoff(t_deg, f, smooth, contact, peak, rise) -> float:
    """Take-off [deg from the axis] on one side: ``t_deg`` ascending from the peak."""
    u = (smooth - contact) / (peak - contact)
    below_hi = np.flatnonzero(u <= rise[1])
    if not len(below_hi):
        return float("nan")
    i_hi = int(below_hi[0])
    below_lo = np.flatnonzero(u[i_hi:] < rise[0])
    if not len(below_lo):
        return float("nan")
    i_lo = i_hi + int(below_lo[0])
    if i_lo - i_hi < 4:
        return float("nan")
    t = np.radians(t_deg[i_hi:i_lo])
    return float(np.degrees(_hinge_fit(t, f[i_hi:i_lo] - contact, t[-1])))


def aperture_profile_deg(theta_deg, psi, epsilon, contact: float | str = 1.0,
                         rise: tuple[float, float] = RISE_WINDOW, max_deg: float = 150.0,
                         peak_within_deg: float = 45.0) -> dict:
    r"""Aperture of the fold: where its slope profile meets the contact value.

    On each side of the fold axis the profile ``f = psi / epsilon`` falls from
    its peak ``f_p`` (the largest value of its low-pass within
    ``peak_within_deg`` of the axis) to the contact value ``f_c``; the ideal
    fold meets it C^2, ``f - f_c ~ (P / 6)(theta1 - |theta|)^3``, so that any
    threshold on f reads a take-off well inside theta1 (1 % of the rise: 9 deg
    inside). Instead the part of the fall between ``rise`` = (0.1, 0.9) of
    ``f_p - f_c`` (located on the low-pass, :func:`spectral_cutoff`; fitted on
    the raw profile) is fitted with

    .. math:: f - f_c = c_3(\theta_1-|\theta|)^3 + c_4(\theta_1-|\theta|)^4,

    theta1 free (variable projection), and extrapolated to its zero. On the
    small-slope ideal profile at 1-deg bins this reads 2 theta1 = 138.72 deg
    for 138.99 (the quartic's truncation: -0.28 deg); white noise of
    0.01 epsilon per bin (10 x the lattice's scatter about its low-pass)
    spreads it by 0.29 deg (standard deviation).

    Parameters
    ----------
    theta_deg : (B,) array
        Uniform ascending bins over the full circle [deg from the axis].
    psi : (B,) array
    epsilon : float
    contact : float or "median"
        ``f_c``: the contact value in units of epsilon (1: the ideal's
        ``psi = epsilon``), or "median": the median of f at
        ``|theta| >= CONTACT_FROM_DEG``.
    rise : (float, float)
        Fitted part of the fall, as fractions of ``f_p - f_c``.
    max_deg : float
        The fall is looked for within this angle of the axis.
    peak_within_deg : float

    Returns
    -------
    dict
        ``aperture_deg`` (``theta1+ + theta1-``; nan if a side has no fall
        through the window, or the peak is less than ``MIN_RISE`` = 0.05
        above the contact value: no fold), ``takeoff_deg`` ``[-theta1-, theta1+]`` [deg from
        the axis], ``contact_over_eps`` (f_c), ``peak_over_eps`` (f_p),
        ``peak_deg`` (its azimuth from the axis).
    """
    th = np.asarray(theta_deg, dtype=float)
    f = np.asarray(psi, dtype=float) / float(epsilon)
    _periodic_step(th, len(f))
    K, _ = spectral_cutoff(np.fft.rfft(f) / len(f))
    smooth = _lowpass(f, K)
    if isinstance(contact, str):
        if contact != "median":
            raise ValueError(f"contact must be a number or 'median', got {contact!r}")
        contact = float(np.median(f[np.abs(th) >= CONTACT_FROM_DEG]))
    near = np.flatnonzero(np.abs(th) <= peak_within_deg)
    ip = int(near[np.argmax(smooth[near])])
    peak, t_peak = float(smooth[ip]), float(th[ip])
    sides = [float("nan"), float("nan")] if peak - contact < MIN_RISE else []
    for sign in (-1.0, 1.0)[:2 - len(sides)]:
        order = np.argsort(sign * th)
        keep = order[(sign * th[order] >= sign * t_peak) & (sign * th[order] <= max_deg)]
        sides.append(_side_takeoff(sign * th[keep], f[keep], smooth[keep], contact, peak, rise))
    return dict(aperture_deg=float(sides[0] + sides[1]), takeoff_deg=[-sides[0], sides[1]],
                contact_over_eps=float(contact), peak_over_eps=peak, peak_deg=t_peak)


def rim_force_profile(azimuth_deg, force, axis_deg, bin_deg: float = 1.0,
                      smooth_deg: float = 2.0) -> tuple[np.ndarray, np.ndarray]:
    r"""Rim reaction per unit azimuth, binned and lightly smoothed.

    The force magnitudes of the points (vertices or rim nodes) are shared
    between the two nearest bin centres, linearly in azimuth (so that the
    centroid of each point force is kept, not rounded to its bin), summed, and
    divided by the bin width [rad]; the profile is convolved (periodically, by FFT) with a
    Gaussian of standard deviation ``smooth_deg``, which keeps the total and
    spreads a point force over a few bins whatever the mesh's spacing along
    the rim.

    Parameters
    ----------
    azimuth_deg : (P,) array
        Material azimuth of each point [deg, any origin].
    force : (P,) or (P, 3) array
        Force on each point: magnitudes (or a signed component, used as
        given), or vectors, whose norm is taken; any units.
    axis_deg : float
        Fold axis azimuth [deg].
    bin_deg, smooth_deg : float

    Returns
    -------
    theta_deg : (B,) array
        Bin centres from the axis [deg] (:func:`bin_centres`).
    per_radian : (B,) array
        Force per radian of azimuth.
    """
    fm = np.asarray(force, dtype=float)
    fm = np.linalg.norm(fm, axis=1) if fm.ndim == 2 else fm
    theta = bin_centres(bin_deg)
    n = len(theta)
    pos = np.mod(np.asarray(azimuth_deg, dtype=float) - axis_deg - theta[0], 360.0) / bin_deg
    lo = np.floor(pos).astype(int)
    frac = pos - lo
    per = (np.bincount(lo % n, weights=fm * (1 - frac), minlength=n)
           + np.bincount((lo + 1) % n, weights=fm * frac, minlength=n)) / np.radians(bin_deg)
    k = np.arange(n // 2 + 1)
    kernel = np.exp(-0.5 * (k * np.radians(smooth_deg)) ** 2)
    return theta, np.fft.irfft(np.fft.rfft(per) * kernel, n=n)


def aperture_force_deg(azimuth_deg, force, axis_deg, bin_deg: float = 1.0,
                       smooth_deg: float = 2.0, max_deg: float = 90.0) -> dict:
    """Angle between the rim reaction's peaks on either side of the fold.

    The peaks of :func:`rim_force_profile` (the ideal's point forces at the
    take-off, +-theta1) are its maxima on ``(0, max_deg]`` and
    ``[-max_deg, 0)`` from the axis, refined to a fraction of a bin by the
    parabola through the logarithms of the maximum and its neighbours (exact
    for a Gaussian peak, i.e. for a point force smoothed by the profile's
    kernel). A step S (per radian) of the load beside a point force P moves
    its peak towards the loaded side by ``S sigma^2 / P`` (sigma the kernel's
    width): 0.03 deg for the ideal's contact load n^2 = 14.5 beside
    P = 38.7 at the default 2 deg.

    Parameters
    ----------
    azimuth_deg : (P,) array
        Material azimuth of each point [deg].
    force : (P,) or (P, 3) array
        Rim force on each point (lattice: the rim potential's force on each
        vertex; plate: the penalty's line force at each rim node times its
        length).
    axis_deg : float
    bin_deg, smooth_deg, max_deg : float

    Returns
    -------
    dict
        ``aperture_deg`` (``theta+ - theta-``), ``peak_deg`` ``[theta-, theta+]``
        [deg from the axis], ``peak_azimuth_deg`` (the same as azimuths,
        wrapped to [-180, 180)).
    """
    theta, prof = rim_force_profile(azimuth_deg, force, axis_deg, bin_deg, smooth_deg)
    n = len(theta)
    peaks = []
    for side in (theta < 0, theta > 0):
        idx = np.flatnonzero(side & (np.abs(theta) <= max_deg))
        i = int(idx[np.argmax(prof[idx])])
        three = prof[[(i - 1) % n, i, (i + 1) % n]]
        if np.all(three > 0):
            three = np.log(three)  # exact for a Gaussian peak
        fm, f0, fp = three
        curv = fm - 2 * f0 + fp
        shift = 0.5 * (fm - fp) / curv if curv < 0 else 0.0
        peaks.append(float(theta[i] + bin_deg * shift))
    az = [float(np.mod(p + axis_deg + 180.0, 360.0) - 180.0) for p in peaks]
    return dict(aperture_deg=peaks[1] - peaks[0], peak_deg=peaks, peak_azimuth_deg=az)


def _json_float(v: float) -> float | None:
    """A float for JSON: None for nan (no fold)."""
    return float(v) if np.isfinite(v) else None


def fold_profile(reference, deformed, R, epsilon, axis_deg, radii=None, bin_deg=1.0, *,
                 triangles=None, delta=DELTA_OVER_R, slope="tangent",
                 azimuth="deformed") -> dict:
    """The ``fold_profile`` block of result.json: psi / epsilon and its measures per radius.

    Parameters are those of :func:`generator_slopes` plus ``epsilon`` (the
    measured rim slope, the profile's unit).

    Returns
    -------
    dict
        JSON-ready: ``slope`` ("tangent": psi = tan of the generator's angle
        below horizontal), ``bin_deg``, ``delta_over_r``, ``axis_deg``,
        ``epsilon`` and ``profiles``, one dict per radius with ``r_over_R``,
        ``theta_deg`` (bin centres from the axis, (-180, 180]),
        ``psi_over_eps`` (lists of 360 / bin_deg floats), ``psi_axis_over_eps``
        (its low-pass, modes |k| <= ``bending_k_max``, at theta = 0),
        ``aperture_deg`` and ``takeoff_deg`` (:func:`aperture_profile_deg`;
        None without a fold), ``bending_integral`` and
        ``bending_k_max`` (:func:`cone_bending_integral`) and
        ``isometry_defect`` (:func:`isometry_defect`), ``hoop_strain``
        (:func:`hoop_strain`).
    """
    if radii is None:
        radii = fold_radii(reference, R)
    tangents = generator_tangents(reference, deformed, axis_deg, radii, bin_deg, triangles, delta,
                                  azimuth)
    hoop = hoop_strain(reference, deformed, radii, triangles)
    profiles = []
    for r, (th, T) in tangents.items():
        psi = slope_of(T, slope)
        f = psi / float(epsilon)
        ap = aperture_profile_deg(th, psi, epsilon)
        K, _ = spectral_cutoff(np.fft.rfft(f) / len(f))
        profiles.append(dict(
            r_over_R=float(r / R), theta_deg=[float(t) for t in th],
            psi_over_eps=[float(v) for v in f],
            psi_axis_over_eps=float(_lowpass(f, K)[np.argmin(np.abs(th))]),
            aperture_deg=_json_float(ap["aperture_deg"]),
            takeoff_deg=[_json_float(t) for t in ap["takeoff_deg"]],
            bending_integral=cone_bending_integral(th, psi, epsilon), bending_k_max=int(K),
            isometry_defect=isometry_defect(th, T), hoop_strain=hoop[r]))
    return dict(slope=slope, azimuth=azimuth, bin_deg=float(bin_deg), delta_over_r=float(delta),
                axis_deg=float(axis_deg), epsilon=float(epsilon), profiles=profiles)


def _median(values) -> float | None:
    vals = [v for v in values if v is not None and np.isfinite(v)]
    return float(np.median(vals)) if vals else None


def fold_summary(reference, deformed, triangles, R, epsilon, axis_deg, rim_azimuth_deg=None,
                 rim_force=None) -> dict:
    """The fold's measures of ``result.json``, in units free of the lattice spacing.

    Parameters
    ----------
    reference, deformed : (N, 3) arrays
    triangles : (M, 3) int array
    R, epsilon : float
        Rim radius and measured deflection.
    axis_deg : float or None
        The fold's axis (None: no fold, only the profiles are measured at 0).
    rim_azimuth_deg, rim_force : (P,) and (P,) or (P, 3) arrays, optional
        Where the rim pushes and how hard (:func:`aperture_force_deg`).

    Returns
    -------
    dict
        ``fold_profile`` (:func:`fold_profile`), ``aperture_profile_deg``,
        ``cone_bending_integral`` and ``isometry_defect`` (the medians over
        the profile's radii: outside the core the cone's profile does not
        depend on r), ``aperture_force_deg`` and ``rim_force_peaks_deg`` (the
        two peaks from the axis; None without the rim force). All None where
        the surface is no cone about the push (its generators' azimuth does
        not increase with the material one: a sheet pushed through the rim).
    """
    axis = 0.0 if axis_deg is None else float(axis_deg)
    radii = measurable_radii(reference, triangles, R)
    try:
        prof = fold_profile(reference, deformed, R, epsilon, axis, radii=radii,
                            triangles=triangles)
    except NotACone:
        return dict.fromkeys(("fold_profile", "aperture_profile_deg", "cone_bending_integral",
                              "isometry_defect", "aperture_force_deg", "rim_force_peaks_deg"))
    ps = prof["profiles"]
    out = dict(
        fold_profile=prof,
        aperture_profile_deg=_median(p["aperture_deg"] for p in ps) if axis_deg is not None
        else None,
        cone_bending_integral=_median(p["bending_integral"] for p in ps),
        isometry_defect=_median(p["isometry_defect"] for p in ps),
        aperture_force_deg=None, rim_force_peaks_deg=None,
    )
    if rim_force is not None and axis_deg is not None and len(rim_azimuth_deg):
        f = aperture_force_deg(rim_azimuth_deg, rim_force, axis)
        out.update(aperture_force_deg=f["aperture_deg"], rim_force_peaks_deg=f["peak_deg"])
    return out


def vertex_generator_slope(reference, deformed, triangles) -> np.ndarray:
    """The generator slope psi at every vertex, as :func:`slope_of` defines it.

    Per triangle, the P1 map's derivative along the unit material radial
    direction at its centroid, T = F r_hat (F the (3, 2) deformation gradient,
    constant on the triangle), and psi = -T_z / |T_xy| (the tangent of the
    generator's angle below the horizontal); per vertex, the reference-area
    weighted mean of its triangles'. It is the map form of
    :func:`generator_slopes` (which fits along rays and bins by azimuth), for
    the VTU: epsilon on a cone of slope epsilon.

    Parameters
    ----------
    reference, deformed : (N, 3) arrays
    triangles : (M, 3) int array

    Returns
    -------
    (N,) array
        psi at each vertex.
    """
    ref = np.asarray(reference, dtype=float)[:, :2]
    x = np.asarray(deformed, dtype=float)
    tri = np.asarray(triangles)
    e1, e2 = ref[tri[:, 1]] - ref[tri[:, 0]], ref[tri[:, 2]] - ref[tri[:, 0]]
    d1, d2 = x[tri[:, 1]] - x[tri[:, 0]], x[tri[:, 2]] - x[tri[:, 0]]  # (M, 3)
    det = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
    c = ref[tri].mean(axis=1)
    rc = np.hypot(c[:, 0], c[:, 1])
    with np.errstate(invalid="ignore", divide="ignore"):
        u = c / rc[:, None]  # unit radial direction
        # r_hat = a e1 + b e2, so T = a d1 + b d2 (the P1 map is linear on the triangle)
        a = (u[:, 0] * e2[:, 1] - u[:, 1] * e2[:, 0]) / det
        b = (e1[:, 0] * u[:, 1] - e1[:, 1] * u[:, 0]) / det
        T = a[:, None] * d1 + b[:, None] * d2
        psi_t = -T[:, 2] / np.hypot(T[:, 0], T[:, 1])
    w = 0.5 * np.abs(det)
    ok = np.isfinite(psi_t)
    num, den = np.zeros(len(ref)), np.zeros(len(ref))
    for k in range(3):
        np.add.at(num, tri[ok, k], (w * psi_t)[ok])
        np.add.at(den, tri[ok, k], w[ok])
    with np.errstate(invalid="ignore", divide="ignore"):
        return num / den
