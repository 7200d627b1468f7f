"""The whole import: every output file from the DAS4 source folder, in memory, and a summary of it.

:func:`build` reads ``das4_v4.osim`` once and runs the steps in this order (the first problem found stops it
with :class:`das4.osim.DataFileError`): the six bodies are present; the joints, the links' inertia and the
lumped hand (:mod:`das4.skeleton`); the markers; the two muscle sets (:mod:`das4.muscles`); the reference
subject and ``urdf/shoulder.json``; the URDF; the STL meshes (:mod:`das4.meshes`); last, the scapulothoracic
check at DAS4's default pose, which is only printed. Nothing is written here: see :mod:`das4.cli`.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

from das4 import skeleton
from das4.meshes import convert_meshes, visuals
from das4.muscles import muscle_sets, quental_table
from das4.osim import OSIM_NAME, Osim
from das4.writers import json_bytes


def open_source(source: Path) -> tuple[Osim, str]:
    """The osim file of the source folder and its sha256; every link's DAS4 body must be in it."""
    osim_path = source / OSIM_NAME
    osim = Osim(osim_path)
    sha256 = hashlib.sha256(osim_path.read_bytes()).hexdigest()
    for body in skeleton.LINKS.values():
        osim.body(body)
    return osim, sha256


def build(source: Path) -> tuple[dict[str, bytes], dict]:
    """All output files (relative path -> bytes) and a summary of the derived numbers."""
    osim, sha256 = open_source(source)
    joints = skeleton.model_joints(osim)
    inertials = skeleton.link_inertials(osim)
    hand = skeleton.lumped_hand(osim)
    markers = skeleton.marker_positions(osim)
    delft, quental, muscle_summary = muscle_sets(osim, sha256)
    subject = skeleton.reference_subject(osim, joints, hand)
    doc = skeleton.model_document(osim, sha256, joints, markers, hand, subject)

    files: dict[str, bytes] = {}
    files["urdf/shoulder.urdf"] = skeleton.urdf_text(inertials, joints, sha256, visuals()).encode("utf-8")
    files["urdf/shoulder.json"] = json_bytes(doc)
    files["urdf/muscles_delft.json"] = json_bytes(delft)
    files["urdf/muscles_quental.json"] = json_bytes(quental)
    mesh_files, mesh_info = convert_meshes(osim, source / "Geometry")
    files.update(mesh_files)

    summary = {
        "hand_mass": hand["hand_mass"],
        "hand_bodies": hand["hand_bodies"],
        "inertia_sign_fixed": hand["inertia_sign_fixed"],
        **subject,
        "meshes": mesh_info,
        "ellipsoid_distances": skeleton.default_pose_distances(osim, joints),
        "masses": {k: v["mass"] for k, v in inertials.items()},
        "inertia_corrected": [k for k, v in inertials.items() if v["corrected"]],
        "muscles": muscle_summary,
        "quental_table": quental_table(quental),
    }
    return files, summary
