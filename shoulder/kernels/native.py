"""The compiled kernels: muscle-path wrapping and assembly, Hill forces and cartilage pressure, in C.

:mod:`shoulder.kernels.wrapping` holds the numpy reference of each wrap, written to be read;
this module runs the same algorithms compiled (``shoulder/kernels/csrc``), for the hot path of
:mod:`shoulder.muscles`. The tests run every wrap case against both and require them
to agree: to rounding for the closed forms, to the Newton tolerance for the ellipsoid.
Likewise the Hill forces of :func:`shoulder.muscles.hill.force_parts` (``hill.c``: the reference is the
curve functions of :mod:`shoulder.muscles.hill`), and the elastic foundation of :mod:`shoulder.analysis.pressure`
and its force match (``pressure.c``: the reference is ``shoulder.analysis.pressure._evaluate`` / ``_newton``).

The library is built once per version of the sources: by the wheel build, or, in a
source checkout, on first use (about a second, with the system's C compiler), into
the package folder or, where that is read-only, into ``~/.cache/shoulder``.
"""

from __future__ import annotations

import ctypes
import os
from pathlib import Path
from typing import NamedTuple

import numpy as np

from shoulder.kernels import build as _build_native
from shoulder.kernels.wrapping import (
    SURFACE_TOL,
    EllipsoidState,
    WrapResult,
    _per_row,
    _rows,
    _sides,
)

__all__ = [
    "library", "wrap_sphere", "wrap_cylinder", "wrap_ellipsoid", "HillKernel",
    "PressureMesh", "PressureMatch", "PressureMatcher", "pressure_evaluate", "pressure_match", "pressure_summary",
]  # fmt: skip

_HERE = Path(__file__).resolve().parent
_LIB = None

_P = ctypes.c_void_p
_I = ctypes.c_int64
_D = ctypes.c_double
_SIGNATURES = {
    "sh_source_hash": ((), ctypes.c_char_p),
    "sh_wrap_sphere": ((_I, _P, _P, _P, _P, _P, _D, _P, _P, _P, _P, _P, _P), None),
    "sh_wrap_cylinder": ((_I, _P, _P, _P, _P, _P, _D, _P, _P, _P, _P, _P, _P), None),
    "sh_wrap_ellipsoid": ((_I, _P, _P, _P, _D, _D, _I, _I, _P, _P, _P, _P, _P, _P, _P, _P), _I),
    "sh_paths": ((_P, _P, _P), _I),
    "sh_hill_force_parts": ((_I, _I, _P, _P, _P, _P, _P, _P, _P, _P, _P), _I),
    "sh_pressure_balls": ((_I, _P, _P), None),
    "sh_pressure_evaluate": ((_I, _P, _P, _P, _P, _D, _D, _I, _D, _D, _P, _P, _P, _P), _I),
    "sh_pressure_match": ((_I, _P, _P, _P, _P, _D, _D, _I, _D, _D, _D, _P, _D, _I, _P, _P, _P, _P), _I),
    "sh_pressure_summary": ((_I, _P, _P, _P, _P, _P), None),
}


def _cache_dir() -> Path:
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "shoulder"


def _locate() -> Path:
    if _build_native.SOURCE_DIR.is_dir() and _build_native.sources():
        name = _build_native.library_name(_build_native.source_hash())
        for folder in (_HERE, _cache_dir()):
            if (folder / name).exists():
                return folder / name
        dest = _HERE if os.access(_HERE, os.W_OK) else _cache_dir()
        return _build_native.build(dest)
    found = sorted(_HERE.glob("_libshoulder-*.so"))
    if len(found) != 1:
        raise ImportError(f"{_HERE}: expected one compiled kernel library _libshoulder-*.so, found {len(found)}; reinstall shoulder")
    return found[0]


def library() -> ctypes.CDLL:
    """The loaded kernel library (built first if this source version has none)."""
    global _LIB
    if _LIB is None:
        lib = ctypes.CDLL(str(_locate()))
        for name, (args, res) in _SIGNATURES.items():
            fn = getattr(lib, name)
            fn.argtypes, fn.restype = args, res
        _LIB = lib
    return _LIB


def _ptr(a: np.ndarray) -> int:
    return a.ctypes.data


def _outputs(n):
    return np.empty(n), np.empty((n, 3)), np.empty((n, 3)), np.empty(n), np.empty(n, np.uint8), np.empty(n, np.uint8)


def _result(length, t1, t2, arc, wraps, inside, state=None) -> WrapResult:
    return WrapResult(length=length, t1=t1, t2=t2, arc=arc, wraps=wraps.astype(bool), inside=inside.astype(bool), state=state)


