"""Marker maps: from a laboratory's marker labels to the model's markers, with weights.

A map is a TOML file (read with :mod:`tomllib`)::

    up = "z"             # optional: the laboratory's vertical axis, "x", "y" or "z" (default: recognised)

    [markers]            # file label = model marker (shoulder.model.markers.model_markers)
    ij = "IJ"
    centijc7 = "IJ_C7_mid"
    centpxt8 = "PX_T8_mid"
    aa = "AA"

    [weights]            # optional, default 1
    aa = 2.0

Labels are matched after a subject prefix is dropped (``Subject:aa`` is ``aa``), as
:func:`shoulder.io.motion_files.read_marker_file` does. Every error names the map file and the label.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping

import numpy as np

from shoulder.errors import MarkerMapError
from shoulder.model.model import Model

__all__ = ["MarkerMap", "MarkerMapError", "read_marker_map"]

UP_AXES = ("x", "y", "z")


@dataclass(frozen=True)
class MarkerMap:
    """A validated marker map.

    Attributes
    ----------
    markers : dict of str to str
        File label -> model marker name.
    weights : dict of str to float
        File label -> weight (dimensionless, > 0), for every label of ``markers``.
    up : str or None
        The laboratory's vertical axis (``"x"``, ``"y"``, ``"z"``), or None to recognise it.
    source : str
        The map file (or ``"<dict>"``).
    """

    markers: Mapping[str, str]
    weights: Mapping[str, float]
    up: str | None = None
    source: str = "<dict>"

    @classmethod
    def from_dict(cls, raw: Mapping, model: Model, *, source: str = "<dict>") -> "MarkerMap":
        """A map from the parsed TOML table (or an equivalent dict), checked against ``model``'s markers."""
        from shoulder.model.markers import model_markers

        unknown_keys = sorted(set(raw) - {"markers", "weights", "up"})
        if unknown_keys:
            raise MarkerMapError(f"{source}: unknown key(s) {', '.join(map(repr, unknown_keys))}; a marker map has up, [markers] and [weights]")
        table = raw.get("markers")
        if not isinstance(table, Mapping) or not table:
            raise MarkerMapError(f"{source}: no [markers] table (file label = model marker) in the map")
        known = model_markers(model)
        markers: dict[str, str] = {}
        used: dict[str, str] = {}
        for label, target in table.items():
            if not isinstance(target, str):
                raise MarkerMapError(f"{source}: [markers] {label} = {target!r}: the model marker must be a quoted name such as \"AA\"")
            if target not in known:
                raise MarkerMapError(f"{source}: [markers] label {label!r} maps to {target!r}, which is not a model marker; the model's markers are {', '.join(known)}")
            if target in used:
                raise MarkerMapError(f"{source}: labels {used[target]!r} and {label!r} both map to model marker {target!r}; map each model marker once")
            used[target] = label
            markers[label] = target
        weights = {label: 1.0 for label in markers}
        wtable = raw.get("weights", {})
        if not isinstance(wtable, Mapping):
            raise MarkerMapError(f"{source}: 'weights' must be a table [weights] of label = number")
        for label, w in wtable.items():
            if label not in markers:
                raise MarkerMapError(f"{source}: [weights] names label {label!r}, which [markers] does not map")
            if isinstance(w, bool) or not isinstance(w, (int, float)) or not np.isfinite(w) or w <= 0:
                raise MarkerMapError(f"{source}: [weights] {label} = {w!r}: a weight must be a positive number")
            weights[label] = float(w)
        up = raw.get("up")
        if up is not None and (not isinstance(up, str) or up.lower() not in UP_AXES):
            raise MarkerMapError(f"{source}: up = {up!r}: the laboratory's vertical axis must be \"x\", \"y\" or \"z\"")
        return cls(markers=markers, weights=weights, up=None if up is None else up.lower(), source=source)

    def select(self, trajectories) -> dict[str, np.ndarray]:
        """The mapped trajectories (n, 3), m, by file label, from a :class:`shoulder.io.motion_files.Markers`; every mapped label must be in it."""
        missing = [label for label in self.markers if label not in trajectories.positions_m]
        if missing:
            have = ", ".join(trajectories.positions_m) or "no markers"
            raise MarkerMapError(f"{self.source}: label(s) {', '.join(map(repr, missing))} are not in {trajectories.source}, which has {have}")
        return {label: np.asarray(trajectories.positions_m[label], float) for label in self.markers}

    def describe(self) -> dict:
        """A JSON-ready record of the map (for a results folder's metadata)."""
        return {"source": self.source, "markers": dict(self.markers), "weights": dict(self.weights), "up": self.up}


def read_marker_map(path: str | Path, model: Model) -> MarkerMap:
    """Read and check a marker map TOML file against ``model``'s markers.

    Raises
    ------
    MarkerMapError
        A missing file, invalid TOML, no [markers] table, an unknown model marker, a weight that
        is not a positive number, a model marker mapped twice, or a bad ``up`` (names file and label).
    """
    path = Path(path)
    try:
        raw = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise MarkerMapError(f"{path}: marker map not found") from None
    except UnicodeDecodeError:
        raise MarkerMapError(f"{path}: not a text (TOML) file") from None
    except tomllib.TOMLDecodeError as exc:
        raise MarkerMapError(f"{path}: not valid TOML ({exc})") from None
    return MarkerMap.from_dict(raw, model, source=str(path))
