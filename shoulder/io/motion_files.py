"""Motion files: ISB-angle tables, OpenSim coordinate files and marker files.

Formats (``docs/cli.md`` has the details and the conventions):

* ``csv``: the table of ISB angles of :func:`shoulder.read_angles_csv`.
* ``mot``/``sto``: OpenSim coordinate files. Written with the DAS4 coordinate names of the
  model's joints (``SC_y SC_z SC_x AC_y AC_z AC_x GH_y GH_z GH_yy EL_x PS_y``), in degrees,
  each the DAS4 coordinate of the joint's relative rotation (child body in parent body);
  read with those names or with the thorax-relative ISB angle names of
  :data:`shoulder.ANGLE_NAMES`.
* ``trc``/``c3d``: marker trajectories of the bony landmarks (IJ, C7, T8, PX, SC, AC, AA, TS, AI,
  EL, EM and GH, which may be absent and is then fitted), from which the subject's ISB frames
  and thorax-relative angles are built and applied to the model's ISB frames
  (:func:`angles_from_landmarks`), after a zero-lag low-pass filter (:func:`lowpass`).

Every reader returns a :class:`shoulder.Motion` built by :func:`shoulder.motion_from_angles`
(so the scapula is put on the model's thorax and the rates come from ``numpy.gradient``),
and raises :class:`shoulder.errors.MotionError` naming the file, the column or marker and
the frame for a malformed file.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping

import numpy as np
import pinocchio as pin

from shoulder.errors import GeometryError, MotionError, ShoulderError
from shoulder.io.angle_tables import parse_numbers, read_angles_csv, write_angles_csv
from shoulder.kinematics import (
    ANGLE_NAMES,
    Motion,
    girdle_rhythm,
    joint_angles,
    motion_from_angles,
)
from shoulder.math.filters import DEFAULT_CUTOFF_HZ, lowpass
from shoulder.math.landmarks import (
    clavicle_frame,
    humerus_frame,
    scapula_frame,
    thorax_frame,
)
from shoulder.math.rotations import euler_to_matrix, matrix_to_euler
from shoulder.model.model import Model

__all__ = [
    "DAS4_COORDINATES",
    "DEFAULT_CUTOFF_HZ",
    "FORMATS",
    "LANDMARKS",
    "Markers",
    "angles_from_landmarks",
    "das4_to_isb_angles",
    "isb_to_das4_coordinates",
    "landmark_trajectories",
    "lowpass",
    "motion_from_markers",
    "read_marker_file",
    "read_markers",
    "read_motion",
    "solve_marker_file",
    "write_markers",
    "write_motion",
    "write_opensim_table",
    "write_sto",
]

FORMATS = ("csv", "mot", "sto", "trc", "c3d")
"""Motion file formats, by their usual suffix."""

DAS4_COORDINATES = ("SC_y", "SC_z", "SC_x", "AC_y", "AC_z", "AC_x", "GH_y", "GH_z", "GH_yy", "EL_x", "PS_y")
"""The DAS4 (OpenSim) coordinate names of the model's joints sc, ac, gh, hu, ru.

