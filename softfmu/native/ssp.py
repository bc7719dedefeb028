"""The SSP systems of the scenarios with the native FMUs: ``ssp/native/<system>.ssp``.

The same ``SystemStructure.ssd`` and ``.ssv`` files as the pythonfmu systems
(:mod:`softfmu.cosim.generate`, one source for both: the two kinds of an FMU share their model
identifier, variables and parameters), with the native FMUs as ``resources/<identifier>.fmu``.
Only archives are written under ``ssp/native/`` (no folders: the sources stay in ``ssp/``).
"""

from __future__ import annotations

import tempfile
import zipfile
from collections.abc import Callable
from pathlib import Path

from ..cosim.generate import Generated, generate_all, source
from ..cosim.ssp import SSD_NAME
from ..errors import BuildError

SUBDIR = "native"


def build_native_ssps(
    ssp_dir: str | Path = "ssp",
    native_dir: str | Path = "fmus/native",
    log: Callable[[str], None] | None = print,
    gens: list[Generated] | None = None,
) -> list[Path]:
    """Write ``<ssp_dir>/native/<system>.ssp`` for every system (or those of ``gens``), its FMUs
    from ``native_dir``."""
    ssp_dir, native_dir = Path(ssp_dir), Path(native_dir)
    out_dir = ssp_dir / SUBDIR
    out_dir.mkdir(parents=True, exist_ok=True)
    if gens is None:
        gens, _ = generate_all()
    out = []
    for g in gens:
        target = out_dir / f"{g.spec.name}.ssp"
        with tempfile.NamedTemporaryFile(dir=out_dir, suffix=".ssp.tmp", delete=False) as fh:
            tmp = Path(fh.name)
        try:
            with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z:
                z.writestr(SSD_NAME, g.files[SSD_NAME])
                for rel in sorted(r for r in g.files if r != SSD_NAME):
                    z.writestr(rel, g.files[rel])
                for s in g.fmus.values():
                    fmu = native_dir / f"{s.identifier}.fmu"
                    if not fmu.is_file():
                        raise BuildError(f"{fmu} does not exist: run softfmu build first.")
                    z.write(fmu, source(s))
            tmp.chmod(0o644)
            tmp.replace(target)
        except BaseException:
            tmp.unlink(missing_ok=True)
            raise
        out.append(target)
        if log:
            log(f"wrote {target} ({', '.join(g.sets)}; native FMUs)")
    return out
