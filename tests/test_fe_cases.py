"""The papers' cases: T3 stability, T1 pressure, IR/ER motion and rim-cone solve (B2), the rig (E1)."""

from __future__ import annotations

import numpy as np
import pytest

from shoulder.analysis.pressure import pressure_for_results
from shoulder.joint.glenoid import NATIVE, OSTEOARTHRITIC, stability
from shoulder.analysis.stability import stability_for_results
from shoulder.kinematics import ANGLE_NAMES
from shoulder.studies import fe_cases as fc


def test_stability_cases_table(model):
    table = fc.stability_cases(model)
    assert list(table["direction"]) == ["inferior", "posterior", "posterior"]
    inferior = table.iloc[0]
    assert inferior["stable"] and inferior["cartilage_stable"]  # paper 001: stable downward
    np.testing.assert_allclose(table["limit_N"], 750.0 * np.tan(np.deg2rad(table["rim_angle_deg"])), rtol=1e-12)
    assert (table["cartilage_limit_N"] <= table["limit_N"] + 1e-9).all()
    assert np.isnan(table.loc[~table["cartilage_stable"], "peak_MPa"]).all()


def test_t1_pressure_table():
    table = fc.t1_pressure()
    assert list(table["abduction_deg"]) == [0, 30, 60, 90, 120, 150]
    np.testing.assert_allclose(table["force_N"], [135.1, 556.3, 844.0, 873.2, 706.7, 540.1], atol=0.1)  # T1 magnitudes
    peaks = table["peak_MPa_linear"].to_numpy()
    assert int(np.argmax(peaks)) == 3  # the largest force, 90°, as in Forcades Pujol (2014)


def test_rotation_motion(model):
    m = fc.rotation_motion(model, rate_hz=5.0)
    k = ANGLE_NAMES.index("humerus_yy")
    rot = np.rad2deg(m.angles[:, k])
    assert rot[0] == pytest.approx(40.0) and rot[-1] == pytest.approx(-30.0)
    assert np.all(np.diff(rot) <= 1e-12)
    np.testing.assert_allclose(m.angle_rates[[0, -1], k], 0.0, atol=1e-12)
    np.testing.assert_allclose(np.rad2deg(-m.angles[:, ANGLE_NAMES.index("humerus_x")]), 5.0)
    with pytest.raises(ValueError, match="singular"):
        fc.rotation_motion(model, elevation_deg=0.0)


def test_rim_cone_solve_keeps_the_reaction_inside_and_balances(model):
    motion = fc.rotation_motion(model, rate_hz=1.5)  # 4 frames
    for geometry in (NATIVE, OSTEOARTHRITIC):
        res = fc.solve_with_rim_cone(model, motion, geometry.cap, max_ratio=0.5)
        assert res.residual_Nm.max() < 1e-6
        ratio = stability(geometry.cap, res.gh_force_isb_N).ratio
        assert ratio.max() <= 0.5 + 1e-6  # inscribed cone of ratio 0.5
        assert np.all(res.activations > -1e-6) and np.all(res.activations < 1 + 1e-6)


def test_experimental_shoulder(model):
    e1 = fc.experimental_shoulder(model)
    assert list(e1.muscles.index) == ["deltoid", "subscapularis", "infraspinatus", "supraspinatus"]
    assert e1.muscles.loc["deltoid", "measured_N"] == pytest.approx(110.9 + 112.5)
    assert (e1.muscles["predicted_rig_load_N"] > 0).all()
    # The rig's forces plus the weight pull the head into the glenoid: the reaction is compressive.
    assert e1.rig_reaction_N[2] > 0
    assert np.isfinite(e1.rig_moment_residual_Nm).all()


def test_stability_and_pressure_for_results(model):
    import shoulder

    motion = shoulder.abduction(start_deg=60.0, stop_deg=100.0, duration_s=0.2, rate_hz=10.0, model=model)
    results = shoulder.solve(model, motion, shoulder.GH.CLEARANCE)
    st = stability_for_results(model, results)
    p = pressure_for_results(model, results)
    assert list(p.index) == list(motion.t) and p.index.name == "time_s"
    for column in ("peak_MPa", "area_mm2", "centroid_anterior_mm", "centroid_superior_mm", "on_cap", "carried"):
        assert column in p
    carried = p["carried"].to_numpy(bool)
    assert carried.any()
    assert (p.loc[carried, "force_error_pct"] < 0.5).all()
    np.testing.assert_allclose(p["force_N"], results.gh_force_N["magnitude"], rtol=1e-12)
    assert (st["on_cap"].to_numpy() | ~carried).all()
