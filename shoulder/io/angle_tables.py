"""Tables of ISB angles: the CSV motion format, and the number parser the other text formats share."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from shoulder.errors import MotionError
from shoulder.kinematics import ANGLE_NAMES, Motion, motion_from_angles
from shoulder.model import Model

__all__ = ["parse_numbers", "read_angles_csv", "write_angles_csv"]


def read_angles_csv(path: str | Path, model: Model) -> Motion:
    """A motion from a CSV table of ISB angles with a time column.

    The header names a time column ``time_s`` and one column per name of
    :data:`ANGLE_NAMES`, each suffixed with its unit, ``_deg`` or ``_rad``
    (e.g. ``humerus_x_deg``). Rates and accelerations are taken by finite
    differences, as :func:`motion_from_angles` says.
    """
    path = Path(path)
    try:
        with path.open(newline="") as fh:
            rows = list(csv.reader(fh))
    except FileNotFoundError:
        raise MotionError(f"{path}: file not found") from None
    except UnicodeDecodeError:
        raise MotionError(f"{path}: not a text CSV file") from None
    if not rows:
        raise MotionError(f"{path}: empty file; expected a header with time_s and {', '.join(n + '_deg' for n in ANGLE_NAMES)}")
    header = [h.strip() for h in rows[0]]
    if "time_s" not in header:
        raise MotionError(f"{path}: no 'time_s' column in the header {header}; the time column must be named time_s (seconds)")
    columns, scale = [], []
    for name in ANGLE_NAMES:
        found = [h for h in header if h in (f"{name}_deg", f"{name}_rad")]
        if len(found) > 1:
            raise MotionError(f"{path}: both {found[0]!r} and {found[1]!r} are in the header; keep one of them")
        if not found:
            other = [h for h in header if h.startswith(name)]
            hint = f" (found {other[0]!r}: the unit suffix must be _deg or _rad)" if other else ""
            raise MotionError(f"{path}: column {name}_deg (or {name}_rad) is missing{hint}")
        columns.append(header.index(found[0]))
        scale.append(np.pi / 180.0 if found[0].endswith("_deg") else 1.0)
    lines = [k + 2 for k, row in enumerate(rows[1:]) if any(cell.strip() for cell in row)]
    body = [rows[line - 1] for line in lines]  # blank lines are skipped
    if not body:
        raise MotionError(f"{path}: the header has no data rows under it")
    values = parse_numbers(path, header, list(zip(lines, body)), columns_are="the header has")
    t = values[:, header.index("time_s")]
    angles = values[:, columns] * np.asarray(scale)
    return motion_from_angles(model, t, angles, source=str(path))


def parse_numbers(path, labels, rows, *, columns_are: str = "the header has") -> np.ndarray:
    """A table of finite numbers from text cells, with errors that name the file, column, frame and line.

    Parameters
    ----------
    path : path-like
        The file, for the messages.
    labels : sequence of str
        Column names.
    rows : list of (line number, list of str)
        The data rows and the file lines they come from.
    columns_are : str
        How a message names the column count ("the header has", "the labels are", ...).
    """
    values = np.empty((len(rows), len(labels)))
    for r, (line, cells) in enumerate(rows):
        if len(cells) != len(labels):
            raise MotionError(f"{path}: frame {r} (line {line}) has {len(cells)} fields, {columns_are} {len(labels)}")
        for c, cell in enumerate(cells):
            try:
                values[r, c] = float(cell)
            except ValueError:
                raise MotionError(f"{path}: column {labels[c]!r}, frame {r} (line {line}): {cell!r} is not a number") from None
            if not np.isfinite(values[r, c]):
                raise MotionError(f"{path}: column {labels[c]!r}, frame {r} (line {line}) is {cell!r}; every value must be a finite number")
    return values


def write_angles_csv(path: str | Path, motion: Motion) -> None:
    """Write the motion's angles as a CSV table that :func:`read_angles_csv` reads back (degrees)."""
    deg = np.rad2deg(motion.angles)
    with Path(path).open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["time_s", *(f"{n}_deg" for n in ANGLE_NAMES)])
        for k in range(motion.n_frames):
            w.writerow([repr(float(motion.t[k])), *(repr(float(x)) for x in deg[k])])
