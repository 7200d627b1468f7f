"""The compiled kernels: muscle-path wrapping and assembly, Hill forces and cartilage pressure, in C.

:mod:`shoulder.kernels.wrapping` holds the numpy reference of each wrap, written to be read;
this module runs the same algorithms compiled (``shoulder/kernels/csrc``), for the hot path of
:mod:`shoulder.muscles`. The tests run every wrap case against both and require them
to agree: to rounding for the closed forms, to the Newton tolerance for the ellipsoid.
Likewise the Hill forces of :func:`shoulder.muscles.hill.force_parts` (``hill.c``: the reference is the
curve functions of :mod:`shoulder.muscles.hill`), and the elastic foundation of :mod:`shoulder.joint.cartilage`
and its force match (``pressure.c``: the reference is ``shoulder.analysis.pressure._evaluate`` / ``_newton``).

Building and loading. The library is built once per version of the sources: by the wheel build, or,
in a source checkout, on first use (about a second, with the system's C compiler), into the package
folder or, where that is read-only, into ``~/.cache/shoulder`` (:mod:`shoulder.kernels.build`). Its C
interface is declared once, in ``csrc/shoulder.h``: cffi's ABI mode reads it (through bindings
generated from the header beside the library) and checks every call's argument types, and the
header's constants (``SH_*``) are read from it, not copied here.

Fallback. When the library cannot be built or loaded (no C compiler, a library for another
platform) or ``SHOULDER_NO_NATIVE=1`` is set when it is first needed, :func:`available` is False,
one :class:`~shoulder.errors.NativeFallbackWarning` says so, and every user of the kernels runs
their numpy twins instead: the same results to the tolerances the tests check, slower.
"""

from __future__ import annotations

import importlib.util
import os
import threading
import warnings
from pathlib import Path
from typing import NamedTuple

import numpy as np

from shoulder.kernels import build as _build_native
from shoulder.kernels import wrapping
from shoulder.errors import NativeFallbackWarning
from shoulder.kernels.ellipsoid_wrap import EllipsoidState
from shoulder.kernels.wrap_common import SURFACE_TOL, WrapResult, _per_row, _rows, _sides

__all__ = [
    "available", "library", "wrap_sphere", "wrap_cylinder", "wrap_ellipsoid", "HillKernel", "hill_constants",
    "PressureMesh", "PressureMatch", "PressureMatcher", "pressure_evaluate", "pressure_match", "pressure_summary",
]  # fmt: skip

_HERE = Path(__file__).resolve().parent
HIDE_VARIABLE = "SHOULDER_NO_NATIVE"
"""Set this environment variable to 1 to run the numpy twins although the library could be loaded."""


class _Loaded(NamedTuple):
    ffi: object  # the cffi FFI of shoulder.h
    lib: object  # the library, opened by ffi.dlopen
    path: Path


_STATE: _Loaded | str | None = None  # the loaded library, or why it could not be loaded (None: not tried yet)
_LOCK = threading.Lock()
_ffi = _lib = None  # _STATE's ffi and lib, for the calls


def _cache_dir() -> Path:
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "shoulder"


def _writable_folder() -> Path:
    return _HERE if os.access(_HERE, os.W_OK) else _cache_dir()


def _locate() -> tuple[Path, Path]:
    """The library of these sources and its cffi bindings: found beside the package or in the cache, else built."""
    suffix = _build_native.library_suffix()
    if _build_native.SOURCE_DIR.is_dir() and _build_native.sources():
        digest = _build_native.source_hash()
        name, bindings = _build_native.library_name(digest), _build_native.bindings_name(digest)
        folders = (_HERE, _cache_dir())
        lib = next((f / name for f in folders if (f / name).exists()), None)
        if lib is None:
            lib = _build_native.build(_writable_folder())
        found = next((f / bindings for f in folders if (f / bindings).exists()), None)
        return lib, found or _build_native.write_bindings(_writable_folder())
    found = sorted(_HERE.glob(f"_libshoulder-*{suffix}"))
    if len(found) != 1:
        raise ImportError(f"{_HERE}: expected one compiled kernel library _libshoulder-*{suffix}, found {len(found)}; reinstall shoulder")
    bindings = found[0].with_name(found[0].name[: -len(suffix)] + _build_native.BINDINGS_SUFFIX)
    if not bindings.exists():
        raise ImportError(f"{bindings}: the kernels' cffi bindings are missing; reinstall shoulder")
    return found[0], bindings


