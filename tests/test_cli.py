"""The command line, in-process (``shoulder.cli.main``) and as ``python -m shoulder.cli``."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

import shoulder
from shoulder import cli, io


def run(capsys, *argv):
    code = cli.main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def one_line_error(err: str, *fragments) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert "Traceback" not in err
    for f in fragments:
        assert f in lines[0], lines[0]
    return lines[0]


@pytest.fixture(scope="module")
def abduction_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("cli") / "abduction"
    assert cli.main(["abduction", "--rate-hz", "5", "--hand-mass-kg", "0.5", "--out", str(out)]) == 0
    return out


def test_abduction_results_folder(abduction_dir, model):
    meta = json.loads((abduction_dir / "metadata.json").read_text())
    assert meta["model_data_sha256"] == model.data_hash
    assert meta["parameters"]["rate_hz"] == 5.0 and meta["parameters"]["hand_mass_kg"] == 0.5
    assert meta["results"]["clearance"]["options"]["hand_mass_kg"] == 0.5
    assert meta["results"]["clearance"]["options"]["joint"]["contact"]["clearance_m"] == pytest.approx(0.0017)
    assert meta["results"]["clearance"]["options"]["stability"] is True
    assert meta["command"].startswith("shoulder abduction --rate-hz 5")
    assert meta["versions"]["numpy"] == np.__version__
    for law in ("ideal", "clearance"):
        for table in ("gh_force_N", "translation_mm", "muscle_forces_N", "activations"):
            assert (abduction_dir / f"{law}_{table}.csv").is_file()
            assert (abduction_dir / f"{law}_{table}.parquet").is_file()
        assert (abduction_dir / f"{law}_muscle_forces_N.sto").is_file()
    for png in ("gh_force.png", "translation.png", "muscle_forces.png"):
        assert (abduction_dir / png).stat().st_size > 1000
    assert not [p for p in abduction_dir.parent.iterdir() if p.name.startswith(".")]  # no temporary left


def test_abduction_tables_are_the_solve(abduction_dir, model):
    motion = shoulder.abduction(rate_hz=5, model=model)
    ref = shoulder.solve(model, motion, shoulder.GH.CLEARANCE, shoulder.Options(hand_mass_kg=0.5))
    table = pd.read_csv(abduction_dir / "clearance_gh_force_N.csv", index_col=0)
    np.testing.assert_allclose(table.to_numpy(), ref.gh_force_N.to_numpy(), rtol=1e-12, atol=1e-9)
    comparison = pd.read_csv(abduction_dir / "comparison.csv", index_col=0)
    assert comparison["elevation_deg"].iloc[[0, -1]].round(6).tolist() == [13.0, 109.0]


def test_sto_files_open_as_opensim_storage(abduction_dir):
    lines = (abduction_dir / "ideal_activations.sto").read_text().splitlines()
    end = lines.index("endheader")
    assert "inDegrees=no" in lines[:end] and lines[end + 1].split("\t")[0] == "time"
    header = dict(x.split("=") for x in lines[1:end])
    assert int(header["nRows"]) == len(lines) - end - 2


def test_existing_folder_needs_force(abduction_dir, capsys):
    code, _, err = run(capsys, "abduction", "--rate-hz", "5", "--gh", "ideal", "--out", str(abduction_dir))
    assert code == 1
    one_line_error(err, "shoulder abduction: error:", "exists", "--force")


def test_solve_a_motion_file(tmp_path, model, capsys):
    motion = shoulder.abduction(rate_hz=5, model=model)
    path = io.write_motion(tmp_path / "abd.mot", motion, model)
    code, out, _ = run(capsys, "solve", str(path), "--gh", "ideal", "--out", str(tmp_path / "res"))
    assert code == 0, out
    assert "ideal GH: 16 frames" in out
    meta = json.loads((tmp_path / "res" / "metadata.json").read_text())
    assert meta["motion"]["source"] == str(path) and list(meta["results"]) == ["ideal"]


def test_workers_option_reaches_the_solve(tmp_path, model, capsys, monkeypatch):
    from shoulder import loadsharing

    seen = []
    real = loadsharing.solve
    monkeypatch.setattr(loadsharing, "solve", lambda m, mo, law, options: seen.append(options.workers) or real(m, mo, law, options))
    path = io.write_motion(tmp_path / "abd.mot", shoulder.abduction(rate_hz=5, model=model), model)
    code, out, _ = run(capsys, "solve", str(path), "--gh", "ideal", "--workers", "1")
    assert code == 0, out
    assert seen == [1]
    code, _, err = run(capsys, "solve", str(path), "--workers", "0")
    assert code == 2 and "--workers" in err


@pytest.mark.parametrize(
    "content, fragment",
    [
        (b"time_s,humerus_x\n0,1\n", "column clavicle_y_deg (or clavicle_y_rad) is missing"),
        (b"\x00\xff\x13 random bytes", "not a text CSV file"),
    ],
)
def test_solve_malformed_file_leaves_no_folder(tmp_path, capsys, content, fragment):
    path = tmp_path / "bad.csv"
    path.write_bytes(content)
    code, _, err = run(capsys, "solve", str(path), "--out", str(tmp_path / "res"))
    assert code == 1
    one_line_error(err, "shoulder solve: error:", str(path), fragment)
    assert not (tmp_path / "res").exists()
    assert [p.name for p in tmp_path.iterdir()] == ["bad.csv"]


def test_usage_errors_exit_2(capsys, tmp_path):
    code, _, err = run(capsys, "abduction", "--gh", "sideways")
    assert code == 2 and "invalid choice: 'sideways'" in err
    code, _, err = run(capsys, "abduction", "--rate-hz", "-3")
    assert code == 2 and "'-3' must be positive" in err
    code, _, err = run(capsys, "frobnicate")
    assert code == 2 and "invalid choice" in err
    code, _, err = run(capsys)
    assert code == 2 and "required" in err


def test_help(capsys):
    for command in ("abduction", "solve", "view", "sweep"):
        code, out, _ = run(capsys, command, "--help")
        assert code == 0 and f"usage: shoulder {command}" in out
    code, out, _ = run(capsys, "--help")
    assert code == 0 and "abduction" in out and "sweep" in out


def test_view(capsys, tmp_path, abduction_dir):
    code, _, err = run(capsys, "view", str(tmp_path / "nowhere"))
    assert code == 1
    import importlib.util

    if importlib.util.find_spec("shoulder.viewer") is None:
        one_line_error(err, "the viewer is not available in this version")
        return
    one_line_error(err, "no such results folder")
    code, out, err = run(capsys, "view", str(abduction_dir), "--no-browser")
    if (abduction_dir / "viewer.html").is_file():
        assert code == 0 and "viewer.html" in out
    else:
        assert code == 1
        one_line_error(err, "no viewer.html")


def test_sweep_command(tmp_path, capsys):
    spec = tmp_path / "s.toml"
    spec.write_text('[study]\nname = "abduction"\ngh = "ideal"\nrate_hz = 5\n[grid]\nhand_mass_kg = [0, 1]\n')
    code, out, err = run(capsys, "sweep", str(spec), "--serial", "--out", str(tmp_path / "sw"))
    assert code == 0, err
    assert "2 cases (2 run, 0 already done, 0 failed)" in out
    summary = pd.read_csv(tmp_path / "sw" / "summary.csv")
    assert list(summary["hand_mass_kg"]) == [0.0, 1.0]
    spec.write_text('[grid]\nhand_mass_kg = [-1]\n')
    code, _, err = run(capsys, "sweep", str(spec), "--serial", "--out", str(tmp_path / "sw2"))
    assert code == 1
    one_line_error(err, "shoulder sweep: error:", "hand_mass_kg = -1.0: must be >= 0")


def test_python_dash_m(tmp_path):
    bad = tmp_path / "bad.trc"
    bad.write_text("not a trc\n")
    proc = subprocess.run([sys.executable, "-m", "shoulder.cli", "solve", str(bad), "--out", str(tmp_path / "o")], capture_output=True, text=True)
    assert proc.returncode == 1
    one_line_error(proc.stderr, "not a .trc file")
    assert not (tmp_path / "o").exists()
    proc = subprocess.run([sys.executable, "-m", "shoulder.cli", "solve", "--help"], capture_output=True, text=True)
    assert proc.returncode == 0 and "MOTION_FILE" in proc.stdout
