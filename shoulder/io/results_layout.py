"""The shape of a results folder, and the one table of descriptions its ``README.txt`` is made from.

A results folder (:func:`shoulder.io.results_folder.write_results`) holds, at its top level, this README,
``metadata.json``, the viewer's page, the plots and the study's own tables (the abduction's
``comparison``); and one folder per GH law (``ideal/``, ``clearance/``), each with the law's tables by
kind: ``kinematics/``, ``muscles/``, ``joint/``, ``solver/``. Every file is described once, in
:data:`FILES`; :func:`readme` writes the README from it, listing the files the folder really holds.
"""

from __future__ import annotations

import textwrap
from dataclasses import dataclass
from pathlib import Path

__all__ = ["FILES", "FORMATS", "FRAMES", "KINDS", "FileDoc", "describe", "law_kind", "readme"]

FORMATS = ("csv", "parquet", "sto")
"""Table formats: CSV (the default), Parquet (needs pyarrow) and OpenSim storage (.sto, numeric tables only)."""

KINDS = ("kinematics", "muscles", "joint", "solver")
"""The sub-folders of a law's folder, in the README's order."""

ISB_SCAPULA = "scapula ISB"
ISB_PROXIMAL = "proximal ISB"
THORAX_RELATIVE = "thorax-relative ISB angles"
GLENOID_FACE = "glenoid face"

FRAMES = {
    ISB_SCAPULA: "axes of the scapula's ISB frame (Wu et al. 2005): x anterior, y superior, z lateral",
    ISB_PROXIMAL: "the ISB frame of the joint's proximal body (thorax, clavicle, humerus; the ulna's body frame for RU)",
    THORAX_RELATIVE: "Euler angles of each body relative to the thorax, ISB sequences (Wu et al. 2005)",
    GLENOID_FACE: "the glenoid seen face-on, from lateral: anterior to the right, superior up, centre on the glenoid axis",
}
"""The frames the descriptions name, spelt out once in the README."""


@dataclass(frozen=True)
class FileDoc:
    """One file of a results folder: where it goes, what it is, its units and its frame.

    ``kind`` is the sub-folder of a law's folder (one of :data:`KINDS`), ``""`` for a file at the top
    level; ``stem`` the file's name without its suffix (with it for plots and pages).
    """

    kind: str
    stem: str
    what: str
    units: str = ""
    frame: str = ""
    when: str = ""  # a file only some folders hold ("reserves": a solve with reserve actuators)


FILES: tuple[FileDoc, ...] = (
    # ---------------------------------------------------------------- the top level
    FileDoc("", "README.txt", "this file: what each file is, its units and frames"),
    FileDoc("", "metadata.json", "what was run: command, model data hash, subject, muscle set, motion, every option of "
            "each solve, the study's parameters, peak figures, parts skipped, package versions"),  # fmt: skip
    FileDoc("", "viewer.html", "the animated 3-D scene, one offline page: open it in a browser"),
    FileDoc("", "ik_residuals_mm", "inverse kinematics: per frame and mapped marker, the distance between the measured and the model marker (NaN in a gap)", "mm"),
    FileDoc("", "ik_coordinates.mot", "inverse kinematics: the solved coordinates, an OpenSim motion file (DAS4 coordinate names)", "deg"),
    FileDoc("", "ik_angles.csv", "inverse kinematics: the solved ISB angles (the table shoulder.read_angles_csv reads)", "deg"),
    FileDoc("", "ik_residuals.png", "inverse kinematics: the residual of each marker over time", "mm"),
    FileDoc("", "gh_force.png", "GH reaction (force of the glenoid on the humerus): components and magnitude", "N", ISB_SCAPULA),
    FileDoc("", "translation.png", "head-centre translation from the glenoid centre, and its path in the glenoid plane", "mm", ISB_SCAPULA),
    FileDoc("", "muscle_forces.png", "the ten strongest muscles (sum of their bundles)", "N"),
    FileDoc("", "activations.png", "heat map of each muscle's activation (its most activated bundle) over the motion", "0-1"),
    FileDoc("", "glenoid_force.png", "where the GH force's line meets the glenoid, seen face-on, with the glenoid rim",
            "mm", GLENOID_FACE),  # fmt: skip
    FileDoc("", "stability.png", "stability ratio of the GH force over the motion: tan θ / tan α, 1 at the glenoid rim", "1"),
    FileDoc("", "comparison", "per frame: elevation, GH force of both laws and their difference, largest bundle "
            "force difference, total muscle forces, the clearance law's head translation",
            "deg, N, %, mm (in the column names)", ISB_SCAPULA),  # fmt: skip
    # ---------------------------------------------------------------- a law's folder
    FileDoc("kinematics", "angles_deg", "the motion's coordinates: clavicle and scapula Y-X-Z, humerus Y-X-Y Euler angles, "
            "elbow flexion and forearm pronation", "deg", THORAX_RELATIVE),  # fmt: skip
    FileDoc("kinematics", "humerothoracic_deg", "plane of elevation, elevation (positive raised) and axial rotation of the humerus",
            "deg", "humerus relative to the thorax, ISB Y-X-Y"),  # fmt: skip
    FileDoc("kinematics", "translation_mm", "head centre relative to the glenoid centre (0 for the ideal joint)", "mm", ISB_SCAPULA),
    FileDoc("muscles", "muscle_forces_N", "tension of every bundle (column = bundle)", "N"),
    FileDoc("muscles", "activations", "activation of every bundle", "0-1"),
    FileDoc("muscles", "muscle_totals_N", "force of every muscle: the sum of its bundles", "N"),
    FileDoc("joint", "gh_force_N", "GH reaction, the force of the glenoid on the humerus, and its magnitude", "N", ISB_SCAPULA),
    FileDoc("joint", "contact", "GH contact: head-centre distance |d|, penetration |d| − clearance (0 for the ideal joint), "
            "contact force", "mm, N"),  # fmt: skip
    FileDoc("joint", "stability", "GH force against the glenoid rim (native rim, Churchill et al. 2001, on the law's "
            "sphere): its angle to the glenoid axis, the rim's angle in its azimuth, the azimuth (0 anterior, 90 superior), "
            "stability ratio (1 at the rim), on_cap (1 inside)",
            "deg, 1", GLENOID_FACE),  # fmt: skip
    FileDoc("joint", "rim", "the GH reaction on the solve's glenoid: stability ratio (1 at the rim), the contact point on the cap, its azimuth (0 anterior, 90 superior) and the rim cone's binding facet (-1 none)", "mm, deg", ISB_SCAPULA),
    FileDoc("joint", "thorax_forces_N", "normal forces of the thorax on the scapula at TS and AI (along the thorax ellipsoid's normal)", "N"),
    FileDoc("joint", "reaction_sc", "force and moment of the thorax on the clavicle at SC", "N, N·m", ISB_PROXIMAL),
    FileDoc("joint", "reaction_ac", "force and moment of the clavicle on the scapula at AC", "N, N·m", ISB_PROXIMAL),
    FileDoc("joint", "reaction_hu", "force and moment of the humerus on the ulna at the elbow (HU)", "N, N·m", ISB_PROXIMAL),
    FileDoc("joint", "reaction_ru", "force and moment of the ulna on the radius (RU)", "N, N·m", ISB_PROXIMAL),
    FileDoc("solver", "solver", "per frame: Hertz iterations, QP iterations, the last QP's status, equilibrium residual", "N·m"),
    FileDoc("solver", "residual_Nm", "largest equilibrium residual per frame (N on the GH translation rows)", "N·m"),
    FileDoc("solver", "reserves", "with --reserves: the reserve actuators' generalised force per coordinate, what the muscles could not supply", "N·m (N on translations)", when="reserves"),
)
"""Every file a results folder may hold, in the README's order."""

