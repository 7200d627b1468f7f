"""Muscle paths on the model: lengths, the length Jacobian against finite differences, continuity, obstacles."""

from __future__ import annotations

import json

import numpy as np
import pinocchio as pin
import pytest

import shoulder
from shoulder.errors import DataFileError
from shoulder.muscles import lengths_and_jacobian, path_state


@pytest.fixture(scope="module", params=["quental", "delft"])
def muscle_model(request):
    return shoulder.load_model(muscles=request.param)


def test_quental_set_has_21_muscles_in_69_bundles(model):
    assert len(model.bundles) == 69 and len(model.muscles) == 21
    assert len(model.bundle_muscle) == 69 and set(model.bundle_muscle) == set(model.muscles)
    assert model.muscles[0] == "trapezius"


def test_delft_set_has_every_shoulder_and_elbow_element():
    m = shoulder.load_model(muscles="delft")
    assert len(m.bundles) == 138 and len(m.muscles) == 28
    assert m.bundles[0] == "trap_scap_1"


def test_a_workspace_belongs_to_its_model(model):
    other = shoulder.load_model(muscles="delft")
    with pytest.raises(ValueError, match="this workspace was made for another model"):
        shoulder.bundle_lengths(model, other.create_data(), model.neutral())


def test_skeleton_without_muscles(model):
    bare = shoulder.load_model(muscles=None)
    assert bare.bundles == () and bare.muscle_set is None
    with pytest.raises(ValueError, match="loaded without muscles"):
        shoulder.bundle_lengths(bare, bare.create_data(), bare.neutral())
    with pytest.raises(ValueError, match="muscles='nope'"):
        shoulder.load_model(muscles="nope")


def test_lengths_are_positive_and_finite_along_the_abduction(muscle_model, abduction_motion):
    data = muscle_model.create_data()
    L = np.array([shoulder.bundle_lengths(muscle_model, data, q) for q in abduction_motion.q[::10]])
    assert L.shape == (len(abduction_motion.q[::10]), len(muscle_model.bundles))
    assert np.all(np.isfinite(L)) and np.all(L > 0.005) and np.all(L < 0.6)


def _fd_jacobian(model, data, q, h):
    """Richardson-extrapolated central differences through pin.integrate: error O(h⁴).

    Plain central differences are not enough near a cord's lift-off, where the third derivative of
    the length is large: for bic_l over the humeral head their error is 9e-7 at h = 1e-5 and falls as
    h², so the analytic R is exact and the reference must be better, not the tolerance looser.
    """
    return (4.0 * _central(model, data, q, h / 2) - _central(model, data, q, h)) / 3.0


def _central(model, data, q, h):
    cols = []
    for k in range(model.nv):
        dv = np.zeros(model.nv)
        dv[k] = h
        plus = shoulder.bundle_lengths(model, data, pin.integrate(model.pin_model, q, dv))
        minus = shoulder.bundle_lengths(model, data, pin.integrate(model.pin_model, q, -dv))
        cols.append((plus - minus) / (2 * h))
    return np.stack(cols, axis=1)


def test_length_jacobian_matches_finite_differences_along_the_abduction(muscle_model, abduction_motion):
    """Every bundle, at frames spread over the motion: relative error ≤ 1e-6, or 1e-9 m absolute near zero.

    Richardson-extrapolated central differences with h = 2e-5: truncation O(h⁴), rounding about
    1e-16·L/h ~ 1e-12, and the ellipsoid solver's length noise divided by h stays below 1e-10 when it
    converges to machine precision.
    """
    data = muscle_model.create_data()
    for q in abduction_motion.q[::30]:
        L, R = lengths_and_jacobian(muscle_model, data, q)
        assert R.shape == (len(muscle_model.bundles), muscle_model.nv)
        np.testing.assert_allclose(L, shoulder.bundle_lengths(muscle_model, data, q), rtol=0, atol=1e-15)  # warm starts: rounding
        fd = _fd_jacobian(muscle_model, data, q, 2e-5)
        err = np.abs(R - fd)
        ok = (err <= 1e-6 * np.abs(fd)) | (err <= 1e-9)
        bad = np.argwhere(~ok)
        assert ok.all(), [
            (muscle_model.bundles[i], muscle_model.v_names[k], R[i, k], fd[i, k]) for i, k in bad[:5]
        ]


