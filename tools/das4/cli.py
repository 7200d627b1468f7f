"""The command line of the importer: ``python tools/import_das4.py [--source DIR] [--out ROOT] [--quiet]
[--print-table]``.

DIR defaults to ``$SHOULDER_SHARED_DIR/data/das4-arm-model`` when that variable is set, else to
``<repo>/../shared/data/das4-arm-model``; ROOT defaults to the repository root. ``--print-table`` prints the
Quental muscle tables of docs/muscles.md and writes nothing. Without ``--quiet`` a summary of the derived
numbers is printed (hand, reference subject, meshes, the scapulothoracic check, the muscle sets).
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from das4.build import build
from das4.muscles import LIFT_MARGIN_M, WRAP_OBJECTS
from das4.osim import DataFileError
from das4.writers import write_files

REPO_ROOT = Path(__file__).resolve().parents[2]
DESCRIPTION = "Derive the skeleton of ``shoulder`` from the DAS4 OpenSim model."


def default_source() -> Path:
    """The DAS4 folder: ``$SHOULDER_SHARED_DIR/data/das4-arm-model``, else ``<repo>/../shared/data/das4-arm-model``."""
    shared = os.environ.get("SHOULDER_SHARED_DIR")
    if shared:
        return Path(shared) / "data" / "das4-arm-model"
    return REPO_ROOT.parent / "shared" / "data" / "das4-arm-model"


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=DESCRIPTION)
    parser.add_argument("--source", type=Path, default=None, help="folder with das4_v4.osim and Geometry/")
    parser.add_argument("--out", type=Path, default=REPO_ROOT, help="root folder for urdf/ and meshes/")
    parser.add_argument("--quiet", action="store_true", help="do not print the summary")
    parser.add_argument(
        "--print-table", action="store_true",
        help="print the Quental muscle/bundle tables (markdown, as in docs/muscles.md) and write nothing",
    )
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    """Run the import; a :class:`DataFileError` is printed to stderr and raised again."""
    args = parse_args(argv)
    source = args.source if args.source is not None else default_source()
    try:
        files, summary = build(source)
    except DataFileError as exc:
        print(f"import_das4: error: {exc}", file=sys.stderr)
        raise
    if args.print_table:
        sys.stdout.write(summary["quental_table"])
        return 0
    write_files(files, args.out)
    if not args.quiet:
        print(f"wrote {len(files)} files under {args.out}")
        print_skeleton_summary(summary)
        print_muscle_summary(summary["muscles"], summary["quental_table"])
    return 0


def print_skeleton_summary(summary: dict) -> None:
    """Hand, reference subject, meshes, corrected inertia, and the scapulothoracic check."""
    print(f"hand: {len(summary['hand_bodies'])} bodies, {summary['hand_mass']:.5f} kg lumped into the radius")
    print(
        f"reference subject: upper arm {summary['upper_arm_m']:.5f} m -> height {summary['height_m']:.4f} m; "
        f"arm {summary['arm_mass']:.4f} kg -> mass {summary['body_mass']:.2f} kg"
    )
    for mname, info in summary["meshes"].items():
        extra = f", clustered at {info['cell_m'] * 1000:g} mm" if info["cell_m"] else ""
        print(f"mesh {mname}: {info['vertices']} vertices, {info['triangles']} -> {info['triangles_out']} triangles{extra}")
    for link in summary["inertia_corrected"]:
        print(f"inertia of {link}: violated the triangle inequality, smallest principal moment raised")
    for label, (f, d) in summary["ellipsoid_distances"].items():
        print(f"ellipsoid at default pose: {label}: algebraic {f:+.4f}, distance {d * 1000:+.1f} mm")


def print_muscle_summary(ms: dict, quental_table: str) -> None:
    """The Quental set's counts, the cut heads, the wraps off segment 0, the lifted points, points inside."""
    print("muscles: 138 Delft elements; Quental set, muscle: heads (elements) -> bundles:")
    for line in quental_table.split("\n\n")[0].splitlines()[2:]:
        print("  " + line.strip("| ").replace(" | ", ": "))
    print(f"heads cut into merge-compatible runs: {', '.join(ms['non_uniform_heads']) or 'none'}")
    for name, obj, seg, bodies in ms["nontrivial_wraps"]:
        print(f"wrap {obj} of {name} on segment {seg} (points on {' -> '.join(bodies)})")
    print(f"end points lifted out of the obstacle their segment wraps over ({LIFT_MARGIN_M * 1000:g} mm outside):")
    for r in ms["lifted"]:
        print(f"  {r['element']} point {r['point']}: was {r['depth_mm']:.1f} mm inside {r['object']}, "
              f"moved {r['shift_mm']:.1f} mm")
    print("path points inside a wrap object that the element uses (cylinders taken as infinite):")
    for r in ms["inside"]:
        if r["own"]:
            extra = "" if r["within_length"] else ", beyond the cylinder's half-length"
            print(f"  {r['bundle']} point {r['point']} ({r['body']}): {r['depth_mm']:.1f} mm inside {r['object']}{extra}")
    print("path points inside another wrap object of their body (not used by the element):")
    for obj in WRAP_OBJECTS:
        rows = [r for r in ms["inside"] if not r["own"] and r["object"] == obj]
        if rows:
            deepest = max(rows, key=lambda r: r["depth_mm"])
            within = sum(r["within_length"] for r in rows)
            print(
                f"  {obj}: {len(rows)} points ({within} within its length), deepest "
                f"{deepest['depth_mm']:.1f} mm ({deepest['bundle']} point {deepest['point']}): "
                + ", ".join(dict.fromkeys(r["bundle"] for r in rows))
            )
