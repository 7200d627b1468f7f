"""The command line, in-process (``shoulder.cli.main``) and as ``python -m shoulder.cli``."""

from __future__ import annotations

import contextlib
import io as text_io
import json
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

import shoulder
from shoulder import cli
from shoulder import demo
from shoulder.io import motion_files as io
from shoulder.io import plots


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
def abduction_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("cli") / "abduction"
    printed = text_io.StringIO()
    with contextlib.redirect_stdout(printed):
        assert cli.main(["abduction", "--rate-hz", "5", "--hand-mass-kg", "0.5", "--out", str(out)]) == 0
    return out, printed.getvalue()


@pytest.fixture(scope="module")
def abduction_dir(abduction_run):
    return abduction_run[0]


def test_abduction_results_folder(abduction_dir, model):
    meta = json.loads((abduction_dir / "metadata.json").read_text())
    assert meta["model_data_sha256"] == model.data_hash
    assert meta["parameters"]["rate_hz"] == 5.0 and meta["parameters"]["hand_mass_kg"] == 0.5
    assert meta["results"]["clearance"]["options"]["hand_mass_kg"] == 0.5
    assert meta["results"]["clearance"]["options"]["joint"]["contact"]["clearance_m"] == pytest.approx(0.0017)
    assert meta["results"]["clearance"]["options"]["stability"] is True
    assert meta["command"].startswith("shoulder abduction --rate-hz 5")
    assert meta["versions"]["numpy"] == np.__version__
    assert meta["format"] == "csv"
    for law in ("ideal", "clearance"):
        for table in ("joint/gh_force_N", "kinematics/translation_mm", "muscles/muscle_forces_N", "muscles/activations", "joint/stability"):
            assert (abduction_dir / law / f"{table}.csv").is_file()
    assert not [p for p in abduction_dir.rglob("*") if p.suffix in (".parquet", ".sto")]  # CSV only, by default
    for png in plots.PLOTS:
        assert (abduction_dir / png).stat().st_size > 1000
    top = sorted(p.name for p in abduction_dir.iterdir())
    assert len(top) <= 20 and {"README.txt", "metadata.json", "comparison.csv", "clearance", "ideal"} <= set(top)
    assert "joint/gh_force_N.csv" in (abduction_dir / "README.txt").read_text()
    assert not [p for p in abduction_dir.parent.iterdir() if p.name.startswith(".")]  # no temporary left


def test_abduction_says_what_it_ran(abduction_run):
    out, printed = abduction_run
    lines = printed.splitlines()
    assert lines[0] == "model    DAS4 upper limb, muscle set quental: 21 muscles in 69 bundles; subject 75 kg, 1.79 m"
    assert lines[1].startswith("motion   shoulder.abduction(start_deg=13.0, stop_deg=109.0, duration_s=3.0, rate_hz=5.0)")
    flat = " ".join(printed.split())
    assert "GH laws clearance: Hertz contact F = K δ^1.5, head radius 25 mm, clearance 1.7 mm, K = 500 N/mm^1.5" in flat
    assert "ideal: a ball joint, the head centre fixed at the glenoid centre" in flat
    assert "options hand mass 0.5 kg, thorax contact unilateral" in flat
    assert "solved clearance and ideal in" in flat and "clearance GH: 16 frames" in flat
    assert f"results written to {out}" in printed and f"{out}/README.txt: what each file is, its units and frames" in printed


def test_abduction_tables_are_the_solve(abduction_dir, model):
    motion = shoulder.abduction(rate_hz=5, model=model)
    ref = shoulder.solve(model, motion, shoulder.GH.CLEARANCE, shoulder.Options(hand_mass_kg=0.5))
    table = pd.read_csv(abduction_dir / "clearance" / "joint" / "gh_force_N.csv", index_col=0)
    np.testing.assert_allclose(table.to_numpy(), ref.gh_force_N.to_numpy(), rtol=1e-12, atol=1e-9)
    comparison = pd.read_csv(abduction_dir / "comparison.csv", index_col=0)
    assert comparison["elevation_deg"].iloc[[0, -1]].round(6).tolist() == [13.0, 109.0]


