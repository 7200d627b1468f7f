"""Build the compiled kernels in ``shoulder/kernels/csrc`` into one shared library, and its cffi bindings.

Used at install time by ``hatch_build.py`` (so a wheel carries the library) and at run
time by :mod:`shoulder.kernels.native` (a source checkout builds it on first use). Two files are
made, both named by a hash of the sources:

- ``_libshoulder-<hash>.so`` (``.dylib`` on macOS, ``.dll`` on Windows), compiled with the
  system's C compiler (gcc or clang; the flags are theirs, so MSVC is not supported);
- ``_libshoulder-<hash>_cffi.py``, the library's C interface for cffi's out-of-line ABI mode,
  generated from ``csrc/shoulder.h`` (:func:`header_cdef`): the header is the one declaration of
  the interface, and loading the generated module costs a few milliseconds where parsing the
  header at run time costs about 150 ms. Generating it needs cffi, not a compiler.

A changed source is never served by a stale library, and a new build goes to a temporary
file renamed into place, so concurrent processes never load a half-written one.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import os
import re
import shutil
import subprocess
import sys
import sysconfig
import tempfile
from pathlib import Path

SOURCE_DIR = Path(__file__).resolve().parent / "csrc"
HEADER = "shoulder.h"
FLAGS = ("-O2", "-std=c11", "-fPIC", "-shared", "-ffp-contract=off", "-Wall", "-Wextra")
BINDINGS_SUFFIX = "_cffi.py"


class BuildError(RuntimeError):
    """The compiled kernels could not be built."""


def sources(source_dir: Path = SOURCE_DIR) -> list[Path]:
    return sorted(p for p in source_dir.iterdir() if p.suffix in (".c", ".h"))


def source_hash(source_dir: Path = SOURCE_DIR) -> str:
    h = hashlib.sha256()
    for p in sources(source_dir):
        h.update(p.name.encode() + b"\0" + p.read_bytes() + b"\0")
    h.update(" ".join(FLAGS).encode())
    return h.hexdigest()[:16]


def library_suffix(platform: str | None = None) -> str:
    """The shared library's file suffix on ``platform`` (a ``sys.platform`` value; default this one)."""
    platform = sys.platform if platform is None else platform
    if platform.startswith(("win32", "cygwin", "msys")):
        return ".dll"
    if platform == "darwin":
        return ".dylib"
    return ".so"


def library_name(digest: str, platform: str | None = None) -> str:
    """``_libshoulder-<digest>`` with the platform's suffix (:func:`library_suffix`)."""
    return f"_libshoulder-{digest}{library_suffix(platform)}"


def bindings_name(digest: str) -> str:
    """The file name of the cffi bindings of the library ``library_name(digest)``."""
    return f"_libshoulder-{digest}{BINDINGS_SUFFIX}"


def wheel_platform_tag() -> str:
    """The wheel tag of a library that does not use the Python C API: ``py3-none-<platform>``."""
    return "py3-none-" + sysconfig.get_platform().replace("-", "_").replace(".", "_")


def header_cdef(header: Path | str | None = None) -> str:
    """The C declarations of ``shoulder.h`` as cffi's ``cdef`` takes them.

    Comments are removed and every preprocessor line is dropped except ``#define NAME <integer>``
    (which cdef turns into an integer constant); include guards, includes and ``M_PI`` go.
    """
    text = Path(header or SOURCE_DIR / HEADER).read_text()
    text = re.sub(r"/\*.*?\*/", " ", text, flags=re.S)
    text = re.sub(r"//[^\n]*", "", text)
    keep = []
    for line in text.splitlines():
        stripped = line.strip()
        if stripped.startswith("#") and not re.fullmatch(r"#\s*define\s+\w+\s+-?\d+", stripped):
            continue
        keep.append(line.rstrip())
    return "\n".join(keep)


def compiler() -> str:
    cc = os.environ.get("CC") or (sysconfig.get_config_var("CC") or "cc").split()[0]
    if shutil.which(cc) is None:
        for fallback in ("cc", "gcc", "clang"):
            if shutil.which(fallback):
                return fallback
        raise BuildError(
            "shoulder builds its compiled kernels once, with a C compiler (gcc or clang), and none was found "
            f"(tried {cc!r}, cc, gcc, clang): install one (Debian: apt install gcc; macOS: xcode-select --install; "
            "Windows: MinGW-w64 gcc, which exports the kernels' functions) or install shoulder from a binary wheel"
        )
    return cc


def _replace_atomically(target: Path, write) -> None:
    """``write(tmp)`` into a temporary file beside ``target``, then rename it into place."""
    fd, tmp = tempfile.mkstemp(prefix=".build-", suffix=target.suffix, dir=target.parent)
    os.close(fd)
    try:
        write(tmp)
        os.replace(tmp, target)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def write_bindings(dest_dir: Path, source_dir: Path = SOURCE_DIR) -> Path:
    """Generate the cffi bindings of the library of these sources into ``dest_dir`` (already there: no work)."""
    target = Path(dest_dir) / bindings_name(source_hash(source_dir))
    if target.exists():
        return target
    try:
        import cffi
    except ImportError as err:
        raise BuildError(f"shoulder's kernels are loaded with cffi, which is not installed ({err}): pip install cffi") from None
    ffi = cffi.FFI()
    try:
        ffi.cdef(header_cdef(source_dir / HEADER))
    except (cffi.CDefError, cffi.FFIError) as err:
        raise BuildError(f"{source_dir / HEADER}: cffi cannot read this declaration: {err}") from None
    ffi.set_source("shoulder._native_bindings", None)  # None: ABI mode, no C extension is compiled
    target.parent.mkdir(parents=True, exist_ok=True)

    def emit(tmp):
        with contextlib.redirect_stdout(io.StringIO()):  # cffi prints "generating <file>"
            ffi.emit_python_code(tmp)

    _replace_atomically(target, emit)
    return target


def build(dest_dir: Path, source_dir: Path = SOURCE_DIR) -> Path:
    """Compile the kernels into ``dest_dir`` and write their bindings; returns the library's path (already there: no work)."""
    digest = source_hash(source_dir)
    target = Path(dest_dir) / library_name(digest)
    if not target.exists():
        target.parent.mkdir(parents=True, exist_ok=True)
        c_files = [str(p) for p in sources(source_dir) if p.suffix == ".c"]

        def compile_to(tmp):
            cmd = [compiler(), *FLAGS, f'-DSH_SOURCE_HASH="{digest}"', "-o", tmp, *c_files, "-lm"]
            proc = subprocess.run(cmd, capture_output=True, text=True)
            if proc.returncode != 0:
                raise BuildError(f"building shoulder's kernels failed:\n$ {' '.join(cmd)}\n{proc.stderr.strip()}")

        _replace_atomically(target, compile_to)
    bindings = write_bindings(dest_dir, source_dir)
    for old in target.parent.glob("_libshoulder-*"):  # the library and bindings of older sources
        if old not in (target, bindings):
            try:
                old.unlink()
            except OSError:
                pass
    return target