For sc and ac the joint's ISB Y-X-Z angles are (``*_y``, −``*_z``, ``*_x``); for gh the
Y-X-Y angles are (``GH_y``, −``GH_z``, ``GH_yy``) (``docs/data.md``). ``EL_x`` and ``PS_y``
are the hu and ru hinge angles.
"""

LANDMARKS = ("IJ", "C7", "T8", "PX", "SC", "AC", "AA", "TS", "AI", "EL", "EM", "GH")
"""Marker labels read from .trc and .c3d files. GH may be missing: it is then fitted."""


_UNITS_M = {"m": 1.0, "cm": 1e-2, "mm": 1e-3}
_THORAX_DEPTH_M = (0.03, 0.5)  # plausible |IJ − C7|, m: outside it the declared units are wrong


def _format_of(path: Path, fmt: str | None) -> str:
    fmt = (fmt or path.suffix.lstrip(".")).lower()
    if fmt not in FORMATS:
        raise MotionError(f"{path}: unknown motion format {fmt!r}; use a file ending in one of {', '.join('.' + f for f in FORMATS)} or give the format (format= in Python, --motion-format on the command line)")
    return fmt


def read_motion(
    path: str | Path,
    model: Model,
    *,
    format: str | None = None,
    cutoff_hz: float | None = DEFAULT_CUTOFF_HZ,
    clavicle_axial_rotation: str | float = "rhythm",
    elbow_flexion_deg: float = 0.0,
    forearm_pronation_deg: float = 90.0,
    markers=None,
    hold=None,
) -> Motion:
    """A motion from a file of any of :data:`FORMATS` (chosen by ``format`` or the suffix).

    ``cutoff_hz``, ``clavicle_axial_rotation``, ``elbow_flexion_deg`` and
    ``forearm_pronation_deg`` apply to marker files only (see :func:`motion_from_markers`).
    With ``markers`` (a marker map file or :class:`shoulder.kinematics.marker_map.MarkerMap`), a marker
    file is solved by inverse kinematics instead (:func:`shoulder.kinematics.ik.solve_marker_file`, which
    takes ``cutoff_hz`` and ``hold``); without it the labels must be the landmarks' own names.

    Raises
    ------
    MotionError
        The file is missing, of an unknown format or malformed; the message names the file,
        the column or marker and the frame.
    """
    path = Path(path)
    fmt = _format_of(path, format)
    if not path.is_file():
        raise MotionError(f"{path}: file not found")
    if markers is not None and fmt not in ("trc", "c3d"):
        raise MotionError(f"{path}: a marker map applies to marker files (.trc, .c3d), not to .{fmt}")
    if fmt == "csv":
        return read_angles_csv(path, model)
    if fmt in ("mot", "sto"):
        return read_mot(path, model)
    if markers is not None:
        return solve_marker_file(path, model, markers, format=fmt, cutoff_hz=cutoff_hz, hold=hold).motion
    markers = read_markers(path, format=fmt)
    return motion_from_markers(
        model, markers, cutoff_hz=cutoff_hz, clavicle_axial_rotation=clavicle_axial_rotation,
        elbow_flexion_deg=elbow_flexion_deg, forearm_pronation_deg=forearm_pronation_deg,
    )  # fmt: skip


def solve_marker_file(path, model: Model, markers, *, format=None, cutoff_hz=DEFAULT_CUTOFF_HZ, hold=None, max_gap_s=0.1, method="sequential"):
    """:func:`shoulder.kinematics.ik.solve_ik` of a .trc or .c3d file with a marker map (a TOML file or a MarkerMap)."""
    from shoulder.kinematics.ik import solve_ik
    from shoulder.kinematics.marker_map import MarkerMap, read_marker_map

    marker_map = markers if isinstance(markers, MarkerMap) else read_marker_map(markers, model)
    trajectories = read_marker_file(path, format=format)
    return solve_ik(model, trajectories, marker_map, hold=hold, cutoff_hz=cutoff_hz, max_gap_s=max_gap_s, method=method)


def write_motion(path: str | Path, motion: Motion, model: Model, *, format: str | None = None) -> Path:
    """Write a motion in any of :data:`FORMATS`; the matching reader reads it back."""
    path = Path(path)
    fmt = _format_of(path, format)
    if fmt == "csv":
        write_angles_csv(path, motion)
    elif fmt in ("mot", "sto"):
        write_mot(path, motion, model)
    else:
        write_markers(path, landmark_trajectories(model, motion), motion.t, format=fmt)
    return path


# ----------------------------------------------------------------------------------------------
# OpenSim coordinate files


def isb_to_das4_coordinates(model: Model, motion: Motion) -> np.ndarray:
    """The DAS4 coordinates (n, 11), rad, of the model's joints along a motion (:data:`DAS4_COORDINATES`)."""
    ja = joint_angles(model, motion)
    out = np.empty((motion.n_frames, len(DAS4_COORDINATES)))
    for k, joint in enumerate(("sc", "ac", "gh")):
        y, x, z = ja[joint].T
        out[:, 3 * k : 3 * k + 3] = np.column_stack([y, -x, z])
    out[:, 9], out[:, 10] = ja["hu"][:, 0], ja["ru"][:, 0]
    return out


def das4_to_isb_angles(model: Model, coordinates) -> np.ndarray:
    """Thorax-relative ISB angles (n, 11) (:data:`ANGLE_NAMES`) from DAS4 coordinates (n, 11), rad."""
    c = np.asarray(coordinates, float)
    joint = {}
    for k, name in enumerate(("sc", "ac", "gh")):
        y, z, x = c[:, 3 * k], c[:, 3 * k + 1], c[:, 3 * k + 2]
        joint[name] = euler_to_matrix(np.column_stack([y, -z, x]), model.joints[name].sequence)
    R = {"clavicle": joint["sc"]}  # body rotations in the thorax (world) frame
    R["scapula"] = R["clavicle"] @ joint["ac"]
    R["humerus"] = R["scapula"] @ joint["gh"]
    A = {b: np.asarray(f.rotation) for b, f in model.isb_frames.items()}
    out = np.empty((len(c), len(ANGLE_NAMES)))
    for k, (body, seq) in enumerate((("clavicle", "YXZ"), ("scapula", "YXZ"), ("humerus", "YXY"))):
        E = A["thorax"].T @ R[body] @ A[body]
        out[:, 3 * k : 3 * k + 3] = matrix_to_euler(E, seq, proper_middle="negative" if seq == "YXY" else "positive")
    out[:, 9], out[:, 10] = c[:, 9], c[:, 10]
    return out


