"""The Seung-Nelson spring lattice d-cone of Wang & Witten (paper Sec. II.A)."""

from lattice.mesh import Lattice, hexagon

__all__ = ["Lattice", "hexagon"]
