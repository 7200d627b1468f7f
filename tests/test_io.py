"""Motion files: every format round-trips a toolkit motion; malformed files give one clear MotionError."""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import shoulder
from shoulder import io
from shoulder.errors import MotionError, ShoulderError


@pytest.fixture(scope="module")
def motion(model):
    return shoulder.abduction(rate_hz=20, model=model, plane_deg=30.0, axial_rotation_deg=10.0)


@pytest.fixture(scope="module")
def written(motion, model, tmp_path_factory):
    folder = tmp_path_factory.mktemp("motions")
    return {fmt: io.write_motion(folder / f"abduction.{fmt}", motion, model) for fmt in io.FORMATS}


# ezc3d stores float32 coordinates: about 1e-5 mm on 100 mm, so 1e-5 degrees.
TOLERANCE_DEG = {"csv": 1e-9, "mot": 1e-9, "sto": 1e-9, "trc": 1e-9, "c3d": 1e-4}


@pytest.mark.parametrize("fmt", io.FORMATS)
def test_round_trip(fmt, written, motion, model):
    back = io.read_motion(written[fmt], model, cutoff_hz=None)
    np.testing.assert_allclose(back.t, motion.t, atol=1e-12)
    err = np.rad2deg(np.abs(back.angles - motion.angles)).max()
    assert err <= TOLERANCE_DEG[fmt], f"{fmt}: angles differ by {err:.3g}°"
    np.testing.assert_allclose(back.q, motion.q, atol=np.deg2rad(TOLERANCE_DEG[fmt]) + 1e-12)


def test_mot_with_isb_angle_names(tmp_path, motion, model):
    path = tmp_path / "isb.mot"
    io.write_opensim_table(path, "isb", ("time", *shoulder.ANGLE_NAMES), np.column_stack([motion.t, motion.angles]), in_degrees=False)
    back = io.read_motion(path, model)
    assert np.abs(back.angles - motion.angles).max() < 1e-12


def test_das4_coordinates_invert(motion, model):
    c = io.isb_to_das4_coordinates(model, motion)
    assert np.abs(io.das4_to_isb_angles(model, c) - motion.angles).max() < 1e-12


def test_markers_independent_of_laboratory_frame_and_gh_fitted(motion, model):
    lm = io.landmark_trajectories(model, motion)
    c, s = np.cos(0.7), np.sin(0.7)
    R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]) @ np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])
    lab = {k: v @ R.T + np.array([1.0, 2.0, 0.5]) for k, v in lm.items() if k != "GH"}  # no GH: fitted
    angles = io.angles_from_landmarks(model, lab)
    assert np.abs(angles - motion.angles[:, :9]).max() < 1e-9


def test_default_filter_changes_a_smooth_motion_little(written, motion, model):
    back = io.read_motion(written["trc"], model)  # 6 Hz zero-lag Butterworth
    assert "low-pass 6 Hz" in back.source
    assert np.rad2deg(np.abs(back.angles - motion.angles)).max() < 0.01


def test_lowpass_is_zero_lag():
    t = np.arange(0, 2, 0.01)
    x = np.sin(2 * np.pi * 1.0 * t)[:, None]
    y = io.lowpass(x + 0.01 * np.sin(2 * np.pi * 30 * t)[:, None], rate_hz=100, cutoff_hz=6)
    assert np.abs(y - x)[20:-20].max() < 2e-3  # no lag on the 1 Hz signal, 30 Hz removed


# ---------------------------------------------------------------------------------------------- malformed files


def _lines(path):
    return Path(path).read_text().splitlines()


def _expect(path, model, *fragments):
    with pytest.raises(MotionError) as info:
        io.read_motion(path, model, cutoff_hz=None)
    message = str(info.value)
    assert str(path) in message
    for f in fragments:
        assert f in message, message
    return message


def test_trc_missing_marker(tmp_path, written, model):
    lines = _lines(written["trc"])
    lines[3] = lines[3].replace("\tAI\t", "\tXX\t")
    (p := tmp_path / "m.trc").write_text("\n".join(lines))
    _expect(p, model, "AI", "missing")