def test_length_jacobian_at_a_displaced_head(model, abduction_motion, rng):
    """With the GH translation non-zero (the clearance law's state), R still matches finite differences."""
    data = model.create_data()
    q = abduction_motion.q[120].copy()
    gh = model.joints["gh"]
    q[gh.idx_q : gh.idx_q + 3] = rng.uniform(-0.002, 0.002, 3)
    _, R = lengths_and_jacobian(model, data, q)
    fd = _fd_jacobian(model, data, q, 2e-5)
    err = np.abs(R - fd)
    assert np.all((err <= 1e-6 * np.abs(fd)) | (err <= 1e-9))


def test_lengthening_velocity_is_jacobian_times_velocity(model):
    """L̇ = R·v against central differences of L in time on a finely sampled motion."""
    m = shoulder.abduction(duration_s=3.0, rate_hz=2000.0, model=model)
    data = model.create_data()
    dt = m.t[1] - m.t[0]
    for k in range(200, m.n_frames - 200, 1000):
        _, R = lengths_and_jacobian(model, data, m.q[k])
        L_plus = shoulder.bundle_lengths(model, data, m.q[k + 1])
        L_minus = shoulder.bundle_lengths(model, data, m.q[k - 1])
        np.testing.assert_allclose(R @ m.v[k], (L_plus - L_minus) / (2 * dt), atol=1e-6)


def test_lengths_are_continuous_along_a_fine_sweep(muscle_model):
    """1000 frames of the abduction: no step in any length exceeds what its moment arms allow."""
    m = shoulder.abduction(duration_s=3.0, rate_hz=333.0, model=muscle_model)
    assert m.n_frames >= 1000
    data = muscle_model.create_data()
    L = np.array([shoulder.bundle_lengths(muscle_model, data, q) for q in m.q])
    rates = np.array([lengths_and_jacobian(muscle_model, data, q)[1] @ v for q, v in zip(m.q, m.v)])
    dt = m.t[1] - m.t[0]
    step = np.abs(np.diff(L, axis=0))
    bound = 0.5 * (np.abs(rates[1:]) + np.abs(rates[:-1])) * dt
    worst = np.unravel_index(np.argmax(step - 1.5 * bound), step.shape)
    assert np.all(step <= 1.5 * bound + 1e-7), (muscle_model.bundles[worst[1]], int(worst[0]), step[worst], bound[worst])


def test_no_path_passes_through_its_obstacles(muscle_model, abduction_motion):
    """Along the motion, no wrapped end point is inside, and every straight part stays outside the obstacle."""
    ms = muscle_model.muscle_set
    data = muscle_model.create_data()
    s = np.linspace(0.0, 1.0, 41)[1:-1]
    for q in abduction_motion.q[::15]:
        state = path_state(muscle_model, data, q)
        R_b, t_b = _body_poses(muscle_model, data, q)
        for kind, rows in ms.obstacles.items():
            assert not state.inside[kind].any(), (kind, [rows.name[i] for i in np.flatnonzero(state.inside[kind])])
            for k in range(len(rows.segment)):
                seg = rows.segment[k]
                a, b = state.points[ms.segment_start[seg]], state.points[ms.segment_start[seg] + 1]
                t1, t2 = state.tangents[kind][k]
                Rw = R_b[rows.body[k]] @ rows.rotation[k]
                tw = R_b[rows.body[k]] @ rows.translation[k] + t_b[rows.body[k]]
                for start, end in ((a, t1), (t2, b)):
                    pts = start + s[:, None] * (end - start)
                    local = (pts - tw) @ Rw
                    assert np.all(_outside(kind, local, rows.size[k], 1e-7)), (ms.bundles[ms.segment_bundle[seg]], rows.name[k])


def _body_poses(model, data, q):
    pin.forwardKinematics(model.pin_model, data.pin_data, q)
    ids = model.body_joint_ids
    return (
        np.stack([data.pin_data.oMi[j].rotation for j in ids]),
        np.stack([data.pin_data.oMi[j].translation for j in ids]),
    )


def _outside(kind, p, size, tol):
    if kind == "sphere":
        return np.linalg.norm(p, axis=-1) >= size - tol
    if kind == "cylinder":
        return np.hypot(p[..., 0], p[..., 1]) >= size - tol
    return np.sqrt(np.sum((p / size) ** 2, axis=-1)) >= 1.0 - tol / np.min(size)


def test_lengths_scale_with_the_subject(model):
    small = shoulder.load_model(mass_kg=60.0, height_m=1.60)
    L = shoulder.bundle_lengths(model, model.create_data(), model.neutral())
    L_small = shoulder.bundle_lengths(small, small.create_data(), small.neutral())
    np.testing.assert_allclose(L_small, L * 1.60 / 1.79, rtol=1e-9)


# ---------------------------------------------------------------------------------------------- bad files


