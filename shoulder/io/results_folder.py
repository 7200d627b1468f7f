"""Results folders: every table of one or more :class:`~shoulder.loadsharing.Results`, written atomically.

:func:`write_results` writes, into a temporary sibling folder that is renamed into place at
the end (so a crash never leaves a half-written folder):

* ``<name>_<table>.csv`` and ``.parquet`` for every table of ``Results.tables()`` (``<name>``
  is the GH law, ``ideal`` or ``clearance``, or the key given), and any extra tables;
* ``<name>_muscle_forces_N.sto`` and ``<name>_activations.sto``, OpenSim storage files;
* ``metadata.json``: the model data's hash, the subject and muscle set, the motion, every
  option of the solve and every parameter given, the package versions and the command;
* PNG plots (GH force, head translation, strongest muscles), when matplotlib is installed;
* ``viewer.html``, the viewer's offline page, when :mod:`shoulder.viewer` and meshcat are there.

An existing folder is replaced only with ``force=True``.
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

from shoulder.io.motion_files import write_sto
from shoulder.loadsharing import Results

__all__ = ["PACKAGES", "jsonable", "package_versions", "write_results", "write_tables"]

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


def write_results(
    folder: str | Path,
    results: Results | Sequence[Results] | Mapping[str, Results],
    *,
    parameters: Mapping | None = None,
    command: str | None = None,
    extra_tables: Mapping | None = None,
    force: bool = False,
    plots: bool | Callable[[Path], None] = True,
    parquet: bool = True,
    viewer: bool | Mapping = True,
) -> Path:
    """Write a results folder atomically.

    Parameters
    ----------
    folder : path
        The folder to create. Its parent is created if needed.
    results : Results, sequence of Results (one per GH law) or mapping of name to Results
        All on the same model.
    parameters : mapping, optional
        The study's parameters (e.g. the motion's settings), recorded in ``metadata.json``.
    command : str, optional
        The command line; by default ``sys.argv``.
    extra_tables : mapping of str to DataFrame, optional
        More tables, written as ``<key>.csv`` (and ``.parquet``).
    force : bool
        Replace an existing folder.
    plots, parquet, viewer : bool
        Write the PNG plots (needs matplotlib), Parquet tables (needs pyarrow) and the viewer's
        offline page ``viewer.html`` (needs :mod:`shoulder.viewer` and meshcat); each is skipped,
        and noted in the metadata under ``skipped``, when it cannot be made. ``plots`` may also
        be a function that draws a study's own plots into the (temporary) folder it is given, and
        ``viewer`` a mapping of options for :func:`shoulder.viewer.to_html` (e.g. ``pressure=True``).
        The first results are the viewer's main scene, the others are compared beside it.

    Returns
    -------
    Path
        ``folder``.

    Raises
    ------
    FileExistsError
        ``folder`` exists and ``force`` is false.
    """
    folder = Path(folder)
    named = _named(results)
    if not named:
        raise ValueError("no results to write")
    if folder.exists() and not force:
        raise FileExistsError(f"{folder} exists; choose another folder or pass --force (force=True) to replace it")
    folder.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{folder.name}-", dir=folder.parent))
    skipped = []
    try:
        if parquet:
            try:
                import pyarrow  # noqa: F401
            except ImportError:
                parquet = False
                skipped.append("parquet tables (pip install pyarrow)")
        tables = {f"{name}_{t}": table for name, r in named.items() for t, table in r.tables().items()}
        tables.update(extra_tables or {})
        for name, table in tables.items():
            table.to_csv(tmp / f"{name}.csv")
            if parquet:
                table.to_parquet(tmp / f"{name}.parquet")
        for name, r in named.items():
            write_sto(tmp / f"{name}_muscle_forces_N.sto", r.muscle_forces_N, name=f"{name} muscle forces (N)")
            write_sto(tmp / f"{name}_activations.sto", r.bundle_activations, name=f"{name} activations")
        if plots:
            try:
                (plots if callable(plots) else lambda where: _plots(named, where))(tmp)
            except ImportError:
                skipped.append("plots (pip install matplotlib)")
        if viewer:
            _viewer_page(named, tmp, skipped, viewer if isinstance(viewer, Mapping) else {})
        meta = _metadata(named, parameters or {}, command, skipped)
        (tmp / "metadata.json").write_text(json.dumps(meta, indent=2, sort_keys=True) + "\n")
        _move_into_place(tmp, folder, force)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return folder


def _viewer_page(named: Mapping[str, Results], folder: Path, skipped: list, options: Mapping) -> None:
    import importlib
    import importlib.util

    if importlib.util.find_spec("shoulder.viewer") is None:
        skipped.append("viewer.html (no viewer in this version)")
        return
    first, *others = named.values()
    try:
        viewer = importlib.import_module("shoulder.viewer")
        viewer.to_html(first.model, first, folder / "viewer.html", compare=others or None, **options)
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


def _plots(named: Mapping[str, Results], folder: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    styles = ("-", "--", ":", "-.")
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for (name, r), ls in zip(named.items(), styles * 8):
        g = r.gh_force_N
        for col, colour in zip(("anterior", "superior", "lateral", "magnitude"), ("C0", "C1", "C2", "k")):
            ax.plot(g.index, g[col], color=colour, ls=ls, label=f"{col}, {name}")
    ax.set(xlabel="time (s)", ylabel="force of the glenoid on the humerus (N)", title="GH reaction, scapula ISB frame")
    ax.legend(fontsize=7, ncol=2)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(folder / "gh_force.png", dpi=110)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(7, 4.5))
    for (name, r), ls in zip(named.items(), styles * 8):
        t = r.translation_mm
        for col, colour in zip(t.columns, ("C0", "C1", "C2")):
            ax.plot(t.index, t[col], color=colour, ls=ls, label=f"{col}, {name}")
    ax.set(xlabel="time (s)", ylabel="head-centre translation (mm)", title="GH translation, scapula ISB frame")
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(folder / "translation.png", dpi=110)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(7, 4.5))
    first = next(iter(named.values())).muscle_totals_N
    top = first.max().sort_values(ascending=False).index[:10]
    for (name, r), ls in zip(named.items(), styles * 8):
        m = r.muscle_totals_N
        for i, muscle in enumerate(top):
            ax.plot(m.index, m[muscle], color=f"C{i}", ls=ls, label=muscle if ls == "-" else None)
    ax.set(xlabel="time (s)", ylabel="muscle force (N)", title=f"The ten strongest muscles ({', '.join(f'{ls} {n}' for n, ls in zip(named, styles))})")
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(folder / "muscle_forces.png", dpi=110)
    plt.close(fig)


def write_tables(results: Results, folder: str | Path, *, format: str = "csv") -> None:
    """Write every table of ``results`` (:meth:`~shoulder.loadsharing.Results.tables`) into ``folder``, as
    ``<law>_<table>.<format>``: ``"csv"``, or ``"parquet"`` (needs pyarrow: ``pip install 'shoulder[tables]'``)."""
    if format not in ("csv", "parquet"):
        raise ValueError(f"format={format!r}: use 'csv' or 'parquet'")
    if format == "parquet":
        try:
            import pyarrow  # noqa: F401
        except ImportError:
            raise ImportError("Parquet export needs pyarrow: pip install 'shoulder[tables]'") from None
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    for name, table in results.tables().items():
        path = folder / f"{results.gh.value}_{name}.{format}"
        table.to_csv(path) if format == "csv" else table.to_parquet(path)