def write_mot(path: str | Path, motion: Motion, model: Model) -> None:
    """Write an OpenSim coordinate file (degrees) with the DAS4 coordinate names of the joints."""
    values = np.rad2deg(isb_to_das4_coordinates(model, motion))
    write_opensim_table(Path(path), "shoulder motion", ("time", *DAS4_COORDINATES), np.column_stack([motion.t, values]), in_degrees=True)


def write_sto(path: str | Path, table, *, name: str, in_degrees: bool = False) -> None:
    """Write a pandas DataFrame indexed by time as an OpenSim storage (.sto) file."""
    columns = ("time", *map(str, table.columns))
    values = np.column_stack([np.asarray(table.index, float), table.to_numpy(float)])
    write_opensim_table(Path(path), name, columns, values, in_degrees=in_degrees)


def write_opensim_table(path: Path, name: str, columns, values: np.ndarray, *, in_degrees: bool) -> None:
    lines = [
        name, "version=1", f"nRows={values.shape[0]}", f"nColumns={values.shape[1]}",
        f"inDegrees={'yes' if in_degrees else 'no'}", "endheader", "\t".join(columns),
    ]  # fmt: skip
    lines += ["\t".join(repr(float(x)) for x in row) for row in values]
    path.write_text("\n".join(lines) + "\n")


def read_mot(path: str | Path, model: Model) -> Motion:
    """A motion from an OpenSim coordinate file (.mot or .sto).

    The header must end with ``endheader`` and say ``inDegrees=yes`` or ``no``. The columns
    are ``time`` and either all of :data:`DAS4_COORDINATES` (joint coordinates, as this
    toolkit writes them) or all of :data:`shoulder.ANGLE_NAMES` (thorax-relative ISB angles).
    Other columns are ignored.
    """
    path = Path(path)
    lines = _read_text(path).splitlines()
    try:
        end = next(i for i, line in enumerate(lines) if line.strip().lower() == "endheader")
    except StopIteration:
        raise MotionError(f"{path}: no 'endheader' line; an OpenSim coordinate file starts with a header ending in endheader") from None
    header = {}
    for line in lines[:end]:
        if "=" in line:
            key, _, value = line.partition("=")
            header[key.strip().lower()] = value.strip().lower()
    if header.get("indegrees") not in ("yes", "no"):
        raise MotionError(f"{path}: the header must say inDegrees=yes or inDegrees=no (the units of the angles), found {header.get('indegrees')!r}")
    scale = np.pi / 180.0 if header["indegrees"] == "yes" else 1.0
    if end + 1 >= len(lines):
        raise MotionError(f"{path}: no column labels after endheader")
    labels = lines[end + 1].split("\t") if "\t" in lines[end + 1] else lines[end + 1].split()
    labels = [x.strip() for x in labels]
    if "time" not in labels:
        raise MotionError(f"{path}: no 'time' column in the labels {labels}")
    if all(n in labels for n in DAS4_COORDINATES):
        names, kind = DAS4_COORDINATES, "das4"
    elif all(n in labels for n in ANGLE_NAMES):
        names, kind = ANGLE_NAMES, "isb"
    else:
        missing_das4 = [n for n in DAS4_COORDINATES if n not in labels]
        missing_isb = [n for n in ANGLE_NAMES if n not in labels]
        raise MotionError(
            f"{path}: the columns are neither the DAS4 coordinates (missing {', '.join(missing_das4)}) "
            f"nor the ISB angles (missing {', '.join(missing_isb)})"
        )
    table = _numeric_rows(path, lines[end + 2 :], labels, first_line=end + 3)
    if "nrows" in header and header["nrows"].isdigit() and int(header["nrows"]) != len(table):
        raise MotionError(f"{path}: the header says nRows={header['nrows']} but the file has {len(table)} data rows (truncated?)")
    t = table[:, labels.index("time")]
    values = table[:, [labels.index(n) for n in names]]
    values *= scale  # every column is an angle
    angles = das4_to_isb_angles(model, values) if kind == "das4" else values
    return motion_from_angles(model, t, angles, source=str(path))