@pytest.fixture
def quental_json(model, tmp_path):
    raw = json.loads(model.muscle_set.source.read_text())
    return raw, tmp_path / "muscles.json"


def _load(raw, path):
    path.write_text(json.dumps(raw))
    return shoulder.load_model(muscles=path)


def test_non_positive_force_names_the_bundle(quental_json):
    raw, path = quental_json
    raw["bundles"][3]["max_isometric_force_N"] = 0.0
    name = raw["bundles"][3]["name"]
    with pytest.raises(DataFileError, match=rf"bundle '{name}': max isometric force 0.0 N .* must be positive"):
        _load(raw, path)


def test_non_positive_fibre_length_names_the_bundle(quental_json):
    raw, path = quental_json
    raw["bundles"][5]["optimal_fibre_length_m"] = -0.01
    with pytest.raises(DataFileError, match=rf"bundle '{raw['bundles'][5]['name']}'"):
        _load(raw, path)


def test_point_on_unknown_body_names_the_bundle(quental_json):
    raw, path = quental_json
    raw["bundles"][0]["points"][0]["body"] = "femur"
    with pytest.raises(DataFileError, match=rf"bundle '{raw['bundles'][0]['name']}': a path point is fixed in unknown body 'femur'"):
        _load(raw, path)


def test_obstacle_with_non_positive_radius_is_named(quental_json):
    raw, path = quental_json
    name = next(n for n, w in raw["wrap_objects"].items() if w["type"] == "sphere")
    raw["wrap_objects"][name]["radius"] = 0.0
    with pytest.raises(DataFileError, match=rf"wrap object '{name}' has a non-positive size"):
        _load(raw, path)


def test_via_point_inside_its_obstacle_names_the_bundle(quental_json):
    raw, path = quental_json
    bundle = next(b for b in raw["bundles"] if any(raw["wrap_objects"][w["object"]]["type"] == "sphere" for w in b["wraps"]))
    wrap = next(w for w in bundle["wraps"] if raw["wrap_objects"][w["object"]]["type"] == "sphere")
    obj = raw["wrap_objects"][wrap["object"]]
    end = next(i for i in (wrap["segment"], wrap["segment"] + 1) if bundle["points"][i]["body"] == obj["body"])
    bundle["points"][end]["position"] = obj["translation"]  # the sphere's centre
    with pytest.raises(DataFileError, match=rf"bundle '{bundle['name']}': path point {end} lies inside the sphere '{wrap['object']}'"):
        _load(raw, path)


def test_calibration_table_in_the_docs_matches_the_model(model):
    """docs/muscles.md's table of normalised fibre lengths is the one the code computes."""
    from pathlib import Path

    from shoulder.muscles.calibration import fibre_length_table

    doc = (Path(__file__).resolve().parents[1] / "docs" / "muscles.md").read_text()
    start, end = "<!-- calibration-table:start -->\n", "\n<!-- calibration-table:end -->"
    assert doc[doc.index(start) + len(start) : doc.index(end)] == fibre_length_table(model)


def _fibre_span(model, motion):
    """Each bundle's normalised fibre length range over the frames of a motion, from the paths themselves."""
    from shoulder.muscles.hill import normalised_fibre_state

    data = model.create_data()
    L = np.array([shoulder.bundle_lengths(model, data, q) for q in motion.q])
    fibre = normalised_fibre_state(model.muscle_set.hill, L, np.zeros_like(L))[0]
    return fibre.min(axis=0), fibre.max(axis=0)


@pytest.mark.parametrize("subject", [{}, {"mass_kg": 60.0, "height_m": 1.62}])
def test_stored_calibration_centres_every_fibre_over_the_reference_postures(subject):
    """The calibration load_model reads from the file (written at the data set's subject and scaled here) centres
    each fibre on its optimal length over the reference postures evaluated on this model's own paths: the file,
    its scaling with the subject and the paths agree. DAS4's values do not (biceps short head at 1.04-1.57)."""
    model = shoulder.load_model(**subject)
    lo, hi = _fibre_span(model, shoulder.kinematics.reference_postures(model))
    changed = model.calibration.l0_changed
    np.testing.assert_allclose(0.5 * (lo + hi), 1.0, atol=1e-9)  # (the file keeps 12 decimals of each length)
    assert np.all(model.muscle_set.hill.tendon_slack_length_m[changed] == 0.0)
    assert np.all(model.muscle_set.hill.tendon_slack_length_m >= 0)
    raw = shoulder.load_model(calibrate=False, **subject)
    d_lo, d_hi = _fibre_span(raw, shoulder.kinematics.reference_postures(raw))
    i = model.bundles.index("bic_b_1")
    assert d_hi[i] > 1.5 and 0.5 * (d_lo[i] + d_hi[i]) > 1.25  # DAS4's biceps short head: 1.04-1.57
    assert 0.5 * (lo[i] + hi[i]) == pytest.approx(1.0, abs=1e-9)


