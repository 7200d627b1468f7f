"""A muscle set as data: bundles, their Hill parameters and calibration, path points and wrap obstacles.

Read from the files ``tools/import_das4.py`` writes (``urdf/muscles_<set>.json``) by
:func:`read_muscle_set`, scaled to the subject. The paths themselves are evaluated by
:mod:`shoulder.muscles.paths`; the forces by :mod:`shoulder.muscles.hill`.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from types import MappingProxyType
from typing import Mapping

import numpy as np

from shoulder._util import frozen
from shoulder.errors import DataFileError
from shoulder.model.hill_parameters import HillParameters

MUSCLE_SETS = ("quental", "delft")
"""The bundled muscle sets: ``quental`` (21 muscles, 69 bundles, as in Quental et al. 2016) and ``delft`` (all DAS4 shoulder and elbow elements)."""

_OBSTACLE_TYPES = ("sphere", "cylinder", "ellipsoid")


@dataclass(frozen=True)
class ObstacleRows:
    """The wrapped segments over one obstacle type, one row each.

    ``segment`` (k,) indexes the set's segments; ``body`` (k,) the body the obstacle
    is fixed in; ``rotation`` (k, 3, 3) and ``translation`` (k, 3) its frame in that
    body; ``size`` (k,) radius or (k, 3) radii, metres; ``side_axis``/``side_sign`` (k,)
    the side rule (axis −1: none); ``name`` the obstacle of each row.
    """

    segment: np.ndarray
    body: np.ndarray
    rotation: np.ndarray
    translation: np.ndarray
    size: np.ndarray
    side_axis: np.ndarray
    side_sign: np.ndarray
    name: tuple[str, ...]


@dataclass(frozen=True)
class Calibration:
    """How a muscle set's optimal fibre and tendon slack lengths were calibrated (arrays (nb,), subject's scale).

    The rule (:mod:`shoulder.muscles.calibration`) sets each bundle's tendon slack length so that its
    fibre is at the optimal length in the middle of its musculotendon length range
    [``length_min_m``, ``length_max_m``] over the ``reference`` postures; ``l0_changed`` marks the
    bundles whose optimal fibre length was changed instead, where the slack length would have been
    negative.
    """

    reference: str
    length_min_m: np.ndarray
    length_max_m: np.ndarray
    l0_changed: np.ndarray


@dataclass(frozen=True, eq=False)
class MuscleSet:
    """Bundles of one muscle set, their Hill parameters and path geometry, scaled to the subject.

    Point ``i`` is fixed in body ``point_body[i]`` (an index into ``bodies``) at
    ``point_local[i]``; segment ``k`` joins points ``segment_start[k]`` and
    ``segment_start[k] + 1`` of bundle ``segment_bundle[k]``.
    """

    name: str
    bundles: tuple[str, ...]
    muscles: tuple[str, ...]
    bundle_muscle: tuple[str, ...]
    hill: HillParameters
    das4_hill: HillParameters
    bodies: tuple[str, ...]
    point_body: np.ndarray
    point_local: np.ndarray
    segment_start: np.ndarray
    segment_bundle: np.ndarray
    obstacles: Mapping[str, ObstacleRows]
    wrap_objects: Mapping[str, dict]
    source: Path
    calibration: Calibration | None = None

    @property
    def n_bundles(self) -> int:
        return len(self.bundles)

    @cached_property
    def bundle_of_muscle(self) -> np.ndarray:
        """(nb, n_muscles): 1 where a bundle belongs to a muscle."""
        return frozen([[float(bm == m) for m in self.muscles] for bm in self.bundle_muscle])

    def muscle_totals(self, per_bundle) -> np.ndarray:
        """Per-muscle sums (..., n_muscles) of per-bundle values (..., nb)."""
        return np.asarray(per_bundle, float) @ self.bundle_of_muscle


def read_muscle_set(path: Path, *, bodies: tuple[str, ...], length_scale: float) -> MuscleSet:
    """Read a muscle-set file written by ``tools/import_das4.py``, scaled by ``length_scale``.

    The Hill parameters are DAS4's (``hill`` and ``das4_hill`` alike); :func:`calibrated` gives
    the set its stored calibration.

    Raises
    ------
    DataFileError
        A missing or malformed file; a bundle with non-positive force or fibre
        length, a point on an unknown body, an unknown wrap object, an obstacle
        with non-positive size, or a via point inside an obstacle of its own body
        (each names the bundle).
    """
    raw = _read_json(path, "muscle set", ("bundles", "muscles", "wrap_objects"))
    body_index = {b: i for i, b in enumerate(bodies)}
    wrap_objects = _read_wrap_objects(raw, path, body_index, length_scale)
    bundles = _read_bundles(raw, path, body_index, wrap_objects, length_scale)
    names, muscle_of = bundles["names"], bundles["muscles"]
    if len(set(names)) != len(names):
        raise DataFileError(f"{path}: bundle names are not unique")
    muscles = tuple(m["name"] for m in raw["muscles"])
    unknown = sorted(set(muscle_of) - set(muscles))
    if unknown:
        raise DataFileError(f"{path}: bundle(s) of unknown muscle {unknown[0]!r}")
    hill = HillParameters(
        max_isometric_force_N=frozen(bundles["force"]),
        optimal_fibre_length_m=frozen(bundles["l0"]),
        tendon_slack_length_m=frozen(bundles["ls"]),
        pennation_rad=frozen(bundles["penn"]),
    )
    muscle_set = MuscleSet(
        name=str(raw.get("set", Path(path).stem)),
        bundles=tuple(names),
        muscles=muscles,
        bundle_muscle=tuple(muscle_of),
        hill=hill,
        das4_hill=hill,
        bodies=tuple(bodies),
        point_body=frozen(bundles["point_body"], int),
        point_local=frozen(bundles["point_local"]).reshape(-1, 3),
        segment_start=frozen(bundles["seg_start"], int),
        segment_bundle=frozen(bundles["seg_bundle"], int),
        obstacles=MappingProxyType(_obstacle_rows(bundles["rows"], wrap_objects, body_index)),
        wrap_objects=MappingProxyType(wrap_objects),
        source=Path(path),
    )
    _check_points_outside_own_obstacles(muscle_set, path)
    return muscle_set


def _read_json(path, what: str, keys) -> dict:
    try:
        raw = json.loads(Path(path).read_text())
    except FileNotFoundError:
        raise DataFileError(f"{path}: {what} file not found; regenerate it with `python tools/import_das4.py`") from None
    except json.JSONDecodeError as exc:
        raise DataFileError(f"{path}: not valid JSON ({exc.msg} at line {exc.lineno})") from None
    for key in keys:
        if key not in raw:
            raise DataFileError(f"{path}: the key {key!r} is missing")
    return raw


def _read_wrap_objects(raw, path, body_index, length_scale) -> dict:
    wrap_objects = {}
    for name, w in raw["wrap_objects"].items():
        if w.get("type") not in _OBSTACLE_TYPES:
            raise DataFileError(f"{path}: wrap object {name!r} has type {w.get('type')!r}; expected one of {_OBSTACLE_TYPES}")
        if w.get("body") not in body_index:
            raise DataFileError(f"{path}: wrap object {name!r} is fixed in unknown body {w.get('body')!r}")
        size = np.asarray(w["radii"] if w["type"] == "ellipsoid" else w["radius"], float)
        if np.any(~np.isfinite(size)) or np.any(size <= 0):
            raise DataFileError(f"{path}: wrap object {name!r} has a non-positive size {size.tolist()}")
        R = np.asarray(w["rotation"], float)
        if R.shape != (3, 3) or not np.allclose(R.T @ R, np.eye(3), atol=1e-8) or np.linalg.det(R) < 0:
            raise DataFileError(f"{path}: wrap object {name!r} has a rotation that is not a proper rotation matrix")
        side = w.get("side")
        wrap_objects[name] = {
            "type": w["type"],
            "body": w["body"],
            "rotation": R,
            "translation": np.asarray(w["translation"], float) * length_scale,
            "size": size * length_scale,
            "side_axis": -1 if side is None else int(side["axis"]),
            "side_sign": 1 if side is None else int(side["sign"]),
        }
    return wrap_objects


def _read_bundles(raw, path, body_index, wrap_objects, length_scale) -> dict:
    """The bundles' parameters, path points, segments and wrapped segments, as lists."""
    out = {k: [] for k in ("names", "muscles", "force", "l0", "ls", "penn", "point_body", "point_local", "seg_start", "seg_bundle")}
    out["rows"] = rows = {t: {"segment": [], "name": []} for t in _OBSTACLE_TYPES}
    for b, bundle in enumerate(raw["bundles"]):
        name = bundle["name"]
        where = f"{path}: bundle {name!r}"
        values = [bundle["max_isometric_force_N"], bundle["optimal_fibre_length_m"], bundle["tendon_slack_length_m"]]
        if not all(np.isfinite(values)) or values[0] <= 0 or values[1] <= 0 or values[2] < 0:
            raise DataFileError(
                f"{where}: max isometric force {values[0]} N and optimal fibre length {values[1]} m must be positive, "
                f"tendon slack length {values[2]} m non-negative"
            )
        pts = bundle["points"]
        if len(pts) < 2:
            raise DataFileError(f"{where}: a path needs at least an origin and an insertion, it has {len(pts)} point(s)")
        first = len(out["point_body"])
        for p in pts:
            if p["body"] not in body_index:
                raise DataFileError(f"{where}: a path point is fixed in unknown body {p['body']!r} (bodies: {', '.join(body_index)})")
            out["point_body"].append(body_index[p["body"]])
            out["point_local"].append(np.asarray(p["position"], float) * length_scale)
        first_segment = len(out["seg_start"])
        for k in range(len(pts) - 1):
            out["seg_start"].append(first + k)
            out["seg_bundle"].append(b)
        for wrap in bundle.get("wraps", []):
            obj = wrap_objects.get(wrap["object"])
            if obj is None:
                raise DataFileError(f"{where}: wraps over unknown object {wrap['object']!r}")
            if not 0 <= wrap["segment"] < len(pts) - 1:
                raise DataFileError(f"{where}: wrap over {wrap['object']!r} names segment {wrap['segment']}, the path has {len(pts) - 1}")
            rows[obj["type"]]["segment"].append(first_segment + wrap["segment"])
            rows[obj["type"]]["name"].append(wrap["object"])
        out["names"].append(name)
        out["muscles"].append(bundle["muscle"])
        out["force"].append(values[0])
        out["l0"].append(values[1] * length_scale)
        out["ls"].append(values[2] * length_scale)
        out["penn"].append(float(bundle.get("pennation_rad", 0.0)))
    return out


