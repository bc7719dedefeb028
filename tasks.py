#!/usr/bin/env python3
"""The project's two entry points, usable on a fresh machine with only Python 3.11 and pip.

    python3 tasks.py main    # set up, build the FMUs and SSPs, run scenario 3 through the native ones (out/)
    python3 tasks.py test    # set up, then lint, type-check and run the test suite (2 workers)
    python3 tasks.py integration  # set up, then the second tier of tests (CI runs both)
    python3 tasks.py bench   # set up, then run the benchmark
    python3 tasks.py validate  # set up, then the long batch validation (campaigns/paper_*.toml)
    python3 tasks.py docs    # set up (+ mkdocs), then build the documentation site, warnings as errors

Set-up creates ./.venv and installs the package (editable) with its dev tools once; later runs
reuse it.  Any further arguments are passed to the command (e.g. ``test -k kinematics``).
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent
VENV = ROOT / ".venv"
PY = VENV / "bin" / "python"
STAMP = VENV / ".softfmu-installed"
#: pytest-xdist: two worker processes (the tests are safe in parallel; FMUs are built once per run)
WORKERS = ("-n", "2")
#: the documentation site's builder (mkdocs.yml), installed into .venv by ``tasks.py docs`` only
MKDOCS = "mkdocs>=1.6,<2"


def run(*cmd: str | Path) -> None:
    print("+", " ".join(str(c) for c in cmd), flush=True)
    subprocess.run([str(c) for c in cmd], check=True, cwd=ROOT)


def setup() -> None:
    if not PY.exists():
        run(sys.executable, "-m", "venv", VENV)
    pyproject = (ROOT / "pyproject.toml").stat().st_mtime
    if not STAMP.exists() or STAMP.stat().st_mtime < pyproject:
        run(PY, "-m", "pip", "install", "--quiet", "--upgrade", "pip")
        run(PY, "-m", "pip", "install", "--quiet", "-e", ".[dev]")
        STAMP.touch()


def main() -> int:
    task, args = (sys.argv[1] if len(sys.argv) > 1 else "help"), sys.argv[2:]
    if task not in ("main", "test", "integration", "bench", "validate", "docs"):
        print(__doc__)
        return 2
    setup()
    env_bin = VENV / "bin"
    os.environ["PATH"] = f"{env_bin}{os.pathsep}{os.environ.get('PATH', '')}"
    try:
        if task == "main":  # build fmus/ and ssp/ (both kinds), then scenario 3 through the native FMUs
            run(env_bin / "softfmu", "build")
            run(env_bin / "softfmu", "run", Path("ssp") / "native" / "robot3d.ssp", "--out", "out", *args)
        elif task == "bench":
            run(env_bin / "softfmu", "bench", *args)
        elif task == "validate":  # every campaign, then the verdict (a failed one does not stop the rest)
            failed = []
            for f in sorted((ROOT / "campaigns").glob("paper_*.toml")):
                try:
                    run(env_bin / "softfmu", "campaign", f.relative_to(ROOT), *args)
                except subprocess.CalledProcessError:
                    failed.append(f.stem)
            print("validation: " + (f"FAILED {', '.join(failed)}" if failed else "every campaign passed"))
            return 1 if failed else 0
        elif task == "docs":  # docs/ as a site in build/site: links, anchors, nav checked (--strict)
            if subprocess.run([str(PY), "-c", "import mkdocs"], cwd=ROOT, capture_output=True).returncode:
                run(PY, "-m", "pip", "install", "--quiet", MKDOCS)
            run(PY, "-m", "mkdocs", "build", "--strict", *args)
        elif task == "integration":  # what the default run leaves out (marker integration)
            run(PY, "-m", "pytest", "-q", *WORKERS, "-m", "integration", *args)
        else:
            run(env_bin / "ruff", "check", "softfmu", "tests", "examples", "tasks.py", "docs/hooks.py")
            run(env_bin / "mypy")
            run(PY, "-m", "pytest", "-q", *WORKERS, *args)
    except subprocess.CalledProcessError as exc:
        return exc.returncode or 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