def _read_text(path: Path) -> str:
    try:
        return path.read_text()
    except FileNotFoundError:
        raise MotionError(f"{path}: file not found") from None
    except UnicodeDecodeError:
        raise MotionError(f"{path}: not a text file") from None


def _numeric_rows(path: Path, rows, labels, *, first_line: int, allow_blank: bool = False) -> np.ndarray:
    body = [(first_line + i, r) for i, r in enumerate(rows) if r.strip()]
    if not body:
        raise MotionError(f"{path}: no data rows")
    cells = [(line_no, row.split("\t") if "\t" in row else row.split()) for line_no, row in body]
    return parse_numbers(path, labels, cells, columns_are="the labels are")


# ----------------------------------------------------------------------------------------------
# Marker files


@dataclass(frozen=True, eq=False)
class Markers:
    """Marker trajectories read from a file.

    Attributes
    ----------
    t : ndarray, shape (n,)
        Times, s.
    positions_m : dict of str to ndarray, shape (n, 3)
        Positions of each landmark, metres, in the file's (laboratory) axes.
    rate_hz : float
        Sampling rate.
    source : str
        The file.
    """

    t: np.ndarray
    positions_m: Mapping[str, np.ndarray]
    rate_hz: float
    source: str


def landmark_trajectories(model: Model, motion: Motion) -> dict[str, np.ndarray]:
    """Positions (n, 3), m, of the model's bony landmarks in the thorax (world) frame along a motion."""
    pm = model.pin_model
    pd = pm.createData()
    ids = {name: model.frame_id(name) for name in LANDMARKS}
    out = {name: np.empty((motion.n_frames, 3)) for name in LANDMARKS}
    for k, q in enumerate(motion.q):
        pin.framesForwardKinematics(pm, pd, q)
        for name, i in ids.items():
            out[name][k] = pd.oMf[i].translation
    return out


def write_markers(path: str | Path, positions_m: Mapping[str, np.ndarray], t, *, format: str | None = None) -> None:
    """Write marker trajectories (m) as a .trc (millimetres, tab-separated) or a .c3d (mm, float) file."""
    path = Path(path)
    fmt = _format_of(path, format)
    t = np.asarray(t, float)
    names = list(positions_m)
    xyz = np.stack([np.asarray(positions_m[n], float) for n in names], axis=1) * 1e3  # (n, k, 3) mm
    rate = 1.0 / float(np.mean(np.diff(t))) if len(t) > 1 else 1.0
    if fmt == "trc":
        lines = [
            f"PathFileType\t4\t(X/Y/Z)\t{path.name}",
            "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame\tOrigNumFrames",
            f"{rate!r}\t{rate!r}\t{len(t)}\t{len(names)}\tmm\t{rate!r}\t1\t{len(t)}",
            "Frame#\tTime\t" + "\t".join(f"{n}\t\t" for n in names),
            "\t\t" + "\t".join(f"X{i + 1}\tY{i + 1}\tZ{i + 1}" for i in range(len(names))),
            "",
        ]
        for k in range(len(t)):
            lines.append("\t".join([str(k + 1), repr(float(t[k])), *(repr(float(x)) for x in xyz[k].ravel())]))
        path.write_text("\n".join(lines) + "\n")
    elif fmt == "c3d":
        ezc3d = _ezc3d()
        c = ezc3d.c3d()
        c["parameters"]["POINT"]["RATE"]["value"] = [rate]
        c["parameters"]["POINT"]["LABELS"]["value"] = tuple(names)
        points = np.ones((4, len(names), len(t)))
        points[:3] = np.transpose(xyz, (2, 1, 0))
        c["data"]["points"] = points
        c.add_parameter("POINT", "UNITS", ["mm"])
        c.write(str(path))
    else:
        raise MotionError(f"{path}: markers are written as .trc or .c3d, not .{fmt}")


def _ezc3d():
    try:
        import ezc3d
    except ImportError:
        raise ShoulderError("reading and writing .c3d files needs ezc3d: pip install ezc3d") from None
    return ezc3d