def _open(lib_path: Path, bindings_path: Path) -> _Loaded:
    spec = importlib.util.spec_from_file_location("shoulder._native_bindings", bindings_path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)  # defines module.ffi, the interface of shoulder.h (no header parsing)
    ffi = module.ffi
    lib = ffi.dlopen(str(lib_path))
    try:
        digest = ffi.string(lib.sh_source_hash()).decode()
    except (AttributeError, ffi.error) as err:  # a library that does not export its functions (e.g. clang on Windows)
        raise ImportError(f"{lib_path}: {err}") from None
    if digest not in lib_path.name:
        raise ImportError(f"{lib_path}: built from sources {digest}, not those its name says; delete it to rebuild")
    return _Loaded(ffi, lib, lib_path)


FALLBACK_MESSAGE = (
    "shoulder's compiled kernels are not available ({reason}), so the numpy twins of the muscle paths, Hill forces and "
    "cartilage pressure run instead: the same results (to the tolerances the tests hold them to), but the muscle paths "
    "of a pose take 50-100 times longer (milliseconds, not tens of microseconds) and a load-sharing solve 5-10 times "
    "longer. To get the kernels back, install "
    "a C compiler (gcc or clang; Debian: apt install gcc; macOS: xcode-select --install; Windows: MinGW-w64 gcc) "
    "and reinstall shoulder, or install a binary wheel; unset " + HIDE_VARIABLE + " if it is set."
)


def _load() -> _Loaded | str:
    """The loaded library, or the reason it cannot be loaded (then warned once per process)."""
    global _STATE, _ffi, _lib
    if _STATE is not None:
        return _STATE
    with _LOCK:
        if _STATE is not None:
            return _STATE
        if os.environ.get(HIDE_VARIABLE, "").strip() not in ("", "0"):
            reason = f"{HIDE_VARIABLE}={os.environ[HIDE_VARIABLE]} is set"
        else:
            try:
                loaded = _open(*_locate())
                _ffi, _lib = loaded.ffi, loaded.lib
                _publish(_lib)
                _STATE = loaded
                return _STATE
            except (_build_native.BuildError, OSError, ImportError) as err:
                reason = str(err)  # (a failed build's message ends with the compiler's)
        _STATE = reason
    warnings.warn(FALLBACK_MESSAGE.format(reason=reason), NativeFallbackWarning, stacklevel=3)
    return reason


def available() -> bool:
    """Whether the compiled kernels can run (loading, or building, them on the first call).

    False after one :class:`~shoulder.errors.NativeFallbackWarning` when they cannot, or when the environment
    variable ``SHOULDER_NO_NATIVE`` is set (to anything but 0) at the first call.
    """
    return not isinstance(_load(), str)


def library():
    """The loaded kernel library (a cffi library of ``shoulder.h``; built first if this source version has none).

    Raises
    ------
    ImportError
        When the library cannot be built or loaded (the reason is in the message; see :func:`available`).
    """
    state = _load()
    if isinstance(state, str):
        raise ImportError(f"shoulder's compiled kernels are not available: {state}")
    return state.lib


def library_hash() -> str:
    """The source hash the loaded library was built from (``sh_source_hash``)."""
    lib = library()
    return _ffi.string(lib.sh_source_hash()).decode()


# The header's constants, made module attributes when the library loads (_publish; before, __getattr__ loads it).
MAX_BODIES: int  # SH_MAX_BODIES, the most bodies sh_paths takes
PRESSURE_BLOCK: int  # SH_PRESSURE_BLOCK, nodes per pruning ball
PRESSURE_CONVERGED: int  # SH_PRESSURE_*, the outcomes of pressure_match
PRESSURE_STRAIN: int
PRESSURE_STALLED: int
LAWS: dict[str, int]  # SH_LAW_*, the kernel codes of the layer laws by the value of shoulder.analysis.pressure.LayerLaw

