"""Loading the bundled model: :func:`load_model`, the one place where a :class:`Model` is assembled."""

from __future__ import annotations

import dataclasses
import hashlib
import json
from pathlib import Path
from types import MappingProxyType

import numpy as np
import pinocchio as pin

from shoulder import _resources
from shoulder._util import frozen
from shoulder.errors import DataFileError
from shoulder.model.model import (
    BODIES,
    LANDMARKS,
    PAPER_SUBJECT_HEIGHT_M,
    PAPER_SUBJECT_MASS_KG,
    Ellipsoid,
    Model,
    Point,
    Subject,
)
from shoulder.model.muscle_set import (
    MUSCLE_SETS,
    calibration_path,
    read_calibration,
    read_muscle_set,
)
from shoulder.model.skeleton import (
    add_point_frame,
    build_pin_model,
    hand_point,
    isb_frames,
)
from shoulder.model.subject_file import read_subject_file


def load_model(
    *,
    mass_kg: float = PAPER_SUBJECT_MASS_KG,
    height_m: float = PAPER_SUBJECT_HEIGHT_M,
    muscles: str | Path | None = "quental",
    calibrate: bool = True,
    urdf: str | Path | None = None,
    data: str | Path | None = None,
    subject: str | Path | None = None,
) -> Model:
    """Load the bundled shoulder model, scaled to a subject.

    Parameters
    ----------
    mass_kg, height_m
        The subject's body mass (kg) and stature (m). The default is the subject of
        Quental et al. (2016). Lengths scale by ``height_m / H_ref`` and masses by
        ``mass_kg / M_ref``, where (M_ref, H_ref) is the DAS4 subject estimated in
        ``docs/data.md``; inertias scale by mass times length squared. Every length
        scales alike: joint centres, centres of mass, landmarks, the thorax
        ellipsoid and the scapular contact points.
    muscles
        The muscle set: ``"quental"`` (21 muscles in 69 bundles, as in Quental et
        al. 2016; the default), ``"delft"`` (every DAS4 shoulder and elbow element,
        138), the path of a muscle-set file, or ``None`` for the skeleton alone.
        See ``docs/muscles.md``.
    calibrate
        Use the calibrated tendon slack lengths (and, where needed, optimal fibre
        lengths) stored beside the muscle set (``urdf/muscles_<set>.calibration.json``,
        written once by ``tools/calibrate_muscles.py`` from reference postures of the
        whole arm; :mod:`shoulder.muscles.calibration` has the rule). With ``False``
        DAS4's values are used as they are. Nothing is computed here: to calibrate
        to a motion of your own, use :func:`shoulder.calibrate`.
    urdf, data
        Other model files than the bundled ``urdf/shoulder.urdf`` and
        ``urdf/shoulder.json``.
    subject
        A subject file written by ``shoulder scale`` (:mod:`shoulder.kinematics.scaling`): its
        ``mass_kg`` and ``height_m`` replace the two arguments.

    Returns
    -------
    Model

    References
    ----------
    Quental C, Folgado J, Ambrósio J, Monteiro J. A new shoulder model with a biologically
    inspired glenohumeral joint. Med Eng Phys 38(9):969-977, 2016.
    """
    if subject is not None:
        mass_kg, height_m = read_subject_file(subject)
    _check_subject(mass_kg, height_m)
    urdf_file = Path(urdf) if urdf is not None else _resources.urdf_path()
    data_file = Path(data) if data is not None else _resources.model_data_path()
    raw = _read_model_data(data_file)
    reference = _reference_subject(raw)
    subject = Subject(mass_kg=float(mass_kg), height_m=float(height_m))
    s_len = subject.height_m / reference.height_m
    s_mass = subject.mass_kg / reference.mass_kg

    pin_model, joints = build_pin_model(urdf_file, data_file, raw["joints"], s_len, s_mass)

    points = _points(raw, data_file, s_len)
    for name, p in points["frames"].items():
        add_point_frame(pin_model, name, p.body, pin.SE3(np.eye(3), p.position))
    hand = hand_point(pin_model, raw, data_file, s_len)
    add_point_frame(pin_model, "hand", "radius", pin.SE3(np.eye(3), hand))
    isb = isb_frames(pin_model, points["landmarks"])
    for body, placement in isb.items():
        add_point_frame(pin_model, f"{body}_isb", body, placement)

    muscle_file = _muscle_file(muscles)
    calibration_file = calibration_path(muscle_file) if muscle_file is not None and calibrate else None
    digest = _digest((urdf_file, data_file, muscle_file, calibration_file), subject)

    model = Model(
        pin_model=pin_model,
        subject=subject,
        reference_subject=reference,
        length_scale=s_len,
        mass_scale=s_mass,
        joints=MappingProxyType(joints),
        landmarks=MappingProxyType(points["landmarks"]),
        thorax=points["thorax"],
        contact_points=MappingProxyType(points["contacts"]),
        conoid=MappingProxyType(points["conoid"]),
        isb_frames=MappingProxyType(isb),
        urdf_path=urdf_file,
        data_path=data_file,
        data_hash=digest,
        source=MappingProxyType({k: str(v) for k, v in raw.get("source", {}).items()}),
        p_radius_hand=frozen(hand),
    )
    if muscle_file is None:
        return model
    muscle_set = read_muscle_set(muscle_file, bodies=BODIES, length_scale=s_len)
    if calibration_file is not None:
        muscle_set = read_calibration(calibration_file, muscle_set, length_scale=s_len)
    return dataclasses.replace(model, muscle_set=muscle_set)


