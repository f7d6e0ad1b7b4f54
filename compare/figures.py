"""Figures of the paper (Wang & Witten, Figs. 1-5) from solved d-cones.

Thin plotting layer: each function takes arrays, writes one PNG and returns
its path. matplotlib runs headless (Agg).
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.tri import Triangulation  # noqa: E402


def _save(fig, path):
    path = Path(path)
    fig.savefig(path, dpi=130, bbox_inches="tight")
    plt.close(fig)
    return path


def fig1_dcone(deformed, triangles, reference, axis_deg, R, path):
    """Fig. 1: the d-cone in 3D, the line OP and the shaded sector band."""
    fig = plt.figure(figsize=(6, 5))
    ax = fig.add_subplot(projection="3d")
    r = np.hypot(reference[:, 0], reference[:, 1])
    az = np.arctan2(reference[:, 1], reference[:, 0])
    th = np.angle(np.exp(1j * (az - np.radians(axis_deg))))
    s = R / 38.0
    band = (np.abs(np.abs(th) - np.pi) <= np.pi / 6) & (r >= 20 * s) & (r < 59 * s)
    colour = np.where(band[triangles].all(axis=1), 1.0, 0.0)
    tri = Triangulation(deformed[:, 0], deformed[:, 1], triangles)
    surf = ax.plot_trisurf(tri, -deformed[:, 2], cmap="coolwarm", linewidth=0, antialiased=False,
                           shade=True)
    surf.set_array(colour)
    d = np.radians(axis_deg + 150.0)
    op = np.linspace(0, r.max(), 50)
    pts = np.column_stack([op * np.cos(d), op * np.sin(d)])
    from scipy.interpolate import LinearNDInterpolator

    zi = LinearNDInterpolator(reference[:, :2], -deformed[:, 2])(pts)
    xi = LinearNDInterpolator(reference[:, :2], deformed[:, 0])(pts)
    yi = LinearNDInterpolator(reference[:, :2], deformed[:, 1])(pts)
    ax.plot(xi, yi, zi + 0.3, "k-", lw=2, label="OP")
    t = np.linspace(0, 2 * np.pi, 200)
    ax.plot(R * np.cos(t), R * np.sin(t), 0 * t, "g-", lw=1, label="rim")
    ax.set_box_aspect((1, 1, 0.35))
    ax.set_title("d-cone (height flipped: container below); shaded: sector band")
    ax.legend(loc="upper left")
    return _save(fig, path)


def fig2_profile(rho, z, fit, R, path, published_slope=-0.092):
    """Fig. 2: radial profile along OP, its straight-line fit and the residuals."""
    slope, icpt = fit
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(6, 6), sharex=True)
    a1.plot(rho, z, ".", ms=4, label="OP profile")
    a1.plot(rho, slope * rho + icpt, "-", label=f"fit, slope {slope:.4f} (paper {published_slope})")
    a1.axvline(R, color="g", lw=0.8, ls="--")
    a1.set_ylabel("z (a)")
    a1.legend()
    a2.plot(rho, z - (slope * rho + icpt), ".-", ms=4)
    a2.axvline(R, color="g", lw=0.8, ls="--", label="rim")
    a2.set_xlabel(r"$\sqrt{x^2+y^2}$ (a)")
    a2.set_ylabel("residual (a)")
    a2.legend()
    return _save(fig, path)


def fig3_density(reference, triangles, K, K0, path):
    """Fig. 3 left: density map of K/K0 in material coordinates."""
    fig, ax = plt.subplots(figsize=(6, 5.2))
    tri = Triangulation(reference[:, 0], reference[:, 1], triangles)
    lim = 3.0
    tpc = ax.tripcolor(tri, np.clip(K / K0, -lim, lim), shading="gouraud", cmap="RdBu_r",
                       vmin=-lim, vmax=lim)
    fig.colorbar(tpc, ax=ax, label=r"$K/K_0$ (clipped at $\pm 3$)")
    ax.set_aspect("equal")
    ax.set_title("Gaussian curvature (angle deficit), material coordinates")
    return _save(fig, path)


def fig3_radial(profiles, path):
    """Fig. 3 right: radial K/K0 profiles along the unbuckled side for several h.

    ``profiles``: list of (label, r, K/K0).
    """
    fig, ax = plt.subplots(figsize=(6, 4))
    for label, r, k in profiles:
        ax.plot(r, k, ".-", ms=3, label=label)
    ax.axhline(0, color="k", lw=0.5)
    ax.set_xlabel("material radius r (a)")
    ax.set_ylabel(r"$K/K_0$")
    ax.set_ylim(-6, 6)
    ax.legend()
    return _save(fig, path)


def fig4_bands(bands_by_label, path):
    """Fig. 4: the band integrals ∫_j K against j."""
    fig, ax = plt.subplots(figsize=(6, 4))
    for label, bands in bands_by_label:
        j = [b["j"] for b in bands]
        ax.plot(j, [b["int_K"] for b in bands], ".-", ms=4, label=label)
    ax.axhline(0, color="k", lw=0.5)
    ax.set_yscale("symlog", linthresh=1e-5)
    ax.set_xlabel("band j")
    ax.set_ylabel(r"$\int_j K$")
    ax.legend()
    return _save(fig, path)


def fig5_krim(h, ratio, path, R=None):
    """Fig. 5: |K_rim|/K0 against h, with the two published trends for reference."""
    h = np.asarray(h, dtype=float)
    ratio = np.abs(np.asarray(ratio, dtype=float))
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.loglog(h, ratio, "o", label="measured")
    ok = np.isfinite(ratio) & (ratio > 0)
    if ok.sum() >= 2:
        p = np.polyfit(np.log(h[ok]), np.log(ratio[ok]), 1)
        hh = np.geomspace(h[ok].min(), h[ok].max(), 20)
        ax.loglog(hh, np.exp(np.polyval(p, np.log(hh))), "--", label=f"fit exponent {p[0]:.2f}")
    ax.axhline(1.0, color="k", lw=0.6, ls=":", label="K/K0 = 1 (Wang & Witten 2009)")
    if ok.sum() >= 1:
        # a slope-1/3 guide through the points' geometric mean (Wang 2011)
        hh = np.geomspace(h[ok].min(), h[ok].max(), 20)
        g = np.exp(np.mean(np.log(ratio[ok])) - np.mean(np.log(h[ok])) / 3)
        ax.loglog(hh, g * hh ** (1 / 3), "k-.", lw=0.8, label=r"$\propto h^{1/3}$ (Wang 2011)")
    ax.set_xlabel("h (a)")
    ax.set_ylabel(r"$|K_{\rm rim}|/K_0$")
    ax.legend()
    return _save(fig, path)


def overlay_profiles(profiles, R, path):
    """Radial profiles along OP of several models, overlaid: (label, rho, z)."""
    fig, ax = plt.subplots(figsize=(6, 4))
    for label, rho, z in profiles:
        ax.plot(rho, z, ".-", ms=3, label=label)
    ax.axvline(R, color="g", lw=0.8, ls="--", label="rim")
    ax.set_xlabel(r"$\sqrt{x^2+y^2}$ (a)")
    ax.set_ylabel("z (a)")
    ax.legend()
    return _save(fig, path)


def density_pair(items, R, path):
    """K/K0 density maps side by side, with a zoom on the rim below each.

    ``items``: list of (label, reference, triangles, K, K0).
    """
    n = len(items)
    fig, axes = plt.subplots(2, n, figsize=(5 * n, 9))
    axes = np.atleast_2d(axes).reshape(2, n)
    lim = 3.0
    for c, (label, ref, tri, K, k0) in enumerate(items):
        t = Triangulation(ref[:, 0], ref[:, 1], tri)
        for r, ax in enumerate(axes[:, c]):
            tpc = ax.tripcolor(t, np.clip(K / k0, -lim, lim), shading="gouraud", cmap="RdBu_r",
                               vmin=-lim, vmax=lim)
            ax.set_aspect("equal")
            if r == 1:
                ax.set_xlim(-R - 8, -R + 8)
                ax.set_ylim(-8, 8)
                ax.set_title(f"{label}: rim zoom")
            else:
                ax.set_title(f"{label}: K/K0")
        fig.colorbar(tpc, ax=axes[:, c].tolist(), shrink=0.6)
    return _save(fig, path)
