"""Exceptions raised by softfmu.

Each refines the builtin it specialises, so callers may catch either
(``ParameterError`` is a ``ValueError``), as python-control does.
"""

from __future__ import annotations


class SoftFMUError(Exception):
    """Base class of every softfmu error."""


class ParameterError(SoftFMUError, ValueError):
    """A physical or numerical parameter breaks its rule (the message names both)."""


class StateError(SoftFMUError, ArithmeticError):
    """The state left the model's domain during a run (non-finite, or δL ≤ −L0)."""


class BuildError(SoftFMUError, RuntimeError):
    """A compiled kernel could not be built or loaded."""