def read_markers(path: str | Path, *, format: str | None = None) -> Markers:
    """Marker trajectories from a .trc or .c3d file, in metres.

    Labels may carry a subject prefix (``Subject:IJ``): the part after the last ``:`` is the
    landmark's name. Raises :class:`MotionError` for a missing landmark, a missing or NaN
    coordinate (naming the marker and the frame), unknown units, or a truncated file.
    """
    raw = read_marker_file(path, format=format)
    path, t, named = Path(raw.source), raw.t, raw.positions_m
    missing = [n for n in LANDMARKS if n != "GH" and n not in named]
    if missing:
        raise MotionError(f"{path}: marker(s) {', '.join(missing)} missing; the file has {', '.join(named) or 'no markers'}, and needs {', '.join(LANDMARKS[:-1])} (GH optional)")
    out = {}
    for name in LANDMARKS:
        if name not in named:
            continue
        xyz = named[name]
        bad = ~np.isfinite(xyz).all(axis=1)
        if bad.any():
            k = int(np.argmax(bad))
            raise MotionError(f"{path}: marker {name} is missing or NaN at frame {k} (t = {t[k]:.4g} s) and {int(bad.sum()) - 1} other frame(s); fill the gaps before reading the motion")
        out[name] = xyz
    depth = float(np.median(np.linalg.norm(out["IJ"] - out["C7"], axis=1)))
    lo, hi = _THORAX_DEPTH_M
    if not lo <= depth <= hi:
        raise MotionError(f"{path}: with the file's declared units the IJ-C7 distance is {depth:.4g} m, not a human thorax ({lo}-{hi} m); check the units of the file")
    if len(t) > 1 and np.any(np.diff(t) <= 0):
        k = int(np.argmax(np.diff(t) <= 0)) + 1
        raise MotionError(f"{path}: time does not increase at frame {k} (t = {t[k]:.6g} s)")
    return Markers(t=t, positions_m=out, rate_hz=raw.rate_hz, source=str(path))


def read_marker_file(path: str | Path, *, format: str | None = None) -> Markers:
    """Every trajectory of a .trc or .c3d file, in metres, gaps kept as NaN.

    Labels lose a subject prefix (``Subject:IJ`` becomes ``IJ``; the first of two equal names
    is kept). Unlike :func:`read_markers`, no label is required and nothing is checked beyond
    the file's structure and units; :mod:`shoulder.markermap` maps the labels to model markers.
    """
    path = Path(path)
    fmt = _format_of(path, format)
    if not path.is_file():
        raise MotionError(f"{path}: file not found")
    if fmt == "trc":
        t, positions, rate, units = _read_trc(path)
    elif fmt == "c3d":
        t, positions, rate, units = _read_c3d(path)
    else:
        raise MotionError(f"{path}: .{fmt} is not a marker file (.trc or .c3d)")
    unit = units.strip().lower()
    if unit not in _UNITS_M:
        raise MotionError(f"{path}: unknown marker units {units!r}; expected one of {', '.join(_UNITS_M)}")
    named = {}
    for label, xyz in positions.items():
        named.setdefault(label.split(":")[-1].strip(), xyz * _UNITS_M[unit])
    return Markers(t=t, positions_m=named, rate_hz=float(rate), source=str(path))


def _read_trc(path: Path):
    lines = _read_text(path).splitlines()
    if len(lines) < 6 or not lines[0].startswith("PathFileType"):
        raise MotionError(f"{path}: not a .trc file (it must start with a PathFileType line and have 5 header lines)")
    keys, values = lines[1].split("\t"), lines[2].split("\t")
    header = {k.strip(): v.strip() for k, v in zip(keys, values)}
    for key in ("DataRate", "NumFrames", "NumMarkers", "Units"):
        if key not in header:
            raise MotionError(f"{path}: the header (line 2-3) has no {key} field")
    try:
        rate, n_frames, n_markers = float(header["DataRate"]), int(header["NumFrames"]), int(header["NumMarkers"])
    except ValueError:
        raise MotionError(f"{path}: DataRate, NumFrames and NumMarkers (line 3) must be numbers, found {header['DataRate']!r}, {header['NumFrames']!r}, {header['NumMarkers']!r}") from None
    names = [c.strip() for c in lines[3].split("\t")[2:] if c.strip()]
    if len(names) != n_markers:
        raise MotionError(f"{path}: line 4 names {len(names)} markers, the header says NumMarkers={n_markers}")
    if len(set(names)) != len(names):
        raise MotionError(f"{path}: a marker is named twice on line 4 ({names})")
    width = 2 + 3 * n_markers
    rows = [(i + 1, line) for i, line in enumerate(lines[5:], start=5) if line.strip()]
    if len(rows) != n_frames:
        raise MotionError(f"{path}: the header says NumFrames={n_frames} but the file has {len(rows)} data rows (truncated?)")
    data = np.full((len(rows), width), np.nan)
    for k, (line_no, line) in enumerate(rows):
        cells = line.split("\t")
        if len(cells) > width:
            raise MotionError(f"{path}: frame {k} (line {line_no}) has {len(cells)} fields, more than the {width} of {n_markers} markers")
        for c, cell in enumerate(cells):
            if not cell.strip():
                continue  # a gap: NaN, reported below with its marker
            try:
                data[k, c] = float(cell)
            except ValueError:
                what = "Time" if c == 1 else ("Frame#" if c == 0 else f"marker {names[(c - 2) // 3]} {'XYZ'[(c - 2) % 3]}")
                raise MotionError(f"{path}: {what}, frame {k} (line {line_no}): {cell!r} is not a number") from None
    t = data[:, 1]
    if not np.isfinite(t).all():
        k = int(np.argmax(~np.isfinite(t)))
        raise MotionError(f"{path}: the Time of frame {k} is missing")
    positions = {n: data[:, 2 + 3 * i : 5 + 3 * i] for i, n in enumerate(names)}
    return t, positions, rate, header["Units"]