def _points(raw: dict, data_file: Path, s_len: float) -> dict:
    """The landmarks, thorax ellipsoid, scapular contact points and conoid ends of the data file, scaled, and the
    frames they become (by name)."""

    def point(entry, what) -> Point:
        body = entry["body"]
        if body not in BODIES:
            raise DataFileError(f"{data_file}: {what} is fixed in unknown body {body!r}")
        return Point(body=body, position=frozen(np.asarray(entry["position"], float) * s_len))

    landmarks = {name: point(raw["markers"][name], f"marker {name!r}") for name in LANDMARKS}
    st = raw["scapulothoracic"]
    if st["ellipsoid"].get("body") != "thorax":
        raise DataFileError(f"{data_file}: the scapulothoracic ellipsoid must be fixed in the thorax, not {st['ellipsoid'].get('body')!r}")
    thorax = Ellipsoid(
        body=st["ellipsoid"]["body"],
        centre=frozen(np.asarray(st["ellipsoid"]["centre"], float) * s_len),
        radii=frozen(np.asarray(st["ellipsoid"]["radii"], float) * s_len),
    )
    contacts = {name: point(st["contact_points"][name], f"contact point {name!r}") for name in ("TS", "AI")}
    conoid = {body: Point(body=body, position=frozen(np.asarray(raw["conoid"][body], float) * s_len)) for body in ("clavicle", "scapula")}
    frames = {f"{n}": p for n, p in landmarks.items()}
    frames.update({f"{n}_contact": p for n, p in contacts.items()})
    frames.update({f"conoid_{b}": p for b, p in conoid.items()})
    return {"landmarks": landmarks, "thorax": thorax, "contacts": contacts, "conoid": conoid, "frames": frames}


def _check_subject(mass_kg, height_m) -> None:
    for name, value, lo, hi in (("mass_kg", mass_kg, 20.0, 250.0), ("height_m", height_m, 1.0, 2.5)):
        if not np.isfinite(value) or not lo <= value <= hi:
            raise ValueError(f"{name}={value!r} is outside the range this model can be scaled to ({lo} to {hi})")


def _digest(files, subject: Subject) -> str:
    """sha256 of the model's files (those given) and the subject: the key of a study's results."""
    digest = hashlib.sha256()
    for path in files:
        if path is not None and path.is_file():  # (a missing one: its reader names it)
            digest.update(path.read_bytes())
    digest.update(f"mass_kg={subject.mass_kg!r};height_m={subject.height_m!r}".encode())
    return digest.hexdigest()


def _muscle_file(muscles) -> Path | None:
    if muscles is None:
        return None
    if isinstance(muscles, str) and muscles in MUSCLE_SETS:
        return _resources.muscle_set_path(muscles)
    if isinstance(muscles, (str, Path)) and Path(muscles).suffix == ".json":
        return Path(muscles)
    raise ValueError(f"muscles={muscles!r}: choose one of {', '.join(map(repr, MUSCLE_SETS))}, a muscle-set .json file, or None")


def reference_subject(data: str | Path | None = None) -> Subject:
    """The subject the data set's lengths and masses belong to (``load_model`` scales from it)."""
    return _reference_subject(_read_model_data(Path(data) if data is not None else _resources.model_data_path()))


def _reference_subject(raw: dict) -> Subject:
    return Subject(mass_kg=float(raw["reference_subject"]["mass_kg"]), height_m=float(raw["reference_subject"]["height_m"]))


def _read_model_data(path: Path) -> dict:
    try:
        raw = json.loads(path.read_text())
    except FileNotFoundError:
        raise DataFileError(f"{path}: model data file not found; regenerate it with `python tools/import_das4.py`") from None
    except json.JSONDecodeError as exc:
        raise DataFileError(f"{path}: not valid JSON ({exc.msg} at line {exc.lineno}); regenerate it with `python tools/import_das4.py`") from None
    for key in ("bodies", "markers", "scapulothoracic", "conoid", "joints", "reference_subject"):
        if key not in raw:
            raise DataFileError(f"{path}: the key {key!r} is missing; regenerate the file with `python tools/import_das4.py`")
    missing = [b for b in BODIES if b not in raw["bodies"]]
    if missing:
        raise DataFileError(f"{path}: body {missing[0]!r} is missing from 'bodies' (the model needs {', '.join(BODIES)})")
    missing = [m for m in LANDMARKS if m not in raw["markers"]]
    if missing:
        raise DataFileError(f"{path}: landmark {missing[0]!r} is missing from 'markers'")
    return raw