_BY_KEY = {(d.kind, d.stem): d for d in FILES}


def describe(kind: str, name: str) -> FileDoc:
    """The description of a file by its name or stem (``kind`` ``""`` at the top level); a plain one for a table
    not in :data:`FILES`."""
    stem = Path(name).stem
    return _BY_KEY.get((kind, name)) or _BY_KEY.get((kind, stem)) or FileDoc(kind, stem, "a table of the study (units in its column names)")


def law_kind(stem: str) -> str:
    """The sub-folder of a law's folder for the table ``stem`` (``other`` for a table not in :data:`FILES`)."""
    return next((d.kind for d in FILES if d.kind and d.stem == stem), "other")


def _entry(name: str, doc: FileDoc, width: int) -> list[str]:
    text = doc.what + "".join(f"; {label}: {value}" for label, value in (("units", doc.units), ("frame", doc.frame)) if value)
    return textwrap.wrap(text, 100, initial_indent=f"  {name:<{width}}  ", subsequent_indent=" " * (width + 4), break_on_hyphens=False)


def readme(folder: Path, header: list[str], laws: list[str], table_format: str) -> str:
    """The README.txt of the results ``folder`` (a finished folder, or its temporary copy).

    Parameters
    ----------
    folder : Path
        The folder whose files are listed (only the files it holds, and README.txt).
    header : list of str
        Lines about the run (model, subject, motion, laws), placed first.
    laws : list of str
        The names of the law folders, whose first one is listed (they all hold the same files).
    table_format : str
        The format asked for (one of :data:`FORMATS`).
    """
    order = {d.stem: i for i, d in enumerate(FILES) if not d.kind}
    top = sorted({p.name for p in folder.iterdir() if p.is_file()} | {"README.txt"}, key=lambda n: (order.get(describe('', n).stem, len(order)), n))
    first = folder / laws[0] if laws else None
    rank = {(d.kind, d.stem): i for i, d in enumerate(FILES)}
    inner = [
        (kind, path) for kind in (*KINDS, "other") if first is not None and (first / kind).is_dir()
        for path in sorted((first / kind).iterdir(), key=lambda p: (rank.get((kind, p.stem), len(rank)), p.name))
    ]  # fmt: skip
    width = min(34, max(len(n) for n in top + [f"{kind}/{path.name}" for kind, path in inner]))
    lines = [wrapped for line in header for wrapped in textwrap.wrap(line, 100, subsequent_indent=" " * 9)] + [""]
    stays_csv = " (tables with text columns, the solver's, stay CSV)" if table_format == "sto" else ""
    lines += textwrap.wrap(
        f"Tables: {table_format.upper()}{stays_csv}; one row per frame, the first column time_s (s); units are in the "
        "file and column names. Degrees and mm are for reading; the model works in SI units.", 100)  # fmt: skip
    lines += ["", "Frames"]
    for name, text in FRAMES.items():
        lines += textwrap.wrap(text, 100, initial_indent=f"  {name:<{width}}  ", subsequent_indent=" " * (width + 4))
    lines += ["", "Top level"]
    for name in top:
        lines += _entry(name, describe("", name), width)
    if inner:
        lines += ["", f"{', '.join(law + '/' for law in laws)}: one folder per GH law, the same files in each"]
        for kind, path in inner:
            lines += _entry(f"{kind}/{path.name}", describe(kind, path.name), width)
    return "\n".join(lines) + "\n"