def _obstacle_rows(rows, wrap_objects, body_index) -> dict:
    obstacles = {}
    for kind, r in rows.items():
        objs = [wrap_objects[n] for n in r["name"]]
        obstacles[kind] = ObstacleRows(
            segment=frozen(r["segment"], int),
            body=frozen([body_index[o["body"]] for o in objs], int),
            rotation=frozen([o["rotation"] for o in objs]).reshape(-1, 3, 3),
            translation=frozen([o["translation"] for o in objs]).reshape(-1, 3),
            size=frozen([o["size"] for o in objs]).reshape((-1, 3) if kind == "ellipsoid" else (-1,)),
            side_axis=frozen([o["side_axis"] for o in objs], int),
            side_sign=frozen([o["side_sign"] for o in objs], int),
            name=tuple(r["name"]),
        )
    return obstacles


def _check_points_outside_own_obstacles(ms: MuscleSet, path) -> None:
    """A path point fixed in an obstacle's own body must not lie inside that obstacle."""
    for kind, rows in ms.obstacles.items():
        for k in range(len(rows.segment)):
            seg = rows.segment[k]
            for end in (ms.segment_start[seg], ms.segment_start[seg] + 1):
                if ms.point_body[end] != rows.body[k]:
                    continue
                local = rows.rotation[k].T @ (ms.point_local[end] - rows.translation[k])
                if _inside(kind, local, rows.size[k]):
                    bundle = ms.bundles[ms.segment_bundle[seg]]
                    raise DataFileError(
                        f"{path}: bundle {bundle!r}: path point {end - _first_point(ms, seg)} lies inside the {kind} "
                        f"{rows.name[k]!r} of its own body; move the point or the obstacle"
                    )