def _closed_form(fn, p, s, radius, side_axis, side_sign, surface_tol, axes):
    p, s = _rows(p, s)
    n = len(p)
    r = np.ascontiguousarray(_per_row(radius, n, "radius"))
    axis, sign = _sides(side_axis, side_sign, n, axes)
    axis = np.ascontiguousarray(axis, np.int64)
    sign = np.ascontiguousarray(sign, float)
    p, s = np.ascontiguousarray(p), np.ascontiguousarray(s)
    out = _outputs(n)
    fn(n, _ptr(p), _ptr(s), _ptr(r), _ptr(axis), _ptr(sign), float(surface_tol), *map(_ptr, out))
    return _result(*out)


def wrap_sphere(p, s, radius, *, side_axis=None, side_sign=None, surface_tol=SURFACE_TOL) -> WrapResult:
    """Compiled :func:`shoulder.kernels.wrapping.wrap_sphere` (same arguments, same result)."""
    return _closed_form(library().sh_wrap_sphere, p, s, radius, side_axis, side_sign, surface_tol, (0, 1, 2))


def wrap_cylinder(p, s, radius, *, side_axis=None, side_sign=None, surface_tol=SURFACE_TOL) -> WrapResult:
    """Compiled :func:`shoulder.kernels.wrapping.wrap_cylinder` (same arguments, same result)."""
    return _closed_form(library().sh_wrap_cylinder, p, s, radius, side_axis, side_sign, surface_tol, (0, 1))


def wrap_ellipsoid(p, s, radii, *, tol=1e-10, surface_tol=SURFACE_TOL, n_nodes=9, max_iter=40, initial=None) -> WrapResult:
    """Compiled :func:`shoulder.kernels.wrapping.wrap_ellipsoid` (same arguments; agrees to ``tol``)."""
    p, s = _rows(p, s)
    n = len(p)
    a = np.ascontiguousarray(_per_row(radii, n, "radii", width=3))
    if not 3 <= n_nodes <= 32:
        raise ValueError(f"n_nodes must be between 3 and 32; got {n_nodes}")
    if initial is not None and initial.z.shape != (n, n_nodes):
        raise ValueError(f"initial is the state of {initial.z.shape[0]} rows and {initial.z.shape[1]} nodes; this call has {n} rows and {n_nodes} nodes")
    z = np.full((n, n_nodes), np.nan) if initial is None else np.array(initial.z, float)
    hinv = np.full((n, n_nodes, n_nodes), np.nan) if initial is None else np.array(initial.hinv, float)
    p, s = np.ascontiguousarray(p), np.ascontiguousarray(s)
    out = _outputs(n)
    library().sh_wrap_ellipsoid(n, _ptr(p), _ptr(s), _ptr(a), float(tol), float(surface_tol), int(n_nodes), int(max_iter), _ptr(z), _ptr(hinv), *map(_ptr, out))
    return _result(*out, state=EllipsoidState(z, hinv))


# ----------------------------------------------------------------------------- paths


class _PathModel(ctypes.Structure):
    _fields_ = [
        ("n_bodies", _I), ("n_points", _I), ("n_segments", _I), ("n_bundles", _I),
        ("point_body", _P), ("point_local", _P), ("segment_start", _P), ("segment_bundle", _P),
        ("n_rows", _I * 3), ("row_segment", _P * 3), ("row_body", _P * 3), ("row_rotation", _P * 3),
        ("row_translation", _P * 3), ("row_size", _P * 3), ("row_side_axis", _P * 3), ("row_side_sign", _P * 3),
        ("surface_tol", _D), ("ellipsoid_tol", _D), ("ellipsoid_nodes", _I), ("ellipsoid_max_iter", _I),
    ]  # fmt: skip


class _PathOut(ctypes.Structure):
    _fields_ = [
        ("points", _P), ("segment_length", _P), ("length", _P), ("tangents", _P * 3), ("wraps", _P * 3),
        ("inside", _P * 3), ("ellipsoid_z", _P), ("ellipsoid_hinv", _P), ("work", _P), ("W", _P),
    ]  # fmt: skip


OBSTACLE_ORDER = ("sphere", "cylinder", "ellipsoid")
"""The order of the obstacle blocks in the kernel (shoulder.h)."""

MAX_BODIES = 32  # SH_MAX_BODIES
ELLIPSOID_NODES = 9
ELLIPSOID_TOL_M = 1e-10
ELLIPSOID_MAX_ITER = 40


class PathKernel:
    """The compiled description of a muscle set's paths: constant, one per :class:`~shoulder.muscles.MuscleSet`."""

    def __init__(self, muscle_set):
        ms = muscle_set
        self.n_bodies, self.n_points = len(ms.bodies), len(ms.point_body)
        self.n_segments, self.n_bundles = len(ms.segment_start), ms.n_bundles
        if self.n_bodies > MAX_BODIES:
            raise ValueError(f"the compiled paths handle at most {MAX_BODIES} bodies; this muscle set has {self.n_bodies}")
        keep = self._keep = []

        def arr(a, dtype=float):
            a = np.ascontiguousarray(a, dtype)
            keep.append(a)
            return a.ctypes.data

        c = self.struct = _PathModel()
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
        self.address = ctypes.addressof(c)
        self.function = library().sh_paths


