"""The environment a non-Python host (C/C++ tools: ECOS's CLI, libcosim's C API, fmuCheck, …)
needs to run the FMUs with the current Python environment (docs/fmus.md).

pythonfmu's binary starts an embedded interpreter but does not link libpython (``undefined
symbol: _Py_NoneStruct``): the host must preload the environment's libpython, and the embedded
interpreter must find the base installation (PYTHONHOME) and the environment's packages
(numpy, scipy: PYTHONPATH); the environment's ``bin`` goes first on PATH as well.
``softfmu env`` prints the lines for a POSIX shell.
"""

from __future__ import annotations

import os
import shlex
import sys
import sysconfig
from pathlib import Path

from ..errors import BuildError


def libpython() -> Path:
    """The shared libpython of the running interpreter."""
    names = [sysconfig.get_config_var(k) for k in ("INSTSONAME", "LDLIBRARY")]
    dirs = [sysconfig.get_config_var("LIBDIR"), os.path.join(sys.base_prefix, "lib")]
    for d in dirs:
        for n in names:
            if d and n and n.endswith(tuple(f".so{s}" for s in ("", ".1", ".1.0"))) and Path(d, n).exists():
                return Path(d, n).resolve()
    raise BuildError(
        f"No shared libpython found for {sys.executable} (looked for {names} in {dirs}); "
        "a C host needs a Python built with --enable-shared."
    )


def host_env() -> dict[str, str]:
    """Variable → value for a C host running the FMUs with this Python environment."""
    bin_dir = os.path.join(sys.prefix, "bin")
    path = os.environ.get("PATH", "")
    site = [p for p in dict.fromkeys((sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"]))]
    return {
        "LD_PRELOAD": str(libpython()),
        "PATH": bin_dir + (os.pathsep + path if path else ""),
        "PYTHONHOME": sys.base_prefix,
        "PYTHONPATH": os.pathsep.join(site),
    }


def host_env_lines() -> list[str]:
    """``export`` lines for a POSIX shell (PATH keeps the caller's PATH after the env's bin)."""
    env = host_env()
    env["PATH"] = os.path.join(sys.prefix, "bin") + os.pathsep + "$PATH"
    out = ["# environment for C/C++ hosts running softfmu FMUs with " + sys.executable]
    for k, v in env.items():
        value = '"' + v.replace('"', '\\"') + '"' if k == "PATH" else shlex.quote(v)
        out.append(f"export {k}={value}")
    return out
