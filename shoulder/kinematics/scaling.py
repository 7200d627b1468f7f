"""Scaling the model to a subject from a static marker trial.

Each body's scale factor is fitted from the distances between pairs of mapped markers fixed in
that body (midpoints included: a midpoint of two thorax landmarks is fixed in the thorax; the
wrist centre ``RS_US_mid`` spans two bodies and is left out): the factor is the least-squares
ratio of measured to model distances, Σ d_meas d_model / Σ d_model², over the body's pairs, each
pair's distance taken from the marker positions averaged over the static frames (missing samples
left out). Model distances are those of the unscaled DAS4 model (``urdf/shoulder.json``).

This model scales every length alike (:func:`shoulder.load_model`: by ``height_m`` over the DAS4
reference stature), so the subject file holds one length scale, the least-squares ratio over
every pair of every body, written as the stature that gives it (``height_m``), with the body
mass. The per-body factors are written beside it, as a record and a check (a body whose factor
differs much from the others points at a mislabelled marker): they are not applied.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping

import numpy as np

from shoulder.errors import MarkerMapError, MotionError
from shoulder.kinematics.marker_map import MarkerMap
from shoulder.kinematics.thorax_fit import missing_samples
from shoulder.model.markers import model_markers
from shoulder.model.model import Model, Subject
from shoulder.model.subject_file import SUBJECT_FORMAT, read_subject_file

__all__ = ["ScaleFit", "fit_scale", "read_subject", "write_subject"]

_PLAUSIBLE = (0.6, 1.6)  # a scale factor outside this range means wrong units or labels


@dataclass(frozen=True)
class ScaleFit:
    """Scale factors fitted from a static trial.

    Attributes
    ----------
    length_scale : float
        Least-squares ratio of measured to model (DAS4, unscaled) distances over every pair.
    segment_scale : dict of str to float
        The same ratio per body, over that body's pairs.
    pairs : list of dict
        Each pair: body, the two file labels, model and measured distance (m), ratio.
    reference_height_m : float
        The DAS4 reference stature the model's lengths are scaled from.
    source : str
    """

    length_scale: float
    segment_scale: Mapping[str, float]
    pairs: list
    reference_height_m: float
    source: str

    @property
    def height_m(self) -> float:
        """The stature at which :func:`shoulder.load_model` scales the model by :attr:`length_scale`, m."""
        return self.length_scale * self.reference_height_m


def fit_scale(model: Model, trajectories, marker_map: MarkerMap, *, frames: int | None = None) -> ScaleFit:
    """Fit body scale factors from a static trial (a :class:`shoulder.io.motion_files.Markers`; the first ``frames`` frames, or all).

    Raises
    ------
    MarkerMapError
        The map has no pair of markers on one body, or a mapped label is not in the file.
    MotionError
        A marker missing in every static frame, or factors that suggest wrong units or labels.
    """
    source = trajectories.source
    selected = marker_map.select(trajectories)
    table = model_markers(model)
    mean = {}
    for label, xyz in selected.items():
        xyz = np.asarray(xyz, float)[: frames or None]
        miss = missing_samples(xyz[:, None, :])[:, 0]
        if miss.all():
            raise MotionError(f"{source}: marker {label!r} is missing in every static frame")
        mean[label] = xyz[~miss].mean(axis=0)
    by_body: dict[str, list[str]] = {}
    for label in selected:
        m = table[marker_map.markers[label]]
        if len(m.bodies) == 1:
            by_body.setdefault(m.bodies[0], []).append(label)
    pairs = []
    for body, labels in by_body.items():
        for i, a in enumerate(labels):
            for b in labels[i + 1 :]:
                pa, pb = (np.mean([p.position for p in table[marker_map.markers[x]].points], axis=0) for x in (a, b))
                d_model = float(np.linalg.norm(pa - pb)) / model.length_scale
                if d_model < 0.01:
                    continue  # too close to carry a length
                d = float(np.linalg.norm(mean[a] - mean[b]))
                pairs.append({"body": body, "labels": (a, b), "model_m": d_model, "measured_m": d, "ratio": d / d_model})
    if not pairs:
        raise MarkerMapError(f"{marker_map.source}: no two mapped markers (1 cm or more apart) lie on one body, so no length can be scaled")
    segment = {}
    for body in dict.fromkeys(p["body"] for p in pairs):
        rows = [p for p in pairs if p["body"] == body]
        segment[body] = sum(p["measured_m"] * p["model_m"] for p in rows) / sum(p["model_m"] ** 2 for p in rows)
    scale = sum(p["measured_m"] * p["model_m"] for p in pairs) / sum(p["model_m"] ** 2 for p in pairs)
    lo, hi = _PLAUSIBLE
    for body, f in {**segment, "all": scale}.items():
        if not lo <= f <= hi:
            raise MotionError(f"{source}: the {body} markers are {f:.3g} times as far apart as the model's; check the file's units and the map's labels")
    reference = model.subject.height_m / model.length_scale
    return ScaleFit(length_scale=scale, segment_scale=segment, pairs=pairs, reference_height_m=reference, source=source)


def write_subject(path: str | Path, fit: ScaleFit, *, mass_kg: float) -> Path:
    """Write a subject file that :func:`read_subject` (``load_model(subject=...)``, ``--subject``) reads."""
    if not np.isfinite(mass_kg) or not 20.0 <= mass_kg <= 250.0:
        raise ValueError(f"mass_kg={mass_kg!r} is outside the range this model can be scaled to (20 to 250)")
    path = Path(path)
    record = {
        "format": SUBJECT_FORMAT,
        "mass_kg": float(mass_kg),
        "height_m": fit.height_m,
        "length_scale": fit.length_scale,
        "segment_scale_factors": dict(fit.segment_scale),
        "segment_scale_note": "fitted per body as a check; the model scales every length by length_scale",
        "pairs": [{**p, "labels": list(p["labels"])} for p in fit.pairs],
        "static_trial": fit.source,
    }
    path.write_text(json.dumps(record, indent=2) + "\n")
    return path


def read_subject(path: str | Path) -> Subject:
    """The body mass and stature of a subject file written by :func:`write_subject`."""
    mass_kg, height_m = read_subject_file(path)
    return Subject(mass_kg=mass_kg, height_m=height_m)