_CONSTANTS = {
    "MAX_BODIES": "SH_MAX_BODIES", "PRESSURE_BLOCK": "SH_PRESSURE_BLOCK", "PRESSURE_CONVERGED": "SH_PRESSURE_CONVERGED",
    "PRESSURE_STRAIN": "SH_PRESSURE_STRAIN", "PRESSURE_STALLED": "SH_PRESSURE_STALLED",
}  # fmt: skip


def _publish(lib) -> None:
    """Make the header's constants module attributes (on loading): MAX_BODIES, PRESSURE_*, LAWS."""
    values = {name: getattr(lib, c_name) for name, c_name in _CONSTANTS.items()}
    values["LAWS"] = {"linear": lib.SH_LAW_LINEAR, "neo-Hookean": lib.SH_LAW_NEO_HOOKEAN, "exponential": lib.SH_LAW_EXPONENTIAL}
    globals().update(values)


def __getattr__(name):
    """The header's constants before the library is loaded (PEP 562): loading it makes them attributes."""
    if name in _CONSTANTS or name == "LAWS":
        library()
        return globals()[name]
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


_CDECL = {np.dtype(np.float64): "double[]", np.dtype(np.int64): "int64_t[]", np.dtype(np.uint8): "uint8_t[]"}


def _ptr(a: np.ndarray):
    """A C pointer to the data of a C-contiguous float64, int64 or uint8 array (it keeps the array alive)."""
    return _ffi.from_buffer(_CDECL[a.dtype], a)


def _outputs(n):
    return np.empty(n), np.empty((n, 3)), np.empty((n, 3)), np.empty(n), np.empty(n, np.uint8), np.empty(n, np.uint8)


def _result(length, t1, t2, arc, wraps, inside, state=None) -> WrapResult:
    return WrapResult(length=length, t1=t1, t2=t2, arc=arc, wraps=wraps.astype(bool), inside=inside.astype(bool), state=state)


def _closed_form(name, p, s, radius, side_axis, side_sign, surface_tol, axes):
    p, s = _rows(p, s)
    n = len(p)
    r = np.ascontiguousarray(_per_row(radius, n, "radius"))
    axis, sign = _sides(side_axis, side_sign, n, axes)
    axis = np.ascontiguousarray(axis, np.int64)
    sign = np.ascontiguousarray(sign, float)
    p, s = np.ascontiguousarray(p), np.ascontiguousarray(s)
    out = _outputs(n)
    getattr(_lib, name)(n, _ptr(p), _ptr(s), _ptr(r), _ptr(axis), _ptr(sign), float(surface_tol), *map(_ptr, out))
    return _result(*out)


def wrap_sphere(p, s, radius, *, side_axis=None, side_sign=None, surface_tol=SURFACE_TOL) -> WrapResult:
    """Compiled :func:`shoulder.kernels.wrapping.wrap_sphere` (same arguments, same result; that function when not :func:`available`)."""
    if not available():
        return wrapping.wrap_sphere(p, s, radius, side_axis=side_axis, side_sign=side_sign, surface_tol=surface_tol)
    return _closed_form("sh_wrap_sphere", p, s, radius, side_axis, side_sign, surface_tol, (0, 1, 2))


def wrap_cylinder(p, s, radius, *, side_axis=None, side_sign=None, surface_tol=SURFACE_TOL) -> WrapResult:
    """Compiled :func:`shoulder.kernels.wrapping.wrap_cylinder` (same arguments, same result; that function when not :func:`available`)."""
    if not available():
        return wrapping.wrap_cylinder(p, s, radius, side_axis=side_axis, side_sign=side_sign, surface_tol=surface_tol)
    return _closed_form("sh_wrap_cylinder", p, s, radius, side_axis, side_sign, surface_tol, (0, 1))


