"""Shared numerics of the dcone toolkit.

This package imports neither :mod:`lattice` nor :mod:`fem`; both models (and
:mod:`compare`) build on it: mesh topology helpers, sparse block assembly, the
sparse factorisation backends and the Newton minimiser.
"""

__version__ = "0.1.0"
