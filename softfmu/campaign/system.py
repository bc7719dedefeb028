"""A scenario target's runs through the FMUs: the SSP system of the scenario and each run's values.

The campaign's system is the scenario's plant, controller and reference FMUs wired as the
generated SSPs wire them (:func:`softfmu.cosim.generate.generate`: one source of truth for
the connections), written once per campaign folder (``system/``: ``SystemStructure.ssd``,
``resources/*.fmu``, ``fmus.json``).  A run is that system under the co-simulation master
:func:`softfmu.cosim.run_ssp`, with *every* parameter of every component given as an override
(:func:`run_overrides`, from the library objects the run's scenario builds), so nothing of a
run depends on the system's parameter sets.
"""

from __future__ import annotations

import fcntl
import hashlib
import json
import os
import shutil
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from ..errors import ParameterError

FMUS_JSON = "fmus.json"


def write_system(scenario: str, variants: Sequence[str], folder: str | Path, native: bool = False) -> Path:
    """Write the scenario's system into ``folder`` (built FMUs included; ``native``: the
    native twins of the pythonfmu FMUs), atomically."""
    from ..cosim.generate import SystemSpec, generate
    from ..fmu.build import build_fmu

    folder = Path(folder).resolve()
    g = generate(SystemSpec("campaign", str(scenario), tuple(variants)))
    tmp = folder.with_name(f".{folder.name}.{os.getpid()}.tmp")
    shutil.rmtree(tmp, ignore_errors=True)
    for rel, data in g.files.items():
        p = tmp / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_bytes(data)
    for spec in g.fmus.values():
        if native:
            from ..native.build import build_native

            twin = build_fmu(spec, tmp / "twins")
            build_native(spec, twin, tmp / "resources")
        else:
            build_fmu(spec, tmp / "resources")
    shutil.rmtree(tmp / "twins", ignore_errors=True)
    (tmp / FMUS_JSON).write_text(json.dumps({r: s.identifier for r, s in g.fmus.items()}), encoding="utf-8")
    if folder.exists():
        shutil.rmtree(folder)
    os.replace(tmp, folder)
    return folder


def _ready(folder: Path) -> bool:
    return (folder / FMUS_JSON).is_file()


def ensure_system(
    scenario: str, variants: Sequence[str], preferred: str | None = None, native: bool = False
) -> str:
    """The system folder to run: ``preferred`` (the campaign's) when this machine sees it,
    else one written once per machine into the softfmu cache (under a file lock)."""
    if preferred and _ready(Path(preferred)):
        return str(Path(preferred).resolve())
    from ..runtime.cache import cache_root, source_hash

    what = [str(scenario), list(variants), source_hash()] + (["native"] if native else [])
    key = hashlib.sha256(json.dumps(what).encode()).hexdigest()[:16]
    root = cache_root() / "campaign-systems"
    root.mkdir(parents=True, exist_ok=True)
    folder = root / key
    if not _ready(folder):
        with open(root / f"{key}.lock", "w", encoding="utf-8") as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)
            if not _ready(folder):
                write_system(scenario, variants, folder, native)
    return str(folder)


def run_overrides(sc: Any, system: str) -> dict[str, Any]:
    """Every parameter of every component for the scenario ``sc`` (``plant.m[1]``: value), read
    from the objects the scenario builds; refused when the run needs other FMUs than the system's."""
    from ..cosim.generate import component_specs, component_values

    specs = component_specs(sc)
    have = json.loads((Path(system) / FMUS_JSON).read_text(encoding="utf-8"))
    need = {r: s.identifier for r, s in specs.items()}
    if need != have:
        raise ParameterError(
            f"This run needs the FMUs {need}, the campaign's system has {have}: a change of model, "
            "size, controller kind or regressor variant belongs in [target] variants (or use the "
            "monolithic back-end)."
        )
    values = component_values(sc, specs)
    out: dict[str, Any] = {}
    for role, groups in values.items():
        for name, vals in groups.items():
            for var, v in zip(specs[role].group(name).names(), vals, strict=True):
                out[f"{role}.{var}"] = v
    return out
