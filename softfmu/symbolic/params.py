"""Symbolic parameter vectors laid out by the parameter classes of :mod:`softfmu.params`."""

from __future__ import annotations

import casadi as ca

from ..params import ModelParams


def symbols(cls: type[ModelParams], n_segments: int) -> tuple[ca.SX, dict[str, ca.SX]]:
    """The flat symbolic vector p and a view of it per field name."""
    p = ca.SX.sym("p", cls.vector_size(n_segments))
    return p, views(cls, p, n_segments)


def views(cls: type[ModelParams], p: ca.SX, n_segments: int) -> dict[str, ca.SX]:
    """The entries of p belonging to each field."""
    return {f.name: p[s] for f, s in cls.layout(n_segments)}
