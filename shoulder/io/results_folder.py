"""Results folders: every table of one or more :class:`~shoulder.loadsharing.Results`, written atomically.

:func:`write_results` writes, into a temporary sibling folder that is renamed into place at
the end (so a crash never leaves a half-written folder)::

    README.txt           what each file is, its units and frames (shoulder.results_layout)
    metadata.json        the model data's hash, subject, muscle set, motion, every option of the solve,
                         every parameter given, package versions, the command
    viewer.html          the viewer's offline page (when shoulder.viewer and meshcat are there)
    *.png                the plots (shoulder.plots; when matplotlib is installed)
    comparison.csv       the study's own tables (extra_tables)
    <law>/               one folder per GH law (ideal, clearance, or the key given):
        kinematics/      angles_deg, humerothoracic_deg, translation_mm
        muscles/         muscle_forces_N, activations, muscle_totals_N
        joint/           gh_force_N, contact, stability, thorax_forces_N, reaction_sc, _ac, _hu, _ru
        solver/          solver, residual_Nm

Tables are CSV by default, Parquet (``format="parquet"``) or OpenSim storage (``format="sto"``) on
request. An existing folder is replaced only with ``force=True``.
"""

from __future__ import annotations

import dataclasses
import enum
import json
import os
import shutil
import sys
import tempfile
from datetime import datetime, timezone
from pathlib import Path
from typing import Callable, Mapping, Sequence

import numpy as np

from shoulder import __version__
from shoulder.analysis.stability import stability_for_results
from shoulder.errors import ShoulderError
from shoulder.io.motion_files import write_sto
import shoulder.io.plots as _plots
from shoulder.io.report import run_lines
from shoulder.io.results_layout import FORMATS, law_kind, readme
from shoulder.kinematics.angles import humerothoracic_angles_deg
from shoulder.loadsharing import Results

__all__ = ["PACKAGES", "check_format", "jsonable", "law_tables", "package_versions", "write_results"]

PACKAGES = ("shoulder", "pin", "proxsuite", "qpsolvers", "numpy", "pandas", "pyarrow", "scipy", "dask", "distributed", "ezc3d", "matplotlib")
"""Packages whose versions are recorded in ``metadata.json``."""


def package_versions() -> dict[str, str | None]:
    """Installed version of each of :data:`PACKAGES` (None where absent)."""
    from importlib.metadata import PackageNotFoundError, version

    out = {}
    for name in PACKAGES:
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            out[name] = None
    out["python"] = sys.version.split()[0]
    return out


