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

from collections.abc import Iterable, Mapping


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


class StoreError(SoftFMUError, OSError):
    """Stored data (a campaign folder's index or series, a run's recorded rows) cannot be read
    or written (the message says which)."""


class CampaignLocked(SoftFMUError, RuntimeError):
    """The campaign folder is in use by another live process (the message names it)."""


class FMUCallError(FMUError):
    """An FMI function returned a status that stops the run.

    component : the instance name; function : the FMI function (``fmi2GetReal``); status :
    ``"discard"``, ``"error"``, ``"fatal"`` or ``"pending"``; log : what the instance logged.
    """

    def __init__(self, component: str, function: str, status: str, log: str = "") -> None:
        self.component, self.function, self.status, self.log = component, function, status, log
        text = f"Component {component!r}: {function} returned {status}"
        super().__init__(f"{text}: {log}" if log else f"{text}.")


# -- names that do not exist: one wording everywhere -------------------------------------------
def did_you_mean(name: str, valid: Iterable[str], aliases: Mapping[str, str] | None = None) -> str:
    """`` Did you mean 'x'?`` for the valid name closest to ``name`` (difflib; ``aliases``
    maps common other spellings to a valid name), or "" when none is close."""
    import difflib

    choices = sorted(set(valid))
    hit = (aliases or {}).get(name)
    if hit is None:
        close = difflib.get_close_matches(name, choices, n=1, cutoff=0.6)
        if not close:  # a different case ("Lambda" for "lambda") or a prefix
            low = {c.lower(): c for c in choices}
            close = difflib.get_close_matches(name.lower(), list(low), n=1, cutoff=0.6)
            close = [low[c] for c in close]
        hit = close[0] if close else None
    return f" Did you mean {hit!r}?" if hit is not None and hit != name else ""


def unknown_name(
    what: str,
    name: str,
    valid: Iterable[str],
    owner: str = "",
    aliases: Mapping[str, str] | None = None,
    plural: str = "",
) -> str:
    """One sentence for a name that does not exist: ``Scenario 'planar' has no variant 'hgh'.
    Did you mean 'high'? Variants: continuous, high, push, uniform.`` (``owner`` empty:
    ``Unknown variant 'hgh'. …``)."""
    choices = sorted(set(valid))
    head = f"{owner} has no {what} {name!r}." if owner else f"Unknown {what} {name!r}."
    listing = ", ".join(choices) if choices else "none"
    plural = plural or (what if what.endswith("s") else f"{what}s")
    return f"{head}{did_you_mean(name, choices, aliases)} {plural[:1].upper()}{plural[1:]}: {listing}."


def one_of(param: str, value: object, valid: Iterable[str]) -> str:
    """``controller.kind must be one of lqr, pd, …, got 'pdd'. Did you mean 'pd'?``"""
    choices = list(dict.fromkeys(valid))
    hint = did_you_mean(value, choices) if isinstance(value, str) else ""
    return f"{param} must be one of {', '.join(choices)}, got {value!r}.{hint}"