def test_stored_calibration_is_what_the_rule_gives():
    """urdf/muscles_*.calibration.json is up to date with the paths, postures and rule (tools/calibrate_muscles.py)."""
    import json
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    sys.path.insert(0, str(root / "tools"))
    try:
        from calibrate_muscles import calibration_text
    finally:
        sys.path.pop(0)
    for name in shoulder.model.MUSCLE_SETS:
        fresh = json.loads(calibration_text(name))
        stored = json.loads((root / "urdf" / f"muscles_{name}.calibration.json").read_text())
        assert fresh["reference_postures"] == stored["reference_postures"]
        for a, b in zip(fresh["bundles"], stored["bundles"]):
            assert a["name"] == b["name"] and a["l0_changed"] == b["l0_changed"]
            for key in ("optimal_fibre_length_m", "tendon_slack_length_m", "length_min_m", "length_max_m"):
                assert abs(a[key] - b[key]) <= 1e-9, (name, a["name"], key)


def test_calibrate_to_a_motion_of_ones_own(model):
    """shoulder.calibrate centres the fibres over the motion it is given, from DAS4's values."""
    motion = shoulder.abduction(start_deg=30.0, stop_deg=90.0, rate_hz=5.0, model=model)
    own = shoulder.calibrate(model, motion)
    lo, hi = _fibre_span(own, motion)
    moved = hi - lo > 1e-6  # bundles that change length over this motion
    np.testing.assert_allclose(0.5 * (lo + hi)[moved], 1.0, atol=1e-12)
    assert own.calibration.reference == motion.source and model.calibration.reference != motion.source
    np.testing.assert_array_equal(own.muscle_set.das4_hill.tendon_slack_length_m, model.muscle_set.das4_hill.tendon_slack_length_m)


# Bundles whose elbow moment arm changes sign over 0-140° of flexion on the DAS4 paths (docs/muscles.md,
# "Elbow moment arms"): defects of the paths at the ends of the range, not of anatomy, listed so that a new one
# (or a mended one) is seen. Biceps long head: an extensor below 5° (-7.3 mm); pronator teres below 25°;
# anconeus a flexor beyond 135°.
ELBOW_SIGN_FLIPS = {"bic_l_1", "pron_teres_1", "anconeus_1", "anconeus_2"}


def test_elbow_muscles_act_as_anatomy_says_over_the_flexion_range(model):
    """Over 0-140° of elbow flexion (arm at 20° of abduction): the flexors (biceps, brachialis, brachioradialis)
    have positive flexion moment arms, the triceps negative, at every angle; the sign changes are exactly the
    listed path defects. Moment arm = −∂L/∂(flexion), from the length Jacobian."""
    from shoulder.kinematics import ANGLE_NAMES, girdle_rhythm, motion_from_angles

    flexion = np.deg2rad(np.arange(0.0, 141.0, 5.0))
    angles = np.zeros((len(flexion), len(ANGLE_NAMES)))
    elevation = np.full(len(flexion), np.deg2rad(20.0))
    angles[:, :6] = girdle_rhythm(elevation)[0]
    angles[:, ANGLE_NAMES.index("humerus_x")] = -elevation
    angles[:, ANGLE_NAMES.index("elbow_flexion")] = flexion
    angles[:, ANGLE_NAMES.index("forearm_pronation")] = np.deg2rad(90.0)
    zeros = np.zeros_like(angles)
    motion = motion_from_angles(model, np.arange(len(flexion), dtype=float), angles, zeros, zeros)
    data, hu = model.create_data(), model.joints["hu"].idx_v
    arms = np.array([-shoulder.length_jacobian(model, data, q)[:, hu] for q in motion.q])
    flips = {b for i, b in enumerate(model.bundles) if np.any(arms[:, i] > 1e-4) and np.any(arms[:, i] < -1e-4)}
    assert flips == ELBOW_SIGN_FLIPS
    for i, (b, muscle) in enumerate(zip(model.bundles, model.bundle_muscle)):
        if b in ELBOW_SIGN_FLIPS:
            continue
        if muscle in ("biceps", "brachialis", "brachioradialis"):
            assert arms[:, i].min() > 0.0, b
        if muscle == "triceps":
            assert arms[:, i].max() < 0.0, b
