#!/usr/bin/env python3
"""Derive the skeleton of ``shoulder`` from the DAS4 OpenSim model: the command.

Usage::

    python tools/import_das4.py [--source DIR] [--out ROOT] [--quiet] [--print-table]

DIR defaults to ``$SHOULDER_SHARED_DIR/data/das4-arm-model`` when that
variable is set, else to ``<repo>/../shared/data/das4-arm-model``; ROOT
defaults to the repository root. ``--print-table`` prints the Quental
muscle tables of docs/muscles.md and writes nothing.

The importer is the package ``tools/das4`` (osim, writers, skeleton, meshes,
muscles, build, cli; see its docstring); it needs only the standard library
and NumPy and never imports ``shoulder``. This file puts ``tools/`` on the
module path, so that it runs (or loads) the same from any folder.
"""

from __future__ import annotations

import sys
from pathlib import Path

_TOOLS = str(Path(__file__).resolve().parent)
if _TOOLS not in sys.path:
    sys.path.insert(0, _TOOLS)

from das4.cli import main  # noqa: E402  (after the path above)
from das4.osim import DataFileError  # noqa: E402

__all__ = ["DataFileError", "main"]

if __name__ == "__main__":
    try:
        sys.exit(main())
    except DataFileError:
        sys.exit(1)