def _first_point(ms: MuscleSet, seg: int) -> int:
    b = ms.segment_bundle[seg]
    return int(ms.segment_start[np.argmax(ms.segment_bundle == b)])


def _inside(kind: str, p: np.ndarray, size) -> bool:
    if kind == "sphere":
        return bool(np.linalg.norm(p) < size * (1 - 1e-9))
    if kind == "cylinder":
        return bool(np.hypot(p[0], p[1]) < size * (1 - 1e-9))
    return bool(np.sum((p / size) ** 2) < 1 - 1e-9)


# ----------------------------------------------------------------------------------------------
# The stored calibration (written by tools/calibrate_muscles.py)

CALIBRATION_FORMAT = 1


def calibration_path(muscle_file) -> Path:
    """The calibration file kept beside a muscle-set file: ``muscles_quental.json`` -> ``muscles_quental.calibration.json``."""
    muscle_file = Path(muscle_file)
    return muscle_file.with_name(f"{muscle_file.stem}.calibration.json")


def calibration_record(reference: str, hill: HillParameters, length_min_m, length_max_m, l0_changed, bundles, *, length_scale: float) -> dict:
    """The JSON record of a calibration, with lengths divided by ``length_scale`` (the file holds the data set's subject)."""
    return {
        "format_version": CALIBRATION_FORMAT,
        "rule": "tendon slack length such that the fibre is at its optimal length in the middle of the "
        "musculotendon length range over the reference postures (shoulder.muscles.calibration)",
        "reference_postures": reference,
        "bundles": [
            {
                "name": name,
                "optimal_fibre_length_m": round(float(hill.optimal_fibre_length_m[i]) / length_scale, 12),
                "tendon_slack_length_m": round(float(hill.tendon_slack_length_m[i]) / length_scale, 12),
                "length_min_m": round(float(length_min_m[i]) / length_scale, 12),
                "length_max_m": round(float(length_max_m[i]) / length_scale, 12),
                "l0_changed": bool(l0_changed[i]),
            }
            for i, name in enumerate(bundles)
        ],
    }


