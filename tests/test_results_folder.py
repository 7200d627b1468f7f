"""Results folders (shoulder.io.results_folder.write_results): layout, formats, README.txt, atomic writing, plots."""

from __future__ import annotations

import json
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest

import shoulder
from shoulder.io import results_folder as output
from shoulder.io import plots
from shoulder.analysis.stability import stability_for_results
from shoulder.kinematics.angles import humerothoracic_angles_deg
from shoulder.loadsharing import GH, solve
from shoulder.io.results_layout import FILES, FRAMES, KINDS, describe, law_kind


@pytest.fixture(scope="module")
def laws(model):
    motion = shoulder.abduction(rate_hz=5, model=model)
    return {"clearance": solve(model, motion, GH.CLEARANCE), "ideal": solve(model, motion, GH.IDEAL)}


@pytest.fixture(scope="module")
def folder(laws, tmp_path_factory):
    study = shoulder.studies.abduction_study.AbductionStudy(
        laws["ideal"].model, laws["ideal"].motion, plots.abscissa(laws["ideal"])[0], laws["ideal"], laws["clearance"]
    )
    out = tmp_path_factory.mktemp("folder") / "res"
    return output.write_results(out, laws, extra_tables={"comparison": study.comparison()}, command="test")


def _law_files(kind):
    return {d.stem for d in FILES if d.kind == kind and not d.when}


def test_layout(folder):
    top = {p.name for p in folder.iterdir()}
    assert top == {"README.txt", "metadata.json", *plots.PLOTS, "comparison.csv", "clearance", "ideal"}
    assert len(top) <= 20
    for law in ("clearance", "ideal"):
        assert {p.name for p in (folder / law).iterdir()} == set(KINDS)
        for kind in KINDS:
            assert {p.name for p in (folder / law / kind).iterdir()} == {f"{stem}.csv" for stem in _law_files(kind)}
    assert not [p for p in folder.rglob("*") if p.suffix in (".parquet", ".sto")]  # one format by default
    assert json.loads((folder / "metadata.json").read_text())["format"] == "csv"
    assert not [p for p in folder.parent.iterdir() if p.name.startswith(".")]  # no temporary left


def test_every_table_of_a_law_is_described(laws):
    tables = output.law_tables(laws["clearance"])
    assert set(tables) == {d.stem for d in FILES if d.kind and not d.when}
    assert all(law_kind(stem) in KINDS for stem in tables)


def test_tables_are_the_results(folder, laws, model):
    r = laws["clearance"]
    read = lambda path: pd.read_csv(folder / path, index_col=0)  # noqa: E731
    # CSV holds every digit (pandas writes repr): the tables read back to rounding of the text form
    np.testing.assert_allclose(read("clearance/joint/gh_force_N.csv").to_numpy(), r.gh_force_N.to_numpy(), rtol=1e-15, atol=0)
    np.testing.assert_allclose(read("clearance/kinematics/angles_deg.csv").to_numpy(), np.rad2deg(r.motion.angles), rtol=1e-15, atol=1e-13)
    elevation = read("clearance/kinematics/humerothoracic_deg.csv")["elevation"]
    np.testing.assert_allclose(elevation.iloc[[0, -1]], [13.0, 109.0], atol=1e-6)  # the abduction's ends (Quental et al. 2016)
    stability = read("ideal/joint/stability.csv")
    expected = stability_for_results(model, laws["ideal"])
    np.testing.assert_allclose(stability["stability_ratio"], expected["stability_ratio"], rtol=1e-15)
    assert read("clearance/muscles/activations.csv").columns.tolist() == list(model.bundles)
    assert read("ideal/kinematics/translation_mm.csv").abs().to_numpy().max() == 0.0  # the ideal joint's head does not move


def test_readme_describes_every_file(folder):
    text = (folder / "README.txt").read_text(encoding="utf-8")
    flat = " ".join(text.split())
    assert "muscle set quental: 21 muscles in 69 bundles" in flat and "subject 75 kg, 1.79 m" in flat and "16 frames" in flat
    assert "clearance: Hertz contact F = K δ^1.5, head radius 25 mm, clearance 1.7 mm, K = 500 N/mm^1.5" in flat
    for description in FRAMES.values():
        assert " ".join(description.split()) in flat
    files = [p for p in folder.rglob("*") if p.is_file()]
    for path in files:
        rel = path.relative_to(folder)
        if len(rel.parts) == 1:
            doc, name = describe("", rel.name), rel.name
        else:
            if rel.parts[0] != "clearance":
                continue  # the README lists the first law's folder: the others hold the same files
            doc, name = describe(rel.parts[1], rel.name), f"{rel.parts[1]}/{rel.name}"
        line = f"{name} {' '.join(doc.what.split())}"
        assert line in flat, line
        assert doc.what != describe("", "unknown").what  # every file has its own description
        for label, value in (("units", doc.units), ("frame", doc.frame)):
            assert not value or f"{line}; {label}: {value}" in flat or f"; {label}: {value}" in flat
    assert max(len(line) for line in text.splitlines()) <= 100


