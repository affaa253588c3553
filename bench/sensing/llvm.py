"""Which libLLVM Dr.Jit's LLVM backend loads, chosen before drjit is imported.

Mitsuba's colour integrators (``path``, ``direct``) on ``llvm_ad_rgb`` abort the whole process
in LLVM code generation with Debian's libLLVM 14/15 ("Cannot select: fminimum"); with libLLVM 19
they run (``../shared/TECH-NOTES.md``). Ray casting runs on either. Dr.Jit reads
``DRJIT_LIBLLVM_PATH`` once, when it is imported: setting it afterwards has no effect. So the
places that import Dr.Jit (``bench.sensing.render.mitsuba_modules``, the sweep's worker
initialiser) call ``prepare_environment`` first, which points the variable at the newest libLLVM >= 19 it finds (unless the user has set it):
one process can then render both the ray-cast silhouettes and colour. ``require_colour`` is
called before any colour rendering and raises InputError with one line saying what to install
when the library this process loads (or will load) is older or was not found.
"""

from __future__ import annotations

import glob
import os
import re
import sys

from bench.errors import InputError

__all__ = ["MIN_COLOUR_MAJOR", "INSTALL_HINT", "llvm_major", "find_libllvm", "prepare_environment",
           "require_colour"]

#: the oldest libLLVM major version whose code generation runs Mitsuba's colour integrators
MIN_COLOUR_MAJOR = 19
INSTALL_HINT = ("apt-get install -y libllvm19 (or set DRJIT_LIBLLVM_PATH to a libLLVM.so of version 19 or newer "
                "before starting voxbench)")

#: where distributions put libLLVM (Debian/Ubuntu multiarch, llvm-N trees, other distributions)
_PATTERNS = ("/usr/lib/*-linux-gnu/libLLVM*.so*", "/usr/lib/llvm-*/lib/libLLVM*.so*", "/usr/lib64/libLLVM*.so*",
             "/usr/lib/libLLVM*.so*", "/usr/local/lib/libLLVM*.so*", "/opt/homebrew/opt/llvm/lib/libLLVM*.dylib",
             "/usr/local/opt/llvm/lib/libLLVM*.dylib")
_VERSION = re.compile(r"libLLVM(?:-|\.so\.)(\d+)")
_LLVM_TREE = re.compile(r"/llvm-(\d+)/")


def llvm_major(path: str) -> int | None:
    """Returns the major version a libLLVM file name says (libLLVM-19.so, libLLVM.so.19.1,
    /usr/lib/llvm-19/lib/libLLVM.so), or None when it says none."""
    m = _VERSION.search(os.path.basename(path)) or _LLVM_TREE.search(path)
    return int(m.group(1)) if m else None


def find_libllvm(min_major: int = MIN_COLOUR_MAJOR, patterns=_PATTERNS) -> str | None:
    """Returns the path of the newest libLLVM of at least min_major on this machine, or None."""
    found = []
    for pat in patterns:
        for p in glob.glob(pat):
            v = llvm_major(p)
            if v is not None and v >= min_major and os.path.isfile(p):
                found.append((v, len(p), p))        # the shortest name of the newest version
    if not found:
        return None
    found.sort(key=lambda t: (-t[0], t[1], t[2]))
    return found[0][2]


def prepare_environment() -> None:
    """Points DRJIT_LIBLLVM_PATH at the newest libLLVM >= MIN_COLOUR_MAJOR when the user has not
    set it and drjit is not yet imported (afterwards the variable would have no effect)."""
    if "drjit" in sys.modules or os.environ.get("DRJIT_LIBLLVM_PATH"):
        return
    path = find_libllvm()
    if path is not None:
        os.environ["DRJIT_LIBLLVM_PATH"] = path


def require_colour() -> None:
    """Raises InputError (one line) unless this process's Dr.Jit loads (or will load) a libLLVM
    that renders colour: DRJIT_LIBLLVM_PATH names a version >= MIN_COLOUR_MAJOR (a name without
    a version is trusted), set before drjit was imported."""
    prepare_environment()
    path = os.environ.get("DRJIT_LIBLLVM_PATH", "")
    if not path and "drjit" in sys.modules and find_libllvm() is not None:
        raise InputError(f"colour rendering needs DRJIT_LIBLLVM_PATH={find_libllvm()} set before drjit is "
                         f"imported, and drjit was imported first: set it in the environment")
    if not path:
        raise InputError(f"colour rendering (the studio, silhouettes.mode = \"bgsub\") needs libLLVM "
                         f"{MIN_COLOUR_MAJOR} or newer and none was found: {INSTALL_HINT}")
    v = llvm_major(path)
    if v is not None and v < MIN_COLOUR_MAJOR:
        raise InputError(f"colour rendering needs libLLVM {MIN_COLOUR_MAJOR} or newer, DRJIT_LIBLLVM_PATH is "
                         f"{path} (version {v}; Mitsuba aborts in its code generation): {INSTALL_HINT}")
