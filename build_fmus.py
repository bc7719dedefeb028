#!/usr/bin/env python3
"""Build every softfmu FMU and fmus/README.md:  python build_fmus.py [OUT_DIR]  (default fmus/).

The same as ``softfmu build``; see softfmu/fmu/spec.py for what is built."""

from __future__ import annotations

import sys
from pathlib import Path

from softfmu.fmu.build import build_all

if __name__ == "__main__":
    out = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).resolve().parent / "fmus"
    paths = build_all(out)
    print(f"{len(paths)} FMUs and {out / 'README.md'}")
