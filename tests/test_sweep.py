"""Sweeps: the Dask run equals the serial one, and a killed sweep resumes with every case exactly once."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pandas as pd
import pytest

from shoulder.studies import sweep
from shoulder.studies.sweep import SpecError

SPEC = """
[study]
name = "abduction"
gh = "clearance"
rate_hz = 5

[grid]
clearance_mm = [1.0, 1.7]
stiffness_N_per_mm1_5 = [500]
head_radius_mm = [25]
muscle_strength_scale = [1.0, 1.5]
hand_mass_kg = [0.0, 1.0]
"""


@pytest.fixture(scope="module")
def spec_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("spec") / "grid.toml"
    path.write_text(SPEC)
    return path


@pytest.fixture(scope="module")
def serial(spec_file, tmp_path_factory):
    return sweep.run_sweep(spec_file, tmp_path_factory.mktemp("serial") / "out", executor="serial", progress=False)


def _numbers(df):
    return df.drop(columns=["key", "status", "error"]).to_numpy(float)


def _assert_same_figures(a, b):
    """Two summaries of the same cases solved in other processes: every figure to 1e-9, but the largest equilibrium
    residual, the solver's leftover below its 1e-6 N·m tolerance, whose value follows ProxSuite's path to it (which
    varies with a process's memory layout: with the rim's inequality rows, by a few iterations; 6.8e-7 against
    7.3e-7 seen): it is checked against that tolerance."""
    residual = "largest_residual_Nm"
    assert a[residual].max() <= 1e-6 and b[residual].max() <= 1e-6
    np.testing.assert_allclose(_numbers(a.drop(columns=[residual])), _numbers(b.drop(columns=[residual])), rtol=1e-9, atol=1e-9)


def test_spec_grid(spec_file):
    spec = sweep.read_spec(spec_file)
    assert len(spec.cases) == 8
    assert spec.varied == ("clearance_mm", "stiffness_N_per_mm1_5", "head_radius_mm", "muscle_strength_scale", "hand_mass_kg")
    assert len({c.key for c in spec.cases}) == 8
    assert spec.cases[1].parameters["hand_mass_kg"] == 1.0  # the last key varies fastest


def test_serial_summary(serial):
    s = serial.summary
    assert list(s.columns[:6]) == ["key", "clearance_mm", "stiffness_N_per_mm1_5", "head_radius_mm", "muscle_strength_scale", "hand_mass_kg"]
    assert (s["status"] == "ok").all()
    assert (s["largest_residual_Nm"] < 1e-6).all()
    # A stronger muscle set needs lower activations; a hand mass raises the GH force.
    assert (s[s.muscle_strength_scale == 1.5].peak_activation.to_numpy() < s[s.muscle_strength_scale == 1.0].peak_activation.to_numpy()).all()
    assert (s[s.hand_mass_kg == 1.0].peak_gh_force_N.to_numpy() > s[s.hand_mass_kg == 0.0].peak_gh_force_N.to_numpy()).all()
    assert (serial.folder / "summary.csv").is_file() and (serial.folder / "summary.parquet").is_file()
    back = pd.read_parquet(serial.folder / "summary.parquet")
    np.testing.assert_array_equal(_numbers(back), _numbers(s))


def test_dask_two_workers_equals_serial(spec_file, serial, tmp_path):
    report = sweep.run_sweep(spec_file, tmp_path / "dask", workers=2, progress=False)
    assert report.computed == 8 and report.reused == 0
    pids = {json.loads(p.read_text())["worker_pid"] for p in (tmp_path / "dask" / "cases").glob("*.json")}
    assert len(pids) == 2 and os.getpid() not in pids
    assert list(report.summary["key"]) == list(serial.summary["key"])
    _assert_same_figures(report.summary, serial.summary)


def test_killed_sweep_resumes_every_case_once(spec_file, serial, tmp_path):
    out = tmp_path / "killed"
    cmd = [sys.executable, "-m", "shoulder.cli", "sweep", str(spec_file), "--out", str(out), "--workers", "1", "--no-progress"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    cases = out / "cases"
    deadline = time.monotonic() + 60
    try:
        while time.monotonic() < deadline and len(list(cases.glob("*.json"))) < 2 and proc.poll() is None:
            time.sleep(0.05)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)  # the CLI and its Dask workers, mid-sweep
        proc.wait()
    done = {p.stem for p in cases.glob("*.json")}
    assert 2 <= len(done) < 8, f"{len(done)} cases finished before the kill"
    mtimes = {p.stem: p.stat().st_mtime_ns for p in cases.glob("*.json")}

    computed = []
    report = sweep.run_sweep(spec_file, out, executor="serial", progress=False, on_record=lambda r: computed.append(r["key"]))
    assert report.reused == len(done) and report.computed == 8 - len(done)
    assert not set(computed) & done and len(computed) == len(set(computed))
    assert sorted(computed + sorted(done)) == sorted(serial.summary["key"])
    assert all((cases / f"{k}.json").stat().st_mtime_ns == m for k, m in mtimes.items())  # finished ones untouched
    assert report.summary["key"].is_unique and len(report.summary) == 8
    _assert_same_figures(report.summary, serial.summary)
    again = sweep.run_sweep(spec_file, out, executor="serial", progress=False)
    assert again.computed == 0 and again.reused == 8


def test_montecarlo_is_reproducible(tmp_path):
    path = tmp_path / "mc.toml"
    path.write_text(
        '[study]\nname = "abduction"\n[montecarlo]\nn = 5\nseed = 7\n'
        'clearance_mm = { distribution = "uniform", low = 1.0, high = 2.0 }\n'
        'stiffness_N_per_mm1_5 = { distribution = "lognormal", mean = 500, sd = 50 }\n'
        'hand_mass_kg = { distribution = "choice", values = [0, 1, 2] }\n'
    )
    a, b = sweep.read_spec(path), sweep.read_spec(path)
    assert [c.key for c in a.cases] == [c.key for c in b.cases]
    values = [c.parameters["clearance_mm"] for c in a.cases]
    assert all(1.0 <= v <= 2.0 for v in values) and len(set(values)) == 5


@pytest.mark.parametrize(
    "text, fragment",
    [
        ('[study]\nname = "flexion"\n[grid]\nclearance_mm = [1]\n', "the only study"),
        ('[grid]\nglenoid_tilt = [1]\n', "[grid] glenoid_tilt: unknown parameter"),
        ('[grid]\nclearance_mm = [-1]\n', "[grid] clearance_mm = -1.0: must be > 0"),
        ('[grid]\nclearance_mm = ["a"]\n', "is not a number"),
        ('[study]\nrate_hz = 10\n', "exactly one of a [grid] and a [montecarlo]"),
        ('[montecarlo]\nn = 3\nclearance_mm = { distribution = "beta" }\n', "unknown distribution 'beta'"),
        ('[grid\n', "not valid TOML"),
    ],
)
def test_spec_errors(tmp_path, text, fragment):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(SpecError) as info:
        sweep.read_spec(path)
    assert fragment in str(info.value) and str(path) in str(info.value)


def test_strength_scale_leaves_the_model_alone(model):
    scaled = sweep.strength_scaled(model, 2.0)
    np.testing.assert_array_equal(scaled.muscle_set.hill.max_isometric_force_N, 2.0 * model.muscle_set.hill.max_isometric_force_N)
    np.testing.assert_array_equal(scaled.muscle_set.hill.optimal_fibre_length_m, model.muscle_set.hill.optimal_fibre_length_m)
    assert model.muscle_set.hill.max_isometric_force_N[0] == scaled.muscle_set.hill.max_isometric_force_N[0] / 2.0
