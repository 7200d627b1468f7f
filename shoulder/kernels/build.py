"""Build the compiled kernels in ``shoulder/kernels/csrc`` into one shared library (standard library only).

Used at install time by ``hatch_build.py`` (so a wheel carries the library) and at run
time by :mod:`shoulder.kernels.native` (a source checkout builds it on first use). The library's
file name carries a hash of the sources, so a changed source is never served by a stale
library, and a new build goes to a temporary file renamed into place, so concurrent
processes never load a half-written one.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import sysconfig
import tempfile
from pathlib import Path

SOURCE_DIR = Path(__file__).resolve().parent / "csrc"
FLAGS = ("-O2", "-std=c11", "-fPIC", "-shared", "-ffp-contract=off", "-Wall", "-Wextra")


def sources(source_dir: Path = SOURCE_DIR) -> list[Path]:
    return sorted(p for p in source_dir.iterdir() if p.suffix in (".c", ".h"))


def source_hash(source_dir: Path = SOURCE_DIR) -> str:
    h = hashlib.sha256()
    for p in sources(source_dir):
        h.update(p.name.encode() + b"\0" + p.read_bytes() + b"\0")
    h.update(" ".join(FLAGS).encode())
    return h.hexdigest()[:16]


def library_name(digest: str) -> str:
    return f"_libshoulder-{digest}.so"


def compiler() -> str:
    cc = os.environ.get("CC") or (sysconfig.get_config_var("CC") or "cc").split()[0]
    if shutil.which(cc) is None:
        for fallback in ("cc", "gcc", "clang"):
            if shutil.which(fallback):
                return fallback
        raise BuildError(
            "shoulder builds its compiled kernels once, with a C compiler, and none was found "
            f"(tried {cc!r}, cc, gcc, clang): install one (Debian: apt install gcc) or install shoulder from a wheel"
        )
    return cc


class BuildError(RuntimeError):
    """The compiled kernels could not be built."""


def build(dest_dir: Path, source_dir: Path = SOURCE_DIR) -> Path:
    """Compile the kernels into ``dest_dir``; returns the library's path (already there: no work)."""
    digest = source_hash(source_dir)
    target = Path(dest_dir) / library_name(digest)
    if target.exists():
        return target
    target.parent.mkdir(parents=True, exist_ok=True)
    c_files = [str(p) for p in sources(source_dir) if p.suffix == ".c"]
    fd, tmp = tempfile.mkstemp(prefix=".build-", suffix=".so", dir=target.parent)
    os.close(fd)
    cmd = [compiler(), *FLAGS, f'-DSH_SOURCE_HASH="{digest}"', "-o", tmp, *c_files, "-lm"]
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True)
        if proc.returncode != 0:
            raise BuildError(f"building shoulder's kernels failed:\n$ {' '.join(cmd)}\n{proc.stderr.strip()}")
        os.replace(tmp, target)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    for old in target.parent.glob("_libshoulder-*.so"):  # libraries of older sources
        if old != target:
            try:
                old.unlink()
            except OSError:
                pass
    return target
