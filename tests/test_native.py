"""The compiled kernels: how they are built and found, and the compiled paths against the numpy reference.

The wrap functions themselves run every case of tests/test_wrapping.py on both
implementations; here the whole path assembly (world points, the three obstacle types,
tangent points, force lines W and with them R) is compared pose by pose.
"""

from __future__ import annotations

import shutil

import numpy as np
import pytest

import shoulder
from shoulder.muscles import paths as muscles
from shoulder.kernels import build as _build_native
from shoulder.kernels import native

# ----------------------------------------------------------------------------- building


def test_library_name_follows_the_sources(tmp_path):
    src = tmp_path / "csrc"
    shutil.copytree(_build_native.SOURCE_DIR, src)
    before = _build_native.source_hash(src)
    assert before == _build_native.source_hash(src)
    (src / "paths.c").write_text((src / "paths.c").read_text() + "\n/* a change */\n")
    assert _build_native.source_hash(src) != before


def test_build_writes_the_library_and_reports_compiler_errors(tmp_path):
    src = tmp_path / "csrc"
    shutil.copytree(_build_native.SOURCE_DIR, src)
    lib = _build_native.build(tmp_path / "out", src)
    assert lib.name == _build_native.library_name(_build_native.source_hash(src)) and lib.stat().st_size > 0
    assert _build_native.build(tmp_path / "out", src) == lib  # already built: no work
    (src / "paths.c").write_text((src / "paths.c").read_text() + "\nthis is not C;\n")
    with pytest.raises(_build_native.BuildError, match=r"paths\.c.*error"):
        _build_native.build(tmp_path / "out", src)
    assert not list((tmp_path / "out").glob(".build-*")), "a failed build must not leave a partial library"
    assert lib.exists(), "the last good library stays until a new one replaces it"


def test_missing_compiler_says_what_to_install(monkeypatch):
    monkeypatch.setenv("CC", "no-such-compiler")
    monkeypatch.setattr(_build_native.shutil, "which", lambda name: None)
    with pytest.raises(_build_native.BuildError, match="C compiler.*install"):
        _build_native.compiler()


def test_loaded_library_matches_the_sources():
    assert native.available()
    assert native.library_hash() == _build_native.source_hash()
    assert native._STATE.path.name == _build_native.library_name(_build_native.source_hash())


# ----------------------------------------------------------------------------- paths


@pytest.fixture(scope="module", params=["quental", "delft"])
def set_and_motion(request):
    model = shoulder.load_model(muscles=request.param)
    return model, shoulder.abduction(model=model, rate_hz=20.0)


def _state_R(model, data, q, compiled: bool):
    p = muscles.evaluate_paths(model, data, q, jacobian=True, reference=not compiled)
    return p.length, p.points, p.tangents, p.wraps, p.inside, p.W, p.R


def test_compiled_paths_agree_with_the_reference(set_and_motion):
    """Every pose of the abduction: lengths, points, tangent points, flags, W and R, with warm starts on both sides."""
    model, motion = set_and_motion
    compiled, reference = model.create_data(), model.create_data()
    wrapped = 0
    for q in motion.q:
        a = _state_R(model, compiled, q, True)
        b = _state_R(model, reference, q, False)
        np.testing.assert_allclose(a[0], b[0], atol=1e-10, rtol=0)  # lengths (the ellipsoid to its Newton tolerance)
        np.testing.assert_allclose(a[1], b[1], atol=1e-15, rtol=0)
        for kind in native.OBSTACLE_ORDER:
            np.testing.assert_array_equal(a[3][kind], b[3][kind])
            np.testing.assert_array_equal(a[4][kind], b[4][kind])
            np.testing.assert_allclose(a[2][kind], b[2][kind], atol=1e-12 if kind != "ellipsoid" else 1e-9, rtol=0)
            wrapped += int(a[3][kind].sum())
        np.testing.assert_allclose(a[5], b[5], atol=1e-8, rtol=0)  # W: unit forces and their moments (m)
        np.testing.assert_allclose(a[6], b[6], atol=1e-8, rtol=0)  # R, m per rad or per m
    assert wrapped > 10 * len(motion.q)


def test_compiled_jacobian_matches_finite_differences(model):
    """R from the compiled force lines against central differences of the compiled lengths through pin.integrate."""
    import pinocchio as pin

    data = model.create_data()
    q = shoulder.abduction(model=model).q[150]
    _, R = muscles.lengths_and_jacobian(model, data, q)
    h = 1e-6
    fd = np.empty_like(R)
    for k in range(model.nv):
        dv = np.zeros(model.nv)
        dv[k] = h
        hi = muscles.bundle_lengths(model, data, pin.integrate(model.pin_model, q, dv))
        lo = muscles.bundle_lengths(model, data, pin.integrate(model.pin_model, q, -dv))
        fd[:, k] = (hi - lo) / (2 * h)
    np.testing.assert_allclose(R, fd, atol=1e-8, rtol=1e-5)


def test_workspace_is_per_model():
    quental, delft = shoulder.load_model(), shoulder.load_model(muscles="delft")
    data = quental.create_data()
    q = shoulder.abduction(model=quental).q[0]
    assert muscles.bundle_lengths(quental, data, q).shape == (69,)
    with pytest.raises(ValueError, match="another model"):
        muscles.bundle_lengths(delft, data, q)