def wrap_ellipsoid(p, s, radii, *, tol=1e-10, surface_tol=SURFACE_TOL, n_nodes=9, max_iter=40, initial=None) -> WrapResult:
    """Compiled :func:`shoulder.kernels.wrapping.wrap_ellipsoid` (same arguments; agrees to ``tol``; that function when not :func:`available`).

    The compiled solver takes at most ``SH_MAX_NODES`` (32) nodes.
    """
    if not available():
        return wrapping.wrap_ellipsoid(p, s, radii, tol=tol, surface_tol=surface_tol, n_nodes=n_nodes, max_iter=max_iter, initial=initial)
    p, s = _rows(p, s)
    n = len(p)
    a = np.ascontiguousarray(_per_row(radii, n, "radii", width=3))
    if not 3 <= n_nodes <= _lib.SH_MAX_NODES:
        raise ValueError(f"n_nodes must be between 3 and {_lib.SH_MAX_NODES}; got {n_nodes}")
    if initial is not None and initial.z.shape != (n, n_nodes):
        raise ValueError(f"initial is the state of {initial.z.shape[0]} rows and {initial.z.shape[1]} nodes; this call has {n} rows and {n_nodes} nodes")
    z = np.full((n, n_nodes), np.nan) if initial is None else np.array(initial.z, float)
    hinv = np.full((n, n_nodes, n_nodes), np.nan) if initial is None else np.array(initial.hinv, float)
    p, s = np.ascontiguousarray(p), np.ascontiguousarray(s)
    out = _outputs(n)
    _lib.sh_wrap_ellipsoid(n, _ptr(p), _ptr(s), _ptr(a), float(tol), float(surface_tol), int(n_nodes), int(max_iter), _ptr(z), _ptr(hinv), *map(_ptr, out))
    return _result(*out, state=EllipsoidState(z, hinv))


# ----------------------------------------------------------------------------- paths


OBSTACLE_ORDER = ("sphere", "cylinder", "ellipsoid")
"""The order of the obstacle blocks in the kernel (shoulder.h)."""

ELLIPSOID_NODES = 9
ELLIPSOID_TOL_M = 1e-10
ELLIPSOID_MAX_ITER = 40


class PathKernel:
    """The compiled description of a muscle set's paths (``sh_path_model``): constant, one per :class:`~shoulder.muscles.paths.MuscleSet`."""

    def __init__(self, muscle_set):
        ms = muscle_set
        lib = library()
        self.n_bodies, self.n_points = len(ms.bodies), len(ms.point_body)
        self.n_segments, self.n_bundles = len(ms.segment_start), ms.n_bundles
        if self.n_bodies > lib.SH_MAX_BODIES:
            raise ValueError(f"the compiled paths handle at most {lib.SH_MAX_BODIES} bodies; this muscle set has {self.n_bodies}")
        keep = self._keep = []  # the arrays the struct points into (each pointer holds its array)

        def arr(a, dtype=float):
            pointer = _ptr(np.ascontiguousarray(a, dtype))
            keep.append(pointer)
            return pointer

        c = self.struct = _ffi.new("sh_path_model *")
        c.n_bodies, c.n_points, c.n_segments, c.n_bundles = self.n_bodies, self.n_points, self.n_segments, self.n_bundles
        c.point_body, c.point_local = arr(ms.point_body, np.int64), arr(ms.point_local)
        c.segment_start, c.segment_bundle = arr(ms.segment_start, np.int64), arr(ms.segment_bundle, np.int64)
        self.n_rows = []
        for o, kind in enumerate(OBSTACLE_ORDER):
            rows = ms.obstacles[kind]
            k = len(rows.segment)
            self.n_rows.append(k)
            c.n_rows[o] = k
            c.row_segment[o], c.row_body[o] = arr(rows.segment, np.int64), arr(rows.body, np.int64)
            c.row_rotation[o], c.row_translation[o] = arr(rows.rotation.reshape(k, 3, 3)), arr(rows.translation.reshape(k, 3))
            c.row_size[o] = arr(rows.size)
            c.row_side_axis[o], c.row_side_sign[o] = arr(rows.side_axis, np.int64), arr(rows.side_sign, float)
        c.surface_tol, c.ellipsoid_tol = SURFACE_TOL, ELLIPSOID_TOL_M
        c.ellipsoid_nodes, c.ellipsoid_max_iter = ELLIPSOID_NODES, ELLIPSOID_MAX_ITER
        self.function = lib.sh_paths