@pytest.mark.parametrize("table_format", ["parquet", "sto"])
def test_other_formats(laws, tmp_path, table_format):
    r = laws["clearance"]
    out = output.write_results(tmp_path / "res", {"clearance": r}, format=table_format, plots=False)
    suffixes = {p.suffix for p in (out / "clearance").rglob("*") if p.is_file()}
    text = (out / "README.txt").read_text()
    if table_format == "parquet":
        assert suffixes == {".parquet"}
        back = pd.read_parquet(out / "clearance" / "muscles" / "activations.parquet")
        pd.testing.assert_frame_equal(back, r.bundle_activations, check_exact=False, rtol=1e-15)
        assert "Tables: PARQUET" in text
    else:
        assert suffixes == {".sto", ".csv"}  # the solver table has a text column (the QP status): CSV
        assert [p.name for p in (out / "clearance").rglob("*.csv")] == ["solver.csv"]
        lines = (out / "clearance" / "muscles" / "muscle_forces_N.sto").read_text().splitlines()
        end = lines.index("endheader")
        header = dict(x.split("=") for x in lines[1:end])
        assert header["inDegrees"] == "no" and int(header["nRows"]) == r.motion.n_frames == len(lines) - end - 2
        assert lines[end + 1].split("\t") == ["time", *r.model.bundles]
        np.testing.assert_allclose(np.array(lines[-1].split("\t"), float)[1:], r.forces_N[-1], rtol=1e-15)
        assert "Tables: STO (tables with text columns, the solver's, stay CSV)" in " ".join(text.split())


def test_bad_requests_write_nothing(laws, tmp_path):
    with pytest.raises(ValueError, match="format='xlsx': choose one of csv, parquet, sto"):
        output.write_results(tmp_path / "res", laws, format="xlsx")
    with pytest.raises(ValueError, match="cannot name a file or folder"):
        output.write_results(tmp_path / "res", {"../elsewhere": laws["ideal"]})
    assert list(tmp_path.iterdir()) == []


def test_a_failure_leaves_no_half_written_folder(laws, tmp_path, monkeypatch):
    def broken(named, where):
        (where / "gh_force.png").write_bytes(b"half a plot")
        raise RuntimeError("the plots broke")

    monkeypatch.setattr(plots, "write_plots", broken)
    with pytest.raises(RuntimeError, match="the plots broke"):
        output.write_results(tmp_path / "res", laws)
    assert list(tmp_path.iterdir()) == []
    old = output.write_results(tmp_path / "old", {"ideal": laws["ideal"]}, plots=False)
    before = sorted(p.relative_to(old) for p in old.rglob("*"))
    with pytest.raises(RuntimeError):
        output.write_results(old, laws, force=True)
    assert sorted(p.relative_to(old) for p in old.rglob("*")) == before  # the old folder, untouched
    assert [p.name for p in tmp_path.iterdir()] == ["old"]


def test_plots_are_images_of_their_size(folder):
    from PIL import Image

    for name in plots.PLOTS:
        with Image.open(folder / name) as im:
            assert im.format == "PNG" and min(im.size) >= 500, (name, im.size)
        assert (folder / name).stat().st_size > 20_000, name


def test_muscle_activation_is_its_most_activated_bundle(laws, model):
    r = laws["clearance"]
    by_muscle = r.bundle_activations.T.groupby(np.asarray(model.bundle_muscle)).max().T[list(model.muscles)]
    # a maximum picks one of the values: no arithmetic, so the two agree exactly
    np.testing.assert_array_equal(plots.muscle_activations(r), by_muscle.to_numpy())


def test_plots_run_against_elevation_when_it_is_monotonic(laws, model):
    x, label = plots.abscissa(laws["ideal"])
    assert label == "humerothoracic elevation (°)" and x[0] == pytest.approx(13.0, abs=1e-6) and x[-1] == pytest.approx(109.0, abs=1e-6)
    motion = laws["ideal"].motion
    there_and_back = np.concatenate([motion.q, motion.q[::-1]])
    t = np.arange(len(there_and_back)) * 0.2
    stand_in = SimpleNamespace(model=model, motion=SimpleNamespace(q=there_and_back), t=t)
    x, label = plots.abscissa(stand_in)
    assert label == "time (s)" and np.array_equal(x, t)
    np.testing.assert_allclose(humerothoracic_angles_deg(model, model.create_data(), there_and_back)[[0, -1], 1], 13.0, atol=1e-6)
