"""Muscles: bundle paths with wrapping and their length Jacobian (:mod:`.paths`), Hill forces (:mod:`.hill`)."""

from shoulder.muscles.paths import (
    Paths,
    PathState,
    body_wrenches,
    bundle_lengths,
    evaluate_paths,
    length_jacobian,
    lengths_and_jacobian,
    lengths_jacobian_and_lines,
    line_coordinates,
    path_state,
)

__all__ = [
    "PathState", "Paths", "body_wrenches", "evaluate_paths", "bundle_lengths", "length_jacobian", "lengths_and_jacobian",
    "lengths_jacobian_and_lines", "line_coordinates", "path_state",
]  # fmt: skip