def _check_c3d_size(path: Path) -> None:
    """Reject a truncated or non-C3D file before ezc3d parses it (ezc3d reads short data silently)."""
    raw = path.read_bytes()
    if len(raw) < 512 or raw[1] != 0x50:
        raise MotionError(f"{path}: not a C3D file (its first block has no C3D signature)")
    param_block = raw[0]
    proc_at = (param_block - 1) * 512 + 3
    if param_block < 2 or proc_at >= len(raw):
        raise MotionError(f"{path}: truncated C3D file (no parameter section)")
    processor = raw[proc_at]
    if processor not in (84, 85, 86):
        raise MotionError(f"{path}: not a C3D file (unknown processor type {processor} in the parameter section)")
    endian = ">" if processor == 86 else "<"
    n_points, n_analog, first, last = struct.unpack(endian + "4H", raw[2:10])
    scale = struct.unpack(endian + "f", raw[12:16])[0] if processor != 85 else -1.0
    data_start = struct.unpack(endian + "H", raw[16:18])[0]
    n_frames = last - first + 1
    word = 4 if scale < 0 else 2
    expected = (data_start - 1) * 512 + n_frames * (4 * word * n_points + word * n_analog)
    if data_start < 1 or n_frames < 1:
        raise MotionError(f"{path}: corrupt C3D header (data start block {data_start}, frames {first}-{last})")
    if len(raw) < expected:
        raise MotionError(f"{path}: truncated C3D file: {len(raw)} bytes, the header needs {expected} for {n_frames} frames of {n_points} markers")


_C3D_CHILD = r"""
import sys, json, numpy as np, ezc3d
c = ezc3d.c3d(sys.argv[1])
p = c["parameters"]["POINT"]
units = p["UNITS"]["value"][0] if "UNITS" in p and len(p["UNITS"]["value"]) else ""
meta = c["data"].get("meta_points", {})
res = meta.get("residuals")
np.savez(sys.argv[2], points=np.asarray(c["data"]["points"], float),
         residuals=np.asarray(res, float) if res is not None else np.zeros((0,)),
         labels=np.asarray(list(p["LABELS"]["value"]), dtype=str), units=np.asarray(units),
         rate=np.asarray(float(p["RATE"]["value"][0])), first=np.asarray(int(c["header"]["points"]["first_frame"])))
"""


def _read_c3d(path: Path):
    """Read a C3D file with ezc3d in a child process: ezc3d can crash (segfault) on a corrupt file."""
    import subprocess
    import sys
    import tempfile

    _ezc3d()
    _check_c3d_size(path)
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "c3d.npz"
        proc = subprocess.run([sys.executable, "-c", _C3D_CHILD, str(path), str(out)], capture_output=True, text=True)
        if proc.returncode != 0 or not out.is_file():
            lines = [x for x in proc.stderr.strip().splitlines() if x.strip()]
            detail = lines[-1] if lines else f"the reader stopped with code {proc.returncode}"
            raise MotionError(f"{path}: unreadable C3D file ({detail[:200]})")
        with np.load(out) as z:
            points, residuals = z["points"], z["residuals"]
            labels, units = [str(x) for x in z["labels"]], str(z["units"])
            rate, first = float(z["rate"]), int(z["first"])
    if not np.isfinite(rate) or rate <= 0:
        raise MotionError(f"{path}: POINT:RATE is {rate}; it must be a positive sampling rate")
    if points.ndim != 3 or points.shape[1] != len(labels):
        raise MotionError(f"{path}: {points.shape[1] if points.ndim == 3 else 0} marker trajectories for {len(labels)} labels")
    xyz = np.transpose(points[:3], (2, 1, 0)).copy()  # (n, k, 3)
    if residuals.shape == (1, len(labels), xyz.shape[0]):
        xyz[residuals[0].T < 0] = np.nan  # C3D marks an invalid sample by a negative residual
    t = (first + np.arange(xyz.shape[0])) / rate
    return t, {lab: xyz[:, i] for i, lab in enumerate(labels)}, rate, units


