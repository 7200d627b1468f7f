"""The viewer of a motion: bones, muscles, the glenoid, the GH force and the humeral head's migration.

Layers, each its own module:

* :mod:`~shoulder.viewer.scene` (with :mod:`~shoulder.viewer.glenoid`, :mod:`~shoulder.viewer.poses`,
  :mod:`~shoulder.viewer.colours`, :mod:`~shoulder.viewer.meshes`): the pure scene, per-frame arrays
  computed from a model and its results; no meshcat needed.
* :mod:`~shoulder.viewer.protocol`: the scene as meshcat commands.
* :mod:`~shoulder.viewer.html`: the self-contained offline page (:func:`to_html`, :func:`write_page`):
  one skeleton, a switch between the GH laws, a time slider with the elevation, and the face-on
  close-up of the glenoid.
* :mod:`~shoulder.viewer.server`: the live meshcat viewer (:func:`view`, :class:`Viewer`).

See docs/viewer.md.
"""

from shoulder.viewer.colours import (
    NO_FIELD_COLOUR,
    NO_FIELD_RIM_COLOUR,
    PRESSURE_LIFT_M,
    PRESSURE_MAX_MPA,
    PRESSURE_STOPS,
    RIM_COLOUR,
    activation_colour,
    pressure_colour,
)
from shoulder.viewer.glenoid import (
    Closeup,
    PressureFrames,
    closeup_frames,
    default_geometry,
    pressure_frames,
)
from shoulder.viewer.html import page, page_writer, to_html, write_page
from shoulder.viewer.meshes import TriangleMesh, cluster_decimate, display_mesh
from shoulder.viewer.poses import Poses, segment_poses
from shoulder.viewer.protocol import (
    DEFAULT_VIEW,
    ROOT,
    VIEWS_M,
    Layout,
    object_commands,
    scene_commands,
    scene_paths,
    view_commands,
)
from shoulder.viewer.scene import (
    SceneFrames,
    frame_indices,
    scene_frames,
    scenes_of,
    urdf_visuals,
    wrap_arcs,
)
from shoulder.viewer.server import Viewer, view

__all__ = [
    "Closeup", "DEFAULT_VIEW", "Layout", "NO_FIELD_COLOUR", "NO_FIELD_RIM_COLOUR", "PRESSURE_LIFT_M", "PRESSURE_MAX_MPA",
    "PRESSURE_STOPS", "Poses", "PressureFrames", "RIM_COLOUR", "ROOT", "SceneFrames", "TriangleMesh", "VIEWS_M", "Viewer",
    "activation_colour", "closeup_frames", "cluster_decimate", "default_geometry", "display_mesh", "frame_indices",
    "object_commands", "page", "page_writer", "pressure_colour", "pressure_frames", "scene_commands", "scene_frames", "scene_paths",
    "scenes_of", "segment_poses", "to_html", "urdf_visuals", "view", "view_commands", "wrap_arcs", "write_page",
]  # fmt: skip
