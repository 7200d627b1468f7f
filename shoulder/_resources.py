"""Where the model files live, in a source tree and in an installed copy.

The repository keeps ``urdf/`` and ``meshes/`` at its top level (the design card);
the wheel carries them as ``shoulder/_data/urdf`` and ``shoulder/_data/meshes``.
"""

from __future__ import annotations

from pathlib import Path

from shoulder.errors import DataFileError

_PACKAGE_DIR = Path(__file__).resolve().parent


def data_root() -> Path:
    """Folder holding ``urdf/`` and ``meshes/``: the installed copy first, then the source tree."""
    for root in (_PACKAGE_DIR / "_data", _PACKAGE_DIR.parent):
        if (root / "urdf" / "shoulder.urdf").is_file():
            return root
    raise DataFileError(
        f"the model files urdf/shoulder.urdf were found neither in {_PACKAGE_DIR / '_data'} "
        f"(an installed copy) nor in {_PACKAGE_DIR.parent} (a source tree): reinstall shoulder, "
        "or regenerate them with `python tools/import_das4.py`"
    )


def urdf_path() -> Path:
    """The bundled skeleton, ``urdf/shoulder.urdf``."""
    return data_root() / "urdf" / "shoulder.urdf"


def model_data_path() -> Path:
    """The bundled companion data file, ``urdf/shoulder.json`` (markers, thorax, joints)."""
    return data_root() / "urdf" / "shoulder.json"


def meshes_dir() -> Path:
    """The bundled bone meshes, ``meshes/``."""
    return data_root() / "meshes"


def muscle_set_path(name: str) -> Path:
    """A bundled muscle set, ``urdf/muscles_<name>.json``."""
    return data_root() / "urdf" / f"muscles_{name}.json"