def with_calibration(muscle_set: MuscleSet, hill: HillParameters, calibration: Calibration) -> MuscleSet:
    """The muscle set with calibrated Hill parameters (its DAS4 values kept in ``das4_hill``)."""
    return dataclasses.replace(muscle_set, hill=hill, calibration=calibration)


def read_calibration(path, muscle_set: MuscleSet, *, length_scale: float) -> MuscleSet:
    """``muscle_set`` with the calibration stored in ``path`` (:func:`calibration_path`), scaled by ``length_scale``.

    Raises
    ------
    DataFileError
        A missing or malformed file, or one whose bundles are not the set's (named).
    """
    fix = "regenerate it with `python tools/calibrate_muscles.py`"
    try:
        raw = json.loads(Path(path).read_text())
    except FileNotFoundError:
        raise DataFileError(f"{path}: calibration file not found; {fix}, or load the model with calibrate=False") from None
    except json.JSONDecodeError as exc:
        raise DataFileError(f"{path}: not valid JSON ({exc.msg} at line {exc.lineno}); {fix}") from None
    if raw.get("format_version") != CALIBRATION_FORMAT or "bundles" not in raw:
        raise DataFileError(f"{path}: not a calibration file of format {CALIBRATION_FORMAT}; {fix}")
    names = [b.get("name") for b in raw["bundles"]]
    if tuple(names) != muscle_set.bundles:
        extra = next((n for n in names if n not in muscle_set.bundles), None)
        missing = next((n for n in muscle_set.bundles if n not in names), None)
        what = f"bundle {extra!r} is not in the set" if extra else f"bundle {missing!r} is missing" if missing else "the bundles are in another order"
        raise DataFileError(f"{path}: {what} ({muscle_set.source}); {fix}")
    columns = {k: np.array([b[k] for b in raw["bundles"]], float) for k in ("optimal_fibre_length_m", "tendon_slack_length_m", "length_min_m", "length_max_m")}
    if not all(np.isfinite(v).all() for v in columns.values()) or np.any(columns["optimal_fibre_length_m"] <= 0) or np.any(columns["tendon_slack_length_m"] < 0):
        raise DataFileError(f"{path}: lengths must be finite, optimal fibre lengths positive and slack lengths non-negative; {fix}")
    hill = dataclasses.replace(
        muscle_set.das4_hill,
        optimal_fibre_length_m=frozen(columns["optimal_fibre_length_m"] * length_scale),
        tendon_slack_length_m=frozen(columns["tendon_slack_length_m"] * length_scale),
    )
    calibration = Calibration(
        reference=str(raw.get("reference_postures", "")),
        length_min_m=frozen(columns["length_min_m"] * length_scale),
        length_max_m=frozen(columns["length_max_m"] * length_scale),
        l0_changed=frozen([bool(b.get("l0_changed", False)) for b in raw["bundles"]], bool),
    )
    return with_calibration(muscle_set, hill, calibration)