def jsonable(value):
    """A JSON-ready copy of options and parameters: dataclasses, enums, arrays, paths, tuples."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: jsonable(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, enum.Enum):
        return value.value
    if isinstance(value, Mapping):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, Path):
        return str(value)
    if isinstance(value, float) and not np.isfinite(value):
        return None
    return value


def _named(results) -> dict[str, Results]:
    if isinstance(results, Results):
        return {results.gh.value: results}
    if isinstance(results, Mapping):
        return dict(results)
    out = {}
    for r in results:
        if r.gh.value in out:
            raise ValueError(f"two Results for the {r.gh.value} GH law: pass a mapping of names to Results")
        out[r.gh.value] = r
    return out


def law_tables(results: Results) -> dict[str, object]:
    """Every table of one law's folder, by name: ``Results.tables()``, the motion's angles, the
    humerothoracic angles and the GH stability (DataFrames indexed by ``time_s``)."""
    import pandas as pd

    model, motion = results.model, results.motion
    index = pd.Index(results.t, name="time_s")
    tables = {"angles_deg": pd.DataFrame(motion.angles_deg(), index=index)}
    ht = humerothoracic_angles_deg(model, model.create_data(), motion.q)
    tables["humerothoracic_deg"] = pd.DataFrame(ht, index=index, columns=["plane_of_elevation", "elevation", "axial_rotation"])
    tables.update(results.tables())
    tables["stability"] = stability_for_results(model, results)
    return tables


def check_format(table_format: str) -> str:
    """``table_format`` if it is one of :data:`~shoulder.io.results_layout.FORMATS` that can be written here.

    Raises ValueError for an unknown format, ShoulderError for Parquet without pyarrow.
    """
    if table_format not in FORMATS:
        raise ValueError(f"format={table_format!r}: choose one of {', '.join(FORMATS)}")
    if table_format == "parquet":
        try:
            import pyarrow  # noqa: F401
        except ImportError:
            raise ShoulderError("Parquet tables need pyarrow: pip install 'shoulder[tables]' (or use the default CSV)") from None
    return table_format


def _write_table(stem: Path, table, table_format: str, title: str) -> Path:
    """Write ``table`` as ``stem`` + suffix; a table with text columns in .sto format is written as CSV."""
    stem.parent.mkdir(parents=True, exist_ok=True)
    import pandas as pd

    numeric = all(pd.api.types.is_numeric_dtype(dtype) or pd.api.types.is_bool_dtype(dtype) for dtype in table.dtypes)
    if table_format == "sto" and numeric:
        path = stem.with_suffix(".sto")
        write_sto(path, table, name=title)
    elif table_format == "parquet":
        path = stem.with_suffix(".parquet")
        table.to_parquet(path)
    else:
        path = stem.with_suffix(".csv")
        table.to_csv(path)
    return path


def write_results(
    folder: str | Path,
    results: Results | Sequence[Results] | Mapping[str, Results],
    *,
    parameters: Mapping | None = None,
    command: str | None = None,
    extra_tables: Mapping | None = None,
    force: bool = False,
    format: str = "csv",  # noqa: A002  (the CLI's --format)
    plots: bool = True,
    page: Callable[[Mapping[str, Results], Path], None] | None = None,
    extra_files: Callable[[Path], None] | None = None,
) -> Path:
    """Write a results folder atomically (its layout: this module's docstring and :mod:`shoulder.io.results_layout`).

    Parameters
    ----------
    folder : path
        The folder to create. Its parent is created if needed.
    results : Results, sequence of Results (one per GH law) or mapping of name to Results
        All on the same model and motion; each gets a folder ``<name>/`` (the law's name by default).
        The first is the viewer's main scene, the others are compared beside it.
    parameters : mapping, optional
        The study's parameters (e.g. the motion's settings), recorded in ``metadata.json``.
    command : str, optional
        The command line; by default ``sys.argv``.
    extra_tables : mapping of str to DataFrame, optional
        More tables (a study's own, e.g. ``comparison``), written at the top level.
    force : bool
        Replace an existing folder.
    format : {"csv", "parquet", "sto"}
        The tables' format: CSV (default), Parquet (needs pyarrow) or OpenSim storage (.sto; a table
        with text columns, the solver's, stays CSV).
    plots : bool
        Write the PNG plots of :mod:`shoulder.io.plots` (needs matplotlib); skipped, and noted in the
        metadata under ``skipped``, when matplotlib is absent.
    page : callable, optional
        ``page(results_by_name, path)`` writes the viewer's offline page ``viewer.html``, e.g.
        :func:`shoulder.viewer.page_writer` (the files layer does not import the viewer). A page that
        fails is skipped and noted under ``skipped``: the results are never lost for it.
    extra_files : callable, optional
        ``extra_files(folder)`` writes a study's own files at the top level (the inverse kinematics'
        residuals and coordinates, say), inside the same atomic write.

    Returns
    -------
    Path
        ``folder``.

    Raises
    ------
    FileExistsError
        ``folder`` exists and ``force`` is false.
    ShoulderError
        ``format="parquet"`` without pyarrow (before anything is written).
    """
    folder = Path(folder)
    named = _named(results)
    if not named:
        raise ValueError("no results to write")
    table_format = check_format(format)
    for name in [*named, *(extra_tables or {})]:
        if not name or Path(name).name != name or name.startswith("."):
            raise ValueError(f"{name!r} cannot name a file or folder of the results: use a plain name such as 'clearance'")
    if folder.exists() and not force:
        raise FileExistsError(f"{folder} exists; choose another folder or pass --force (force=True) to replace it")
    folder.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{folder.name}-", dir=folder.parent))
    skipped = []
    try:
        for name, r in named.items():
            for stem, table in law_tables(r).items():
                _write_table(tmp / name / law_kind(stem) / stem, table, table_format, f"{name} {stem}")
        for stem, table in (extra_tables or {}).items():
            _write_table(tmp / stem, table, table_format, stem)
        if plots:
            try:
                _plots.write_plots(named, tmp)
            except ImportError:
                skipped.append("plots (pip install matplotlib)")
        if extra_files is not None:
            extra_files(tmp)
        if page is not None:
            _viewer_page(page, named, tmp, skipped)
        meta = _metadata(named, parameters or {}, command, skipped)
        meta["format"] = table_format
        (tmp / "metadata.json").write_text(json.dumps(meta, indent=2, sort_keys=True) + "\n")
        (tmp / "README.txt").write_text(readme(tmp, _readme_header(named, meta), list(named), table_format), encoding="utf-8")
        _move_into_place(tmp, folder, force)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return folder


def _readme_header(named: Mapping[str, Results], meta: Mapping) -> list[str]:
    return [
        f"shoulder results, written {meta['created_utc']} by shoulder {__version__}",
        f"command  {meta['command']}",
        *run_lines(named),
        "(every option of each solve is in metadata.json)",
    ]


def _viewer_page(page, named: Mapping[str, Results], folder: Path, skipped: list) -> None:
    try:
        page(named, folder / "viewer.html")
    except Exception as exc:  # the page is an extra: a viewer problem must not lose the results
        (folder / "viewer.html").unlink(missing_ok=True)
        skipped.append(f"viewer.html ({type(exc).__name__}: {' '.join(str(exc).split())[:200]})")



def _move_into_place(tmp: Path, folder: Path, force: bool) -> None:
    old = None
    if folder.exists():
        if not force:
            raise FileExistsError(f"{folder} appeared while the results were written; pass --force to replace it")
        old = folder.with_name(f".{folder.name}-old-{os.getpid()}")
        os.replace(folder, old)
    os.replace(tmp, folder)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


def _metadata(named: Mapping[str, Results], parameters, command, skipped) -> dict:
    first = next(iter(named.values()))
    model = first.model
    return {
        "created_utc": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "command": command if command is not None else " ".join(sys.argv),
        "model_data_sha256": model.data_hash,
        "subject": {"mass_kg": model.subject.mass_kg, "height_m": model.subject.height_m},
        "muscle_set": None if model.muscle_set is None else model.muscle_set.name,
        "bundles": len(model.bundles),
        "motion": {"source": first.motion.source, "frames": first.motion.n_frames, "start_s": float(first.t[0]), "stop_s": float(first.t[-1])},
        "parameters": jsonable(dict(parameters)),
        "results": {
            name: {
                "gh": r.gh.value,
                "options": jsonable(r.options),
                "largest_residual_Nm": float(np.max(r.residual_Nm)),
                "peak_gh_force_N": float(np.max(np.linalg.norm(r.gh_force_body_N, axis=1))),
                "largest_translation_mm": float(1e3 * np.max(np.linalg.norm(r.translation_body_m, axis=1))),
            }
            for name, r in named.items()
        },
        "skipped": skipped,
        "versions": package_versions(),
    }
