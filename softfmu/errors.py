"""Exceptions raised by softfmu: one family under :class:`SoftFMUError`.

Each refines the builtin it specialises, so callers may catch either (``ParameterError`` is
a ``ValueError``), as python-control does::

    SoftFMUError
    ├── ParameterError (ValueError)    a parameter or argument breaks its rule
    ├── SSPError (ValueError)          an SSP, one of its files or a run's argument is unusable
    ├── GenerationError (ValueError)   scenario data that cannot be written as an SSP
    ├── NotFoundError (KeyError)       a name that does not exist (the message lists those that do)
    ├── StateError (ArithmeticError)   the state left the model's domain during a run
    ├── BuildError (RuntimeError)      a kernel or an FMU could not be built or loaded
    └── FMUError (RuntimeError)        an FMU failed while it ran
        └── FMUCallError               an FMI call returned error or fatal (component, function, status)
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


class NotFoundError(SoftFMUError, KeyError):
    """A name (a kernel function, a variable group, a recorded signal) that does not exist; the
    message lists the names there are."""

    def __str__(self) -> str:  # KeyError would show the message quoted
        return str(self.args[0]) if self.args else ""


class SSPError(SoftFMUError, ValueError):
    """A system structure, one of its files or an argument of a run that cannot be used as it
    is (the message names the file, line and item, or the argument)."""


class GenerationError(SoftFMUError, ValueError):
    """The scenario data cannot be expressed as the SSP (a value the FMUs have no parameter
    for, a unit that cannot be read)."""


class FMUError(SoftFMUError, RuntimeError):
    """An FMU failed while it ran (it could not be instantiated, initialized or stepped)."""


class FMUCallError(FMUError):
    """An FMI function returned a status that stops the run.

    component : the instance name; function : the FMI function (``fmi2GetReal``); status :
    ``"discard"``, ``"error"``, ``"fatal"`` or ``"pending"``; log : what the instance logged.
    """

    def __init__(self, component: str, function: str, status: str, log: str = "") -> None:
        self.component, self.function, self.status, self.log = component, function, status, log
        text = f"Component {component!r}: {function} returned {status}"
        super().__init__(f"{text}: {log}" if log else f"{text}.")