class PathWorkspace:
    """Buffers of one evaluation of every path (``sh_path_out``), and the ellipsoid's warm start: one per workspace.

    ``evaluate`` overwrites the arrays in place; callers copy what they keep.
    """

    def __init__(self, kernel: PathKernel):
        self.kernel = kernel
        k = kernel.n_rows
        self.body_H = np.zeros((kernel.n_bodies, 4, 4))  # world placements, homogeneous
        self.points = np.zeros((kernel.n_points, 3))
        self.segment_length = np.zeros(kernel.n_segments)
        self.length = np.zeros(kernel.n_bundles)
        self.tangents = {kind: np.zeros((n, 2, 3)) for kind, n in zip(OBSTACLE_ORDER, k)}
        self.wraps = {kind: np.zeros(n, np.uint8) for kind, n in zip(OBSTACLE_ORDER, k)}
        self.inside = {kind: np.zeros(n, np.uint8) for kind, n in zip(OBSTACLE_ORDER, k)}
        self.ellipsoid_z = np.full((k[2], ELLIPSOID_NODES), np.nan)
        self.ellipsoid_hinv = np.full((k[2], ELLIPSOID_NODES, ELLIPSOID_NODES), np.nan)
        self.work = np.zeros(14 * sum(k) + kernel.n_segments)
        self.W = np.zeros((kernel.n_bundles, kernel.n_bodies, 6))
        keep = self._keep = []

        def arr(a):
            keep.append(_ptr(a))
            return keep[-1]

        c = self.struct = _ffi.new("sh_path_out *")
        c.points, c.segment_length, c.length = arr(self.points), arr(self.segment_length), arr(self.length)
        for o, kind in enumerate(OBSTACLE_ORDER):
            c.tangents[o], c.wraps[o], c.inside[o] = arr(self.tangents[kind]), arr(self.wraps[kind]), arr(self.inside[kind])
        c.ellipsoid_z, c.ellipsoid_hinv = arr(self.ellipsoid_z), arr(self.ellipsoid_hinv)
        c.work = arr(self.work)
        self._W, self._null = arr(self.W), _ffi.NULL
        self._args = (kernel.struct, arr(self.body_H), c)

    def evaluate(self, *, lines: bool) -> int:
        """All paths at the placements in ``body_H``; with ``lines`` also W. Returns the ellipsoid rows not converged."""
        self.struct.W = self._W if lines else self._null
        return self.kernel.function(*self._args)


# ----------------------------------------------------------------------------- Hill forces


def hill_constants(**values: float) -> np.ndarray:
    """The Hill curves' constants in the kernel's order: ``values`` by the names of the header's ``SH_HILL_*``.

    ``ACTIVE_WIDTH=…, ACTIVE_CLIP=…, …``: every name of the enum, none else (each is checked against the header).
    """
    lib = library()
    c = np.full(lib.SH_HILL_N_CONSTANTS, np.nan)
    for name, value in values.items():
        index = getattr(lib, f"SH_HILL_{name}", None)
        if index is None:
            raise ValueError(f"shoulder.h declares no Hill constant SH_HILL_{name}")
        c[index] = value
    if np.isnan(c).any():
        raise ValueError(f"the Hill constants at the header's positions {np.flatnonzero(np.isnan(c)).tolist()} were not given")
    return c


class HillKernel:
    """:func:`shoulder.muscles.hill.force_parts` of one set of Hill parameters, compiled (``sh_hill_force_parts``).

    ``constants`` are the curves' constants in the order of the header's ``SH_HILL_*`` (:func:`hill_constants`).
    """

    def __init__(self, fibre_scale, velocity_scale, f0_along, slack, constants):
        self._arrays = [np.ascontiguousarray(a, float) for a in (fibre_scale, velocity_scale, f0_along, slack, constants)]
        self.nb = self._arrays[0].size
        lib = library()
        if self._arrays[4].shape != (lib.SH_HILL_N_CONSTANTS,):
            raise ValueError(f"constants must be ({lib.SH_HILL_N_CONSTANTS},), in the order of SH_HILL_*; got {self._arrays[4].shape}")
        self._pointers = tuple(_ptr(a) for a in self._arrays)
        self._function = lib.sh_hill_force_parts
        self._buffer = _ffi.from_buffer

    def __call__(self, length_m: np.ndarray, velocity_m_s: np.ndarray):
        """(active, passive) of float arrays (..., nb) of one shape, or None when an entry is not finite."""
        L = np.ascontiguousarray(length_m, float)
        V = np.ascontiguousarray(velocity_m_s, float)
        if L.shape != V.shape or L.shape[-1:] != (self.nb,):
            raise ValueError(f"lengths {L.shape} and velocities {V.shape}: need one shape (..., {self.nb})")
        active, passive = np.empty_like(L), np.empty_like(L)
        b = self._buffer
        bad = self._function(L.size // self.nb, self.nb, *self._pointers, b("double[]", L), b("double[]", V),
                             b("double[]", active), b("double[]", passive))  # fmt: skip
        return None if bad else (active, passive)