# ----------------------------------------------------------------------------------------------
# From landmarks to ISB angles


def _fit_gh(scap_R, scap_o, EL, EM, source: str) -> np.ndarray:
    """GH as the common centre of the spheres EL and EM describe in the scapula's frame, (n, 3)."""
    p = [np.einsum("nji,nj->ni", scap_R, P - scap_o) for P in (EL, EM)]
    rows = []
    for k, P in enumerate(p):  # |P|² = 2 P·c + d_k
        extra = np.zeros((len(P), 2))
        extra[:, k] = 1.0
        rows.append((np.column_stack([2.0 * P, extra]), (P**2).sum(axis=1)))
    A = np.concatenate([r[0] for r in rows])
    b = np.concatenate([r[1] for r in rows])
    s = np.linalg.svd(A, compute_uv=False)
    if s[-1] <= 1e-6 * s[0]:
        raise MotionError(f"{source}: no GH marker, and the humerus does not turn enough relative to the scapula to fit its centre of rotation; add a GH marker")
    c = np.linalg.lstsq(A, b, rcond=None)[0][:3]
    return scap_o + scap_R @ c


def angles_from_landmarks(model: Model, positions: Mapping[str, np.ndarray], *, clavicle_axial_rotation: str | float = "rhythm", source: str = "markers") -> np.ndarray:
    """Thorax-relative ISB angles (n, 9) of the clavicle, scapula and humerus from landmark trajectories.

    The subject's ISB frames (Wu et al. 2005) are built from the landmarks
    (:mod:`shoulder.math.landmarks`) and the angles between them are the angles applied to the
    model's ISB frames:

    * scapula: Y-X-Z angles of the frame of AA, TS, AI relative to the thorax frame of IJ, C7,
      PX, T8; humerus: Y-X-Y angles of the frame of GH, EL, EM (GH fitted as the centre of
      rotation of EL and EM in the scapula's frame when absent);
    * clavicle: its protraction (Y) and elevation (X) turn the model's clavicle so that the
      model's SC→AC line (SC on the clavicle, AC on the scapula) points along the subject's,
      the scapula being at the subject's orientation; its axial rotation (Z), which landmarks
      cannot show, is ``clavicle_axial_rotation``: ``"rhythm"`` (the Ludewig et al. 2009
      rhythm at the humerothoracic elevation, :func:`shoulder.girdle_rhythm`) or a value in
      degrees.

    Parameters
    ----------
    positions : mapping of str to array_like, shape (n, 3)
        The landmarks of :data:`LANDMARKS` in any common axes and units.
    """
    try:
        P = {k: np.asarray(v, float) for k, v in positions.items()}
        R_T, _ = thorax_frame(P["IJ"], P["C7"], P["PX"], P["T8"])
        R_S, o_S = scapula_frame(P["AA"], P["TS"], P["AI"])
        GH = P["GH"] if "GH" in P else _fit_gh(R_S, o_S, P["EL"], P["EM"], source)
        R_H, _ = humerus_frame(GH, P["EL"], P["EM"])
    except GeometryError as exc:
        raise MotionError(f"{source}: {exc}") from None
    thorax_T = np.swapaxes(R_T, -1, -2)
    scap = matrix_to_euler(thorax_T @ R_S, "YXZ")
    hum = matrix_to_euler(thorax_T @ R_H, "YXY", proper_middle="negative")
    n = len(scap)
    if isinstance(clavicle_axial_rotation, str):
        if clavicle_axial_rotation != "rhythm":
            raise ValueError(f"clavicle_axial_rotation={clavicle_axial_rotation!r}: use 'rhythm' or an angle in degrees")
        axial = girdle_rhythm(-hum[:, 1])[0][:, ANGLE_NAMES.index("clavicle_z")]
    else:
        axial = np.full(n, np.deg2rad(float(clavicle_axial_rotation)))
    w = np.einsum("nij,nj->ni", thorax_T, P["AC"] - P["SC"])
    w /= np.linalg.norm(w, axis=1, keepdims=True)
    clav = _clavicle_angles(model, w, scap, axial, naive=matrix_to_euler(thorax_T @ clavicle_frame(P["SC"], P["AC"], R_T[..., :, 1])[0], "YXZ"), source=source)
    return np.column_stack([clav, scap, hum])