class PathWorkspace:
    """Buffers of one evaluation of every path, and the ellipsoid's warm start: one per workspace.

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
        c = self.struct = _PathOut()
        c.points, c.segment_length, c.length = self.points.ctypes.data, self.segment_length.ctypes.data, self.length.ctypes.data
        for o, kind in enumerate(OBSTACLE_ORDER):
            c.tangents[o], c.wraps[o], c.inside[o] = self.tangents[kind].ctypes.data, self.wraps[kind].ctypes.data, self.inside[kind].ctypes.data
        c.ellipsoid_z, c.ellipsoid_hinv = self.ellipsoid_z.ctypes.data, self.ellipsoid_hinv.ctypes.data
        c.work = self.work.ctypes.data
        self._W_address = self.W.ctypes.data
        self._args = (kernel.address, self.body_H.ctypes.data, ctypes.addressof(c))

    def evaluate(self, *, lines: bool) -> int:
        """All paths at the placements in ``body_H``; with ``lines`` also W. Returns the ellipsoid rows not converged."""
        self.struct.W = self._W_address if lines else None
        return self.kernel.function(*self._args)


# ----------------------------------------------------------------------------- Hill forces


class HillKernel:
    """:func:`shoulder.muscles.hill.force_parts` of one set of Hill parameters, compiled (``sh_hill_force_parts``).

    ``constants`` are the curves' constants in the order of the header's ``SH_HILL_*``.
    """

    def __init__(self, fibre_scale, velocity_scale, f0_along, slack, constants):
        self._arrays = [np.ascontiguousarray(a, float) for a in (fibre_scale, velocity_scale, f0_along, slack, constants)]
        self.nb = self._arrays[0].size
        self._pointers = tuple(a.ctypes.data for a in self._arrays)
        self._function = library().sh_hill_force_parts

    def __call__(self, length_m: np.ndarray, velocity_m_s: np.ndarray):
        """(active, passive) of float arrays (..., nb) of one shape, or None when an entry is not finite."""
        L = np.ascontiguousarray(length_m, float)
        V = np.ascontiguousarray(velocity_m_s, float)
        if L.shape != V.shape or L.shape[-1:] != (self.nb,):
            raise ValueError(f"lengths {L.shape} and velocities {V.shape}: need one shape (..., {self.nb})")
        active, passive = np.empty_like(L), np.empty_like(L)
        bad = self._function(L.size // self.nb, self.nb, *self._pointers, L.ctypes.data, V.ctypes.data, active.ctypes.data, passive.ctypes.data)
        return None if bad else (active, passive)


# ----------------------------------------------------------------------------- cartilage pressure

LAWS = {"linear": 0, "neo-Hookean": 1, "exponential": 2}
"""Kernel codes of the layer laws (SH_LAW_*), by the value of :class:`shoulder.analysis.pressure.LayerLaw`."""

PRESSURE_CONVERGED, PRESSURE_STRAIN, PRESSURE_STALLED = 0, 1, 2
"""Outcomes of :func:`pressure_match` (SH_PRESSURE_*): matched; the force needs more than 90 % strain; Newton stalled."""

PRESSURE_BLOCK = 8  # SH_PRESSURE_BLOCK: nodes per pruning ball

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
        self.balls = np.zeros(((m + PRESSURE_BLOCK - 1) // PRESSURE_BLOCK, 4))  # the pruning balls: centre, radius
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
        law, k1, k2 = _law_args(law, k1, k2)
        self.mesh = mesh
        self._buf = np.zeros(_P0 + mesh.m)
        a = self._address = _ptr(self._buf)
        self._call = (
            mesh._match_fn, (*mesh._nodes, float(head_radius_m), float(thickness_m), law, k1, k2, float(clearance_m), a),
            (float(tolerance), int(max_iterations), a + 8 * _H, a + 8 * _IT, a + 8 * _P0, a + 8 * _FORCE),
        )  # fmt: skip

    def __call__(self, F, *, summary=False) -> PressureMatch:
        """The match of F (3,): non-zero, pointing into the cap (−F/|F| inside the rim), the clearance positive.

        ``summary`` adds :func:`pressure_summary` of a matched pressure.
        """
        buf, a = self._buf, self._address
        buf[_F:_F + 3] = F
        fn, head, tail = self._call
        status = fn(*head, *tail)
        _no_memory(status)
        if status != PRESSURE_CONVERGED:
            return PressureMatch(int(status), buf[_H:_H + 3].copy(), 0, np.zeros(self.mesh.m), buf[_FORCE:_FORCE + 3].copy(), None)
        sums = None
        if summary:
            self.mesh._summary_fn(*self.mesh._summary_nodes, a + 8 * _P0, a + 8 * _SUM)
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