def test_trc_gap_names_marker_and_frame(tmp_path, written, model):
    lines = _lines(written["trc"])
    names = [c for c in lines[3].split("\t")[2:] if c]
    cells = lines[6 + 4].split("\t")
    k = 2 + 3 * names.index("TS")
    cells[k] = ""
    lines[6 + 4] = "\t".join(cells)
    (p := tmp_path / "gap.trc").write_text("\n".join(lines))
    _expect(p, model, "marker TS", "frame 4")


def test_trc_wrong_units(tmp_path, written, model):
    lines = _lines(written["trc"])
    lines[2] = lines[2].replace("\tmm\t", "\tm\t")
    (p := tmp_path / "units.trc").write_text("\n".join(lines))
    _expect(p, model, "units")
    lines[2] = lines[2].replace("\tm\t", "\tfurlong\t")
    p.write_text("\n".join(lines))
    _expect(p, model, "unknown marker units 'furlong'")


def test_trc_truncated_and_nan(tmp_path, written, model):
    lines = _lines(written["trc"])
    (p := tmp_path / "short.trc").write_text("\n".join(lines[:-5]))
    _expect(p, model, "NumFrames", "truncated")
    cells = lines[8].split("\t")
    cells[5] = "nan"
    lines[8] = "\t".join(cells)
    p.write_text("\n".join(lines))
    _expect(p, model, "frame 2")


def test_mot_errors(tmp_path, written, model):
    lines = _lines(written["mot"])
    (p := tmp_path / "nounits.mot").write_text("\n".join(x for x in lines if not x.startswith("inDegrees")))
    _expect(p, model, "inDegrees")
    i = lines.index("endheader") + 1
    bad = list(lines)
    bad[i] = bad[i].replace("GH_z", "GH_q")
    p.write_text("\n".join(bad))
    _expect(p, model, "GH_z")
    bad = list(lines)
    bad[i + 3] = bad[i + 3].replace(bad[i + 3].split("\t")[4], "NaN")
    p.write_text("\n".join(bad))
    _expect(p, model, "column 'AC_y'", "frame 2")
    p.write_text("\n".join(lines[:-3]))
    _expect(p, model, "nRows", "truncated")


def test_c3d_truncated(tmp_path, written, model):
    raw = written["c3d"].read_bytes()
    (p := tmp_path / "short.c3d").write_bytes(raw[: len(raw) - 1024])
    _expect(p, model, "truncated C3D")


def test_unknown_format_and_missing_file(tmp_path, model):
    _expect(tmp_path / "x.xyz", model, "unknown motion format")
    _expect(tmp_path / "none.trc", model, "file not found")


_SUFFIXES = (".csv", ".mot", ".trc", ".c3d")


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.binary(max_size=3000), suffix=st.sampled_from(_SUFFIXES))
def test_random_bytes_give_a_motion_error(model, data, suffix):
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"random{suffix}"
        path.write_bytes(data)
        with pytest.raises(MotionError):
            io.read_motion(path, model, cutoff_hz=None)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(seed=st.integers(0, 2**32 - 1), fmt=st.sampled_from(("trc", "mot", "c3d")))
def test_corrupted_files_fail_cleanly(model, written, seed, fmt):
    """Bytes of a valid file changed at random, or the file cut short: a ShoulderError or a motion, nothing else."""
    rng = np.random.default_rng(seed)
    raw = bytearray(written[fmt].read_bytes())
    for _ in range(int(rng.integers(1, 12))):
        raw[int(rng.integers(len(raw)))] = int(rng.integers(256))
    if rng.random() < 0.3:
        raw = raw[: int(rng.integers(len(raw)))]
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"corrupt.{fmt}"
        path.write_bytes(bytes(raw))
        try:
            io.read_motion(path, model, cutoff_hz=None)
        except ShoulderError as exc:
            assert str(path) in str(exc) or "frame" in str(exc)
