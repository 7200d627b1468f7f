"""The Delft set's lengths and moment arms against OpenSim 4.6 on the original DAS4 file.

Both models are put in the same joint angles (DAS4's coordinates map exactly onto our joints'
ISB-axis Euler angles, docs/data.md), the skeleton at DAS4's own size (no subject scaling) and
DAS4's path points. Where no wrap is involved the two must agree to rounding: this checks the
importer's frames, the joint mapping and our kinematics end to end. Where a cord wraps, the two
wrapping algorithms are compared. The 15 end points that the importer lifts out of their own
cylinder (triceps and supinator) are left out of the comparison: OpenSim skips those wraps.
Measured values are in docs/muscles.md ("Against OpenSim").
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest

import shoulder
from shoulder.math.rotations import euler_to_matrix, matrix_to_quaternion

osim = pytest.importorskip("opensim", reason="OpenSim is not installed (pip install opensim): this optional cross-check needs it")
pytestmark = [pytest.mark.slow, pytest.mark.opensim]

REPO = Path(__file__).resolve().parents[2]
COORDINATES = ("SC_y", "SC_z", "SC_x", "AC_y", "AC_z", "AC_x", "GH_y", "GH_z", "GH_yy", "EL_x", "PS_y")
LIFTED = {f"tric_long_{i}" for i in (1, 2)} | {f"tric_med_{i}" for i in range(1, 6)} | {f"tric_lat_{i}" for i in range(1, 6)} | {f"supinator_{i}" for i in (3, 4, 5)}


def _osim_file() -> Path:
    shared = Path(os.environ.get("SHOULDER_SHARED_DIR", REPO.parent / "shared"))
    path = shared / "data" / "das4-arm-model" / "das4_v4.osim"
    if not path.is_file():
        pytest.skip(f"{path} not found: the OpenSim comparison needs the DAS4 source data (set SHOULDER_SHARED_DIR)")
    return path


class _Pair:
    """Our Delft model at DAS4's size and the OpenSim model, driven by DAS4 coordinates."""

    def __init__(self):
        ref = json.loads((REPO / "urdf" / "shoulder.json").read_text())["reference_subject"]
        self.model = shoulder.load_model(mass_kg=ref["mass_kg"], height_m=ref["height_m"], muscles="delft", calibrate=False)
        assert self.model.length_scale == pytest.approx(1.0, abs=1e-12)
        self.data = self.model.create_data()
        self.osim = osim.Model(str(_osim_file()))
        self.state = self.osim.initSystem()
        self.coords = self.osim.getCoordinateSet()
        self.muscles = self.osim.getMuscles()

    def q(self, c):
        m = self.model
        q = m.neutral()
        for joint, k, seq in (("sc", 0, "YXZ"), ("ac", 3, "YXZ"), ("gh", 6, "YXY")):
            rotation = euler_to_matrix(np.array([c[k], -c[k + 1], c[k + 2]]), seq)  # file y, z, x|y → ISB Y, −X, Z|Y
            j = m.joints[joint]
            i = j.idx_q if j.kind == "spherical" else j.idx_q + 3
            q[i : i + 4] = matrix_to_quaternion(rotation[None])[0]
        q[m.joints["hu"].idx_q], q[m.joints["ru"].idx_q] = c[9], c[10]
        return q

    def set(self, c):
        for name, value in zip(COORDINATES, c):
            self.coords.get(name).setValue(self.state, float(value), False)
        self.osim.realizePosition(self.state)

    def lengths(self, c):
        self.set(c)
        theirs = np.array([self.muscles.get(b).getLength(self.state) for b in self.model.bundles])
        return shoulder.bundle_lengths(self.model, self.data, self.q(c)), theirs

    def moment_arms(self, c, coordinate, h=1e-6):
        i = COORDINATES.index(coordinate)
        plus, minus = np.array(c, float), np.array(c, float)
        plus[i] += h
        minus[i] -= h
        ours = -(shoulder.bundle_lengths(self.model, self.data, self.q(plus)) - shoulder.bundle_lengths(self.model, self.data, self.q(minus))) / (2 * h)
        self.set(c)
        theirs = np.array([self.muscles.get(b).computeMomentArm(self.state, self.coords.get(coordinate)) for b in self.model.bundles])
        return ours, theirs

    def abduction_coordinates(self, rate_hz=5.0):
        m = self.model
        ja = shoulder.joint_angles(m, shoulder.abduction(model=m, rate_hz=rate_hz))
        flip = np.array([1.0, -1.0, 1.0])
        return np.column_stack([ja["sc"] * flip, ja["ac"] * flip, ja["gh"] * flip, ja["hu"], ja["ru"]])


@pytest.fixture(scope="module")
def pair():
    return _Pair()


@pytest.fixture(scope="module")
def masks(pair):
    ms = pair.model.muscle_set
    wrapped = np.zeros(len(pair.model.bundles), bool)
    for rows in ms.obstacles.values():
        wrapped[ms.segment_bundle[rows.segment]] = True
    lifted = np.array([b in LIFTED for b in pair.model.bundles])
    return wrapped, lifted


def _poses(pair):
    default = np.array([pair.coords.get(n).getDefaultValue() for n in COORDINATES])
    offsets = (
        np.zeros(11),
        np.array([0.1, -0.05, 0.1, 0.05, 0.05, -0.05, 0.2, 0.4, 0.2, 0.5, 0.8]),
        np.array([-0.1, 0.1, 0.2, 0.1, -0.1, 0.1, -0.3, 0.9, -0.3, 1.2, 1.5]),
    )
    return [default + o for o in offsets] + list(pair.abduction_coordinates())


def test_unwrapped_paths_agree_to_rounding(pair, masks):
    """No wrap: the same points in the same poses, so the lengths must agree to 1e-9 m (seen: 1e-13 m)."""
    wrapped, _ = masks
    assert (~wrapped).sum() == 35
    for c in _poses(pair):
        ours, theirs = pair.lengths(c)
        np.testing.assert_allclose(ours[~wrapped], theirs[~wrapped], rtol=0, atol=1e-9)


def test_wrapped_paths_agree_with_opensim(pair, masks):
    """Wrapped cords: median difference ≤ 1e-6 m, every one within 1 mm (seen: 6e-12 m and 0.64 mm).

    The largest difference is subscap_2, a three-point path: OpenSim chooses at run time which
    segment wraps, our importer fixes it per element (docs/muscles.md).
    """
    wrapped, lifted = masks
    compare = wrapped & ~lifted
    for c in _poses(pair):
        ours, theirs = pair.lengths(c)
        diff = np.abs(ours - theirs)[compare]
        assert np.median(diff) <= 1e-6
        assert diff.max() <= 1e-3, pair.model.bundles[int(np.flatnonzero(compare)[np.argmax(diff)])]


@pytest.mark.parametrize("coordinate", ["GH_z", "GH_y", "SC_y", "AC_y", "EL_x"])
def test_moment_arms_agree_with_opensim(pair, masks, coordinate):
    """Moment arms about DAS4's coordinates at mid-abduction: median ≤ 1e-6 m, every one within 2 mm."""
    _, lifted = masks
    c = pair.abduction_coordinates()[9]
    ours, theirs = pair.moment_arms(c, coordinate)
    diff = np.abs(ours - theirs)[~lifted]
    assert np.median(diff) <= 1e-6
    assert diff.max() <= 2e-3, pair.model.bundles[int(np.flatnonzero(~lifted)[np.argmax(diff)])]