# ----------------------------------------------------------------------------- cartilage pressure

class PressureMesh:
    """A cap mesh's nodes as the pressure kernels take them: constant, one per mesh (safe to share between threads).

    Parameters
    ----------
    points_m, normals : (m, 3)
        Node positions from O and their unit normals (kept transposed, one row per coordinate).
    areas_m2 : (m,)
    outer : (m,) bool
        The nodes of the outermost ring (for the summary's edge flag).
    """

    def __init__(self, points_m, normals, areas_m2, outer):
        points, normals = np.asarray(points_m, float), np.asarray(normals, float)
        if points.ndim != 2 or points.shape[1] != 3 or normals.shape != points.shape:
            raise ValueError(f"points_m and normals must both be (m, 3); got {points.shape} and {normals.shape}")
        m = len(points)
        areas, outer = np.asarray(areas_m2, float), np.asarray(outer, bool)
        if areas.shape != (m,) or outer.shape != (m,):
            raise ValueError(f"areas_m2 and outer must be ({m},); got {areas.shape} and {outer.shape}")
        self.m = m
        self.xyz = np.ascontiguousarray(points.T)
        self.uvw = np.ascontiguousarray(normals.T)
        self.areas = np.ascontiguousarray(areas)
        self.outer = np.ascontiguousarray(outer, np.uint8)
        lib = library()
        block = lib.SH_PRESSURE_BLOCK
        self.balls = np.zeros(((m + block - 1) // block, 4))  # the pruning balls: centre, radius
        lib.sh_pressure_balls(m, _ptr(self.xyz), _ptr(self.balls))
        self._nodes = (m, _ptr(self.xyz), _ptr(self.uvw), _ptr(self.areas), _ptr(self.balls))
        self._summary_nodes = (m, _ptr(self.xyz), _ptr(self.areas), _ptr(self.outer))
        self._match_fn, self._summary_fn = lib.sh_pressure_match, lib.sh_pressure_summary


def _law_args(law, k1, k2) -> tuple[int, float, float]:
    if law not in LAWS.values():
        raise ValueError(f"law must be one of the codes {sorted(LAWS.values())} ({', '.join(LAWS)}); got {law!r}")
    return int(law), float(k1), float(k2)


def _no_memory(status):
    if status < 0:
        raise MemoryError("the pressure kernel could not allocate its scratch")


def pressure_evaluate(mesh: PressureMesh, head_radius_m, thickness_m, law, k1, k2, H):
    """Compiled :func:`shoulder.analysis.pressure._evaluate`: pressure (m,), force (3,) and ∂force/∂H (3, 3) at H (3,).

    ``law`` is a code of :data:`LAWS`, with ``k1, k2``: M (linear), C10 (neo-Hookean), or α and β (exponential).
    """
    H = np.ascontiguousarray(H, float)
    if H.shape != (3,):
        raise ValueError(f"H must be (3,); got {H.shape}")
    p, force, J = np.empty(mesh.m), np.empty(3), np.empty((3, 3))
    status = library().sh_pressure_evaluate(*mesh._nodes, float(head_radius_m), float(thickness_m), *_law_args(law, k1, k2), _ptr(H), _ptr(p), _ptr(force), _ptr(J))
    _no_memory(status)
    return p, force, J


class PressureMatch(NamedTuple):
    """What :func:`pressure_match` returns."""

    status: int  # PRESSURE_CONVERGED, PRESSURE_STRAIN or PRESSURE_STALLED
    H: np.ndarray  # (3,) the last iterate
    iterations: int  # Newton iterations when converged, else 0
    p: np.ndarray  # (m,) its pressure when converged, else zeros
    force: np.ndarray  # (3,) its force
    summary: tuple | None  # with summary=True and converged: pressure_summary(mesh, p)


# A match's buffer (doubles): F, H, force, the iteration count (an int64), the summary, then p.
_F, _H, _FORCE, _IT, _SUM, _P0 = 0, 3, 6, 9, 10, 17


class PressureMatcher:
    """The compiled force match for one mesh, layer law, head and tolerance: ``matcher(F)`` per force.

    Holds one buffer for its calls, so one matcher serves one thread; :func:`pressure_match` makes one per call.
    """

    def __init__(self, mesh: PressureMesh, head_radius_m, thickness_m, law, k1, k2, clearance_m, tolerance, max_iterations):
        library()
        law, k1, k2 = _law_args(law, k1, k2)
        self.mesh = mesh
        self._buf = np.zeros(_P0 + mesh.m)
        a = self._address = _ptr(self._buf)  # double[]: a + i points at buf[i]
        self._call = (
            mesh._match_fn, (*mesh._nodes, float(head_radius_m), float(thickness_m), law, k1, k2, float(clearance_m), a),
            (float(tolerance), int(max_iterations), a + _H, _ffi.cast("int64_t *", a + _IT), a + _P0, a + _FORCE),
        )  # fmt: skip
        self._summary_out = (a + _P0, a + _SUM)

    def __call__(self, F, *, summary=False) -> PressureMatch:
        """The match of F (3,): non-zero, pointing into the cap (−F/|F| inside the rim), the clearance positive.

        ``summary`` adds :func:`pressure_summary` of a matched pressure.
        """
        buf = self._buf
        buf[_F:_F + 3] = F
        fn, head, tail = self._call
        status = fn(*head, *tail)
        _no_memory(status)
        if status != PRESSURE_CONVERGED:
            return PressureMatch(int(status), buf[_H:_H + 3].copy(), 0, np.zeros(self.mesh.m), buf[_FORCE:_FORCE + 3].copy(), None)
        sums = None
        if summary:
            self.mesh._summary_fn(*self.mesh._summary_nodes, *self._summary_out)
            sums = _sums(buf[_SUM:_SUM + 7])
        iterations = int(buf[_IT:_IT + 1].view(np.int64)[0])
        return PressureMatch(int(status), buf[_H:_H + 3].copy(), iterations, buf[_P0:].copy(), buf[_FORCE:_FORCE + 3].copy(), sums)


def pressure_match(mesh: PressureMesh, head_radius_m, thickness_m, law, k1, k2, clearance_m, F, tolerance, max_iterations, *, summary=False) -> PressureMatch:
    """Compiled force match of :func:`shoulder.analysis.pressure.contact_pressure` (``force_N=F``), after its off-cap check.

    F (3,) must be non-zero and point into the cap (−F/|F| inside the rim), and ``clearance_m`` (the cap's
    radius less the head's) positive. ``summary`` adds :func:`pressure_summary` of a matched pressure.
    """
    F = np.asarray(F, float)
    if F.shape != (3,):
        raise ValueError(f"F must be (3,); got {F.shape}")
    return PressureMatcher(mesh, head_radius_m, thickness_m, law, k1, k2, clearance_m, tolerance, max_iterations)(F, summary=summary)


def _sums(out) -> tuple:
    return float(out[0]), out[1:4].copy(), float(out[4]), float(out[5]), bool(out[6])


def pressure_summary(mesh: PressureMesh, p) -> tuple:
    """The sums of :func:`shoulder.analysis.pressure._record` for the pressure p (m,): (Σ p A, Σ p A x (3,), peak, loaded area, edge loaded)."""
    p = np.ascontiguousarray(p, float)
    if p.shape != (mesh.m,):
        raise ValueError(f"p must be ({mesh.m},); got {p.shape}")
    out = np.empty(7)
    mesh._summary_fn(*mesh._summary_nodes, _ptr(p), _ptr(out))
    return _sums(out)