def _clavicle_angles(model: Model, w, scap, axial, *, naive, source) -> np.ndarray:
    """Clavicle Y, X (and the given Z) that point the model's SC→AC line along ``w`` (thorax ISB axes)."""
    A = {b: np.asarray(f.rotation) for b, f in model.isb_frames.items()}
    pm = model.pin_model
    t_ac = np.asarray(pm.jointPlacements[pm.getJointId("ac")].translation)
    u = A["clavicle"].T @ (t_ac - model.landmarks["SC"].position)  # clavicle ISB axes
    s = euler_to_matrix(scap, "YXZ") @ (A["scapula"].T @ model.landmarks["AC"].position)  # (n, 3) thorax ISB axes
    ws = np.einsum("ni,ni->n", w, s)
    disc = ws**2 - (s**2).sum(axis=1) + u @ u
    lam = ws + np.sqrt(np.maximum(disc, 0.0))
    g = lam[:, None] * w - s  # where E_c u must point
    cz, sz = np.cos(axial), np.sin(axial)
    v = np.column_stack([cz * u[0] - sz * u[1], sz * u[0] + cz * u[1], np.full_like(axial, u[2])])  # Rz(c) u
    rho, phi = np.hypot(v[:, 1], v[:, 2]), np.arctan2(v[:, 2], v[:, 1])
    ratio = g[:, 1] / rho
    if np.any(np.abs(ratio) > 1.0 + 1e-9):
        k = int(np.argmax(np.abs(ratio) > 1.0 + 1e-9))
        raise MotionError(f"{source}: frame {k}: the model's clavicle cannot point along the SC-AC line of the markers; check the SC and AC labels")
    base = np.arccos(np.clip(ratio, -1.0, 1.0))
    candidates = np.stack([base - phi, -base - phi], 1)
    candidates = (candidates + np.pi) % (2 * np.pi) - np.pi
    b = candidates[np.arange(len(g)), np.argmin(np.abs(candidates - naive[:, 1:2]), axis=1)]
    cb, sb = np.cos(b), np.sin(b)
    w2 = np.column_stack([v[:, 0], cb * v[:, 1] - sb * v[:, 2], sb * v[:, 1] + cb * v[:, 2]])
    a = np.arctan2(g[:, 0], g[:, 2]) - np.arctan2(w2[:, 0], w2[:, 2])
    a = (a + np.pi) % (2 * np.pi) - np.pi
    return np.column_stack([a, b, axial])


def motion_from_markers(
    model: Model,
    markers: Markers,
    *,
    cutoff_hz: float | None = DEFAULT_CUTOFF_HZ,
    clavicle_axial_rotation: str | float = "rhythm",
    elbow_flexion_deg: float = 0.0,
    forearm_pronation_deg: float = 90.0,
) -> Motion:
    """A model motion from marker trajectories.

    The markers are low-pass filtered (:func:`lowpass`, ``cutoff_hz``; ``None`` for no
    filter), turned into thorax-relative ISB angles (:func:`angles_from_landmarks`), and
    given to :func:`shoulder.motion_from_angles`, which puts the scapula on the model's thorax
    (solving its protraction and tilt) and differentiates the angles in time by
    ``numpy.gradient``. The elbow and forearm, which these landmarks do not show, are held
    at ``elbow_flexion_deg`` and ``forearm_pronation_deg``.
    """
    t, source = markers.t, markers.source
    if len(t) < 3:
        raise MotionError(f"{source}: {len(t)} frame(s); at least 3 are needed to differentiate the motion")
    positions = dict(markers.positions_m)
    note = "unfiltered"
    if cutoff_hz is not None and cutoff_hz < 0.5 * markers.rate_hz:
        steps = np.diff(t)
        if np.ptp(steps) > 1e-6 * np.mean(steps):
            raise MotionError(f"{source}: the frames are not evenly spaced in time, so they cannot be filtered; resample them or pass cutoff_hz=None")
        positions = {k: lowpass(v, rate_hz=markers.rate_hz, cutoff_hz=cutoff_hz) for k, v in positions.items()}
        note = f"low-pass {cutoff_hz:g} Hz"
    angles9 = angles_from_landmarks(model, positions, clavicle_axial_rotation=clavicle_axial_rotation, source=source)
    angles = np.column_stack([angles9, np.full(len(t), np.deg2rad(elbow_flexion_deg)), np.full(len(t), np.deg2rad(forearm_pronation_deg))])
    return motion_from_angles(model, t, angles, source=f"{source} ({note})")