def test_existing_folder_needs_force(abduction_dir, capsys):
    code, _, err = run(capsys, "abduction", "--rate-hz", "5", "--gh", "ideal", "--out", str(abduction_dir))
    assert code == 1
    one_line_error(err, "shoulder abduction: error:", "exists", "--force")


def test_solve_a_motion_file(tmp_path, model, capsys):
    motion = shoulder.abduction(rate_hz=5, model=model)
    path = io.write_motion(tmp_path / "abd.mot", motion, model)
    code, out, _ = run(capsys, "solve", str(path), "--gh", "ideal", "--motion-format", "mot", "--format", "sto", "--out", str(tmp_path / "res"))
    assert code == 0, out
    assert "ideal GH: 16 frames" in out and "GH law   ideal: a ball joint" in out
    meta = json.loads((tmp_path / "res" / "metadata.json").read_text())
    assert meta["motion"]["source"] == str(path) and list(meta["results"]) == ["ideal"] and meta["format"] == "sto"
    # --format sto: OpenSim storage files, a time column, inDegrees=no, one row per frame
    lines = (tmp_path / "res" / "ideal" / "muscles" / "activations.sto").read_text().splitlines()
    end = lines.index("endheader")
    assert "inDegrees=no" in lines[:end] and lines[end + 1].split("\t")[0] == "time"
    header = dict(x.split("=") for x in lines[1:end])
    assert int(header["nRows"]) == len(lines) - end - 2 == 16
    assert (tmp_path / "res" / "ideal" / "solver" / "solver.csv").is_file()  # a text column (the QP status): CSV


def test_parquet_without_pyarrow_is_refused_before_solving(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "pyarrow", None)  # import pyarrow raises ImportError
    monkeypatch.setattr(shoulder.loadsharing, "solve", lambda *a, **k: pytest.fail("solved before refusing the format"))
    code, _, err = run(capsys, "abduction", "--rate-hz", "5", "--format", "parquet", "--out", str(tmp_path / "res"))
    assert code == 1
    one_line_error(err, "shoulder abduction: error:", "Parquet tables need pyarrow: pip install 'shoulder[tables]'")
    assert list(tmp_path.iterdir()) == []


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
        examples = out[out.index("examples:") :].splitlines()
        assert examples[1].startswith(f"  shoulder {command} "), examples  # the epilog keeps its lines
    code, out, _ = run(capsys, "abduction", "--help")
    assert "--format {csv,parquet,sto}" in out and "shoulder abduction --out results/abduction" in out
    code, out, _ = run(capsys, "--help")
    assert code == 0 and "abduction" in out and "sweep" in out


def test_version(capsys):
    code, out, _ = run(capsys, "--version")
    assert code == 0 and out == f"shoulder {shoulder.__version__}\n"


def test_demo_says_what_it_ran_in_one_screen(tmp_path, capsys):
    out = tmp_path / "results"
    assert demo.main(["--rate-hz", "5", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    lines = printed.splitlines()
    assert len(lines) <= 40, printed
    assert lines[0] == f"shoulder {shoulder.__version__}: the abduction study of Quental et al. (2016), with both GH laws"
    flat = " ".join(printed.split())
    for fragment in (
        "model DAS4 upper limb, muscle set quental: 21 muscles in 69 bundles; subject 75 kg, 1.79 m",
        "shoulder.abduction(start_deg=13.0, stop_deg=109.0, duration_s=3.0, rate_hz=5.0); 16 frames at 5 Hz, 0 to 3 s",
        "GH laws clearance: Hertz contact F = K δ^1.5, head radius 25 mm, clearance 1.7 mm, K = 500 N/mm^1.5",
        "ideal: a ball joint", "options hand mass 0 kg", "time model loaded (with its stored calibration) in", "both laws solved in",
        f"outputs written to {out}/", f"{out}/README.txt: what each file is", f"{out}/: 6 plots",
        f"{out}/{{clearance/,ideal/}}: tables (csv) in kinematics/, muscles/, joint/, solver/",
    ):  # fmt: skip
        assert fragment in flat, fragment
    assert (out / "README.txt").is_file() and (out / "comparison.csv").is_file()
    if (out / "viewer.html").is_file():
        assert f"{out}/viewer.html: open it in a browser" in flat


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
