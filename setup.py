"""Build step of the optional native EDT; the package metadata lives in pyproject.toml.

Compiles ``attend_jax/obs/csrc/edt_ffi.cc`` (an XLA FFI handler, no Python C API) into
``attend_jax/obs/_edt_ffi<EXT_SUFFIX>``, which ``attend_jax.obs.edt_ffi`` loads with ctypes.  The XLA FFI
headers come from the jaxlib importable at build time (``jaxlib/include``, what ``jax.ffi.include_dir()``
returns), so pyproject's ``[build-system] requires`` lists jaxlib.  The extension is optional: without
jaxlib's headers, or when the compiler fails, the install goes on without it and the package uses the
pure-JAX EDT (``attend_jax/obs/edt.py``).  In a checkout: ``python setup.py build_ext --inplace``.
"""

from __future__ import annotations

import os
import sys

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext

CSRC = os.path.join("attend_jax", "obs", "csrc")


def ffi_include_dir() -> str | None:
    """jaxlib's include directory if it holds the XLA FFI headers, else None."""
    try:
        import jaxlib
    except ImportError:
        return None
    inc = os.path.join(os.path.dirname(jaxlib.__file__), "include")
    return inc if os.path.isfile(os.path.join(inc, "xla", "ffi", "api", "ffi.h")) else None


class OptionalBuildExt(build_ext):
    """build_ext that skips (with a warning) what it cannot build instead of failing the install."""

    def build_extensions(self) -> None:
        inc = ffi_include_dir()
        if inc is None:
            sys.stderr.write("warning: attend_jax native EDT not built (no jaxlib with XLA FFI headers at "
                             "build time); the pure-JAX EDT will be used\n")
            self.extensions = []
            return
        for ext in self.extensions:
            ext.extra_compile_args = ["-isystem", inc, *ext.extra_compile_args]
        super().build_extensions()


edt_ffi = Extension(
    "attend_jax.obs._edt_ffi",
    sources=[os.path.join(CSRC, "edt_ffi.cc")],
    include_dirs=[CSRC],
    depends=[os.path.join(CSRC, "edt_kernel.h")],
    language="c++",
    # -fno-math-errno lets sqrtf vectorise (the values are >= 0, the results are unchanged)
    extra_compile_args=["-std=c++17", "-O3", "-fno-math-errno", "-Wno-psabi"],
    optional=True,
)

setup(ext_modules=[edt_ffi], cmdclass={"build_ext": OptionalBuildExt})
