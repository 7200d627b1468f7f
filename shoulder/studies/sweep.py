"""Parameter sweeps of a study on ``dask.distributed``, resumable case by case.

A sweep is described by a TOML file (``docs/cli.md``)::

    [study]
    name = "abduction"          # the only study so far
    gh = "clearance"            # or "ideal"
    rate_hz = 10                # coarse by default, so that a case takes about a second
    start_deg = 13
    stop_deg = 109
    duration_s = 3
    muscles = "quental"

    [grid]                      # every combination (the last key varies fastest) ...
    clearance_mm = [1.0, 1.7]
    hand_mass_kg = [0.0, 2.0]

    [montecarlo]                # ... or n random draws (instead of [grid])
    n = 16
    seed = 1
    clearance_mm = { distribution = "uniform", low = 1.0, high = 2.5 }
    stiffness_N_per_mm1_5 = { distribution = "normal", mean = 500, sd = 50 }

Every case is keyed by a hash of the model data (``Model.data_hash``), the study settings and
its parameters; it is written to ``OUT/cases/<key>.json`` as soon as it finishes, so a sweep
that is killed and started again redoes no finished case and loses none. At the end
``OUT/summary.csv`` and ``OUT/summary.parquet`` hold one row per case: its parameter columns,
named as in the spec, then the figures of :data:`FIGURES`.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import itertools
import json
import math
import os
import sys
import tempfile
import time
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Mapping

import numpy as np

from shoulder.errors import ShoulderError

__all__ = [
    "FIGURES",
    "PARAMETERS",
    "Case",
    "Spec",
    "SpecError",
    "SweepReport",
    "read_spec",
    "run_case",
    "run_sweep",
    "strength_scaled",
    "summary_table",
]


class SpecError(ShoulderError, ValueError):
    """A sweep specification is malformed; the message names the file and the key."""


@dataclass(frozen=True)
class Parameter:
    default: float
    low: float  # smallest valid value
    strict: bool  # whether ``low`` itself is invalid
    what: str


PARAMETERS: Mapping[str, Parameter] = {
    "clearance_mm": Parameter(1.7, 0.0, True, "radial clearance of the GH contact, mm"),
    "stiffness_N_per_mm1_5": Parameter(500.0, 0.0, True, "Hertz stiffness K, N/mm^1.5"),
    "head_radius_mm": Parameter(25.0, 0.0, True, "humeral head radius, mm"),
    "muscle_strength_scale": Parameter(1.0, 0.0, True, "factor on every bundle's maximal isometric force"),
    "hand_mass_kg": Parameter(0.0, 0.0, False, "mass held in the hand, kg"),
    "subject_mass_kg": Parameter(75.0, 20.0, False, "body mass the model is scaled to, kg"),
    "subject_height_m": Parameter(1.79, 1.0, False, "stature the model is scaled to, m"),
}
"""The parameters a sweep can vary, with their defaults (the paper's values)."""

FIGURES = (
    "peak_gh_force_N",
    "peak_gh_force_bw_pct",
    "mean_gh_force_N",
    "largest_translation_mm",
    "final_translation_anterior_mm",
    "final_translation_superior_mm",
    "final_translation_lateral_mm",
    "peak_activation",
    "peak_total_muscle_force_N",
    "peak_thorax_force_N",
    "largest_residual_Nm",
    "max_hertz_iterations",
)
"""The summary figures of a case (NaN for a case that failed)."""

_STUDY_KEYS = {"name": str, "gh": str, "rate_hz": float, "start_deg": float, "stop_deg": float, "duration_s": float, "muscles": str}
_STUDY_DEFAULTS = {"name": "abduction", "gh": "clearance", "rate_hz": 10.0, "start_deg": 13.0, "stop_deg": 109.0, "duration_s": 3.0, "muscles": "quental"}


@dataclass(frozen=True)
class Case:
    """One case of a sweep: ``index`` in the spec's order, ``key`` (its hash) and every parameter."""

    index: int
    key: str
    study: Mapping
    parameters: Mapping


@dataclass(frozen=True)
class Spec:
    """A parsed sweep specification."""

    path: str
    study: Mapping
    varied: tuple[str, ...]  # parameter names, in the spec's order
    cases: tuple[Case, ...]
    figures: tuple[str, ...]


def _error(path, msg) -> SpecError:
    return SpecError(f"{path}: {msg}")


def _check_value(path, where, name, value) -> float:
    p = PARAMETERS[name]
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise _error(path, f"{where} {name}: {value!r} is not a number")
    value = float(value)
    if not math.isfinite(value) or value < p.low or (p.strict and value == p.low):
        raise _error(path, f"{where} {name} = {value!r}: must be {'>' if p.strict else '>='} {p.low:g} ({p.what})")
    return value


def _draw(path, rng, name, dist, n) -> np.ndarray:
    if not isinstance(dist, Mapping) or "distribution" not in dist:
        raise _error(path, f"[montecarlo] {name} must be a table with a distribution, e.g. {{ distribution = \"uniform\", low = 1, high = 2 }}")
    kind = dist["distribution"]
    need = {"uniform": ("low", "high"), "normal": ("mean", "sd"), "lognormal": ("mean", "sd"), "choice": ("values",)}
    if kind not in need:
        raise _error(path, f"[montecarlo] {name}: unknown distribution {kind!r}; use one of {', '.join(need)}")
    missing = [k for k in need[kind] if k not in dist]
    if missing:
        raise _error(path, f"[montecarlo] {name}: a {kind} distribution needs {', '.join(need[kind])} (missing {', '.join(missing)})")
    if kind == "uniform":
        return rng.uniform(float(dist["low"]), float(dist["high"]), n)
    if kind == "normal":
        return rng.normal(float(dist["mean"]), float(dist["sd"]), n)
    if kind == "lognormal":  # mean and sd of the value itself
        m, s = float(dist["mean"]), float(dist["sd"])
        sigma2 = math.log(1.0 + (s / m) ** 2)
        return rng.lognormal(math.log(m) - 0.5 * sigma2, math.sqrt(sigma2), n)
    values = list(dist["values"])
    return np.asarray(values, float)[rng.integers(0, len(values), n)]


def case_key(data_hash: str, study: Mapping, parameters: Mapping) -> str:
    """Hash (24 hex digits) of the model data, the study settings and the parameters of a case."""
    blob = json.dumps({"model": data_hash, "study": dict(study), "parameters": dict(parameters)}, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:24]


def read_spec(path: str | Path) -> Spec:
    """Parse a sweep specification (TOML); raises :class:`SpecError` naming the file and the key."""
    path = Path(path)
    try:
        raw = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise _error(path, "file not found") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise _error(path, f"not valid TOML ({exc})") from None
    unknown = set(raw) - {"study", "grid", "montecarlo", "summary"}
    if unknown:
        raise _error(path, f"unknown table(s) {', '.join(sorted(unknown))}; expected [study], [grid] or [montecarlo], [summary]")
    study = dict(_STUDY_DEFAULTS)
    for key, value in raw.get("study", {}).items():
        if key not in _STUDY_KEYS:
            raise _error(path, f"[study] {key}: unknown setting; known: {', '.join(_STUDY_KEYS)}")
        kind = _STUDY_KEYS[key]
        if kind is float and (isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value)):
            raise _error(path, f"[study] {key} = {value!r}: must be a number")
        if kind is str and not isinstance(value, str):
            raise _error(path, f"[study] {key} = {value!r}: must be a string")
        study[key] = kind(value)
    if study["name"] != "abduction":
        raise _error(path, f"[study] name = {study['name']!r}: the only study is \"abduction\"")
    if study["gh"] not in ("ideal", "clearance"):
        raise _error(path, f"[study] gh = {study['gh']!r}: use \"ideal\" or \"clearance\"")
    if study["muscles"] not in ("quental", "delft"):
        raise _error(path, f"[study] muscles = {study['muscles']!r}: use \"quental\" or \"delft\"")
    for key in ("rate_hz", "duration_s"):
        if study[key] <= 0:
            raise _error(path, f"[study] {key} = {study[key]!r}: must be positive")
    if ("grid" in raw) == ("montecarlo" in raw):
        raise _error(path, "give exactly one of a [grid] and a [montecarlo] table")
    rows: list[dict] = []
    if "grid" in raw:
        grid = raw["grid"]
        varied = tuple(grid)
        if not varied:
            raise _error(path, "[grid] is empty; give at least one parameter with a list of values")
        for name in varied:
            if name not in PARAMETERS:
                raise _error(path, f"[grid] {name}: unknown parameter; known: {', '.join(PARAMETERS)}")
            values = grid[name] if isinstance(grid[name], list) else [grid[name]]
            if not values:
                raise _error(path, f"[grid] {name}: empty list of values")
            grid[name] = [_check_value(path, "[grid]", name, v) for v in values]
        rows = [dict(zip(varied, combo)) for combo in itertools.product(*(grid[n] for n in varied))]
    else:
        mc = dict(raw["montecarlo"])
        n, seed = mc.pop("n", None), mc.pop("seed", 0)
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise _error(path, f"[montecarlo] n = {n!r}: give the number of draws, a positive integer")
        if isinstance(seed, bool) or not isinstance(seed, int):
            raise _error(path, f"[montecarlo] seed = {seed!r}: must be an integer")
        varied = tuple(mc)
        if not varied:
            raise _error(path, "[montecarlo] names no parameter to draw")
        rng = np.random.default_rng(seed)
        draws = {}
        for name in varied:
            if name not in PARAMETERS:
                raise _error(path, f"[montecarlo] {name}: unknown parameter; known: {', '.join(PARAMETERS)}")
            draws[name] = _draw(path, rng, name, mc[name], n)
            for k, v in enumerate(draws[name]):
                _check_value(path, f"[montecarlo] draw {k} of", name, float(v))
        rows = [{name: float(draws[name][k]) for name in varied} for k in range(n)]
    figures = tuple(raw.get("summary", {}).get("figures", FIGURES))
    bad = [f for f in figures if f not in FIGURES]
    if bad:
        raise _error(path, f"[summary] figures: unknown {', '.join(bad)}; known: {', '.join(FIGURES)}")
    base_hash = _base_model(study["muscles"], PARAMETERS["subject_mass_kg"].default, PARAMETERS["subject_height_m"].default).data_hash
    cases = []
    seen = {}
    for index, row in enumerate(rows):
        params = {name: p.default for name, p in PARAMETERS.items()}
        params.update(row)
        data_hash = base_hash
        if (params["subject_mass_kg"], params["subject_height_m"]) != (PARAMETERS["subject_mass_kg"].default, PARAMETERS["subject_height_m"].default):
            data_hash = _base_model(study["muscles"], params["subject_mass_kg"], params["subject_height_m"]).data_hash
        key = case_key(data_hash, study, params)
        if key in seen:
            raise _error(path, f"cases {seen[key]} and {index} have the same parameters; remove the duplicate values")
        seen[key] = index
        cases.append(Case(index=index, key=key, study=dict(study), parameters=params))
    return Spec(path=str(path), study=study, varied=varied, cases=tuple(cases), figures=figures)


# ----------------------------------------------------------------------------------------------
# One case


@functools.lru_cache(maxsize=4)
def _base_model(muscles: str, mass_kg: float, height_m: float):
    from shoulder.model import load_model

    return load_model(muscles=muscles, mass_kg=mass_kg, height_m=height_m)


def strength_scaled(model, scale: float):
    """The model with every bundle's maximal isometric force multiplied by ``scale``."""
    if scale == 1.0:
        return model
    ms = model.muscle_set
    hill = dataclasses.replace(ms.hill, max_isometric_force_N=ms.hill.max_isometric_force_N * scale)
    return dataclasses.replace(model, muscle_set=dataclasses.replace(ms, hill=hill))


@functools.lru_cache(maxsize=8)
def _motion(muscles, mass_kg, height_m, start_deg, stop_deg, duration_s, rate_hz):
    from shoulder.kinematics import abduction

    return abduction(start_deg=start_deg, stop_deg=stop_deg, duration_s=duration_s, rate_hz=rate_hz, model=_base_model(muscles, mass_kg, height_m))


def run_case(case: Case) -> dict:
    """Solve one case; returns its record (parameters, figures, status, timing). Never raises a ShoulderError."""
    from shoulder.joint import HertzContact
    from shoulder.loadsharing import GH, Options, solve

    s, p = case.study, case.parameters
    start = time.perf_counter()
    record = {"index": case.index, "key": case.key, "parameters": dict(p), "study": dict(s), "status": "ok", "error": ""}
    try:
        base = _base_model(s["muscles"], p["subject_mass_kg"], p["subject_height_m"])
        motion = _motion(s["muscles"], p["subject_mass_kg"], p["subject_height_m"], s["start_deg"], s["stop_deg"], s["duration_s"], s["rate_hz"])
        model = strength_scaled(base, p["muscle_strength_scale"])
        contact = HertzContact.from_mm(head_radius_mm=p["head_radius_mm"], clearance_mm=p["clearance_mm"], stiffness_N_per_mm_n=p["stiffness_N_per_mm1_5"], exponent=1.5)
        # One process per case: the sweep's workers are its parallelism (and Dask's are daemons, which cannot fork).
        options = Options(contact=contact, hand_mass_kg=p["hand_mass_kg"], workers=1)
        r = solve(model, motion, GH(s["gh"]), options)
        record["figures"] = _figures(r)
        record["model_data_sha256"] = base.data_hash
    except (ShoulderError, ValueError) as exc:
        record.update(status="failed", error=f"{type(exc).__name__}: {exc}", figures={f: float("nan") for f in FIGURES})
    record["elapsed_s"] = time.perf_counter() - start
    record["worker_pid"] = os.getpid()
    return record


def _figures(r) -> dict:
    g = np.linalg.norm(r.gh_force_body_N, axis=1)
    tr = r.translation_mm.to_numpy()
    bw = r.model.subject.mass_kg * 9.81
    return {
        "peak_gh_force_N": float(g.max()),
        "peak_gh_force_bw_pct": float(100.0 * g.max() / bw),
        "mean_gh_force_N": float(g.mean()),
        "largest_translation_mm": float(np.linalg.norm(tr, axis=1).max()),
        "final_translation_anterior_mm": float(tr[-1, 0]),
        "final_translation_superior_mm": float(tr[-1, 1]),
        "final_translation_lateral_mm": float(tr[-1, 2]),
        "peak_activation": float(r.activations.max()),
        "peak_total_muscle_force_N": float(r.forces_N.sum(axis=1).max()),
        "peak_thorax_force_N": float(r.thorax_forces_N.max()),
        "largest_residual_Nm": float(r.residual_Nm.max()),
        "max_hertz_iterations": float(r.iterations.max()),
    }


# ----------------------------------------------------------------------------------------------
# The sweep


@dataclass(frozen=True)
class SweepReport:
    """What :func:`run_sweep` did: the summary table, how many cases it computed and reused."""

    summary: object  # pandas DataFrame
    computed: int
    reused: int
    folder: Path


def _write_json_atomic(path: Path, obj) -> None:
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}-", dir=path.parent)
    with os.fdopen(fd, "w") as fh:
        json.dump(obj, fh, indent=1, sort_keys=True, allow_nan=True)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def _load_case(path: Path, key: str) -> dict | None:
    try:
        record = json.loads(path.read_text())
    except (OSError, ValueError):
        return None  # unreadable: computed again
    return record if record.get("key") == key and "figures" in record else None


def summary_table(spec: Spec, records: Mapping[str, dict]):
    """The summary DataFrame: one row per case, in the spec's order."""
    import pandas as pd

    rows = []
    for case in spec.cases:
        rec = records[case.key]
        row = {"case": case.index, "key": case.key}
        row.update({name: case.parameters[name] for name in spec.varied})
        row.update({f: rec["figures"].get(f, float("nan")) for f in spec.figures})
        row.update(status=rec["status"], error=rec["error"])
        rows.append(row)
    return pd.DataFrame(rows).set_index("case")


def run_sweep(
    spec: Spec | str | Path,
    folder: str | Path,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    progress: bool = True,
    command: str = "",
    executor: str = "dask",
    on_record: Callable[[dict], None] | None = None,
) -> SweepReport:
    """Run (or resume) a sweep, writing each case as it finishes and the summary at the end.

    Parameters
    ----------
    spec : Spec or path of a TOML file
    folder : path
        Created if needed; an existing folder is resumed: finished cases are not run again.
    workers : int, optional
        Worker processes of the LocalCluster (one thread each); default ``os.cpu_count()``.
    scheduler : str, optional
        Address of a running Dask scheduler (``tcp://host:8786``) to use instead of a LocalCluster.
    executor : ``"dask"`` or ``"serial"``
        ``"serial"`` runs the cases one by one in this process (for checks and debugging).
    """
    spec = spec if isinstance(spec, Spec) else read_spec(spec)
    folder = Path(folder)
    cases_dir = folder / "cases"
    cases_dir.mkdir(parents=True, exist_ok=True)
    records = {}
    for case in spec.cases:
        rec = _load_case(cases_dir / f"{case.key}.json", case.key)
        if rec is not None:
            records[case.key] = rec
    todo = [c for c in spec.cases if c.key not in records]
    reused = len(records)
    _write_json_atomic(folder / "sweep.json", {
        "spec": spec.path, "study": dict(spec.study), "varied": list(spec.varied), "cases": len(spec.cases),
        "command": command, "keys": [c.key for c in spec.cases],
    })  # fmt: skip
    bar = _bar(len(spec.cases), reused, progress)

    def finished(record):
        _write_json_atomic(cases_dir / f"{record['key']}.json", record)
        records[record["key"]] = record
        if on_record is not None:
            on_record(record)
        if bar is not None:
            bar.update(1)

    try:
        if todo and executor == "serial":
            for case in todo:
                finished(run_case(case))
        elif todo:
            _run_dask(todo, finished, workers=workers, scheduler=scheduler)
    finally:
        if bar is not None:
            bar.close()
    summary = summary_table(spec, records)
    _write_summary(summary, folder)
    return SweepReport(summary=summary, computed=len(todo), reused=reused, folder=folder)


def _bar(total, done, progress):
    if not progress:
        return None
    try:
        from tqdm.auto import tqdm
    except ImportError:
        return None
    return tqdm(total=total, initial=done, desc="cases", unit="case")


def _run_dask(todo, finished, *, workers, scheduler):
    try:
        from dask.distributed import Client, LocalCluster, as_completed
    except ImportError:
        raise ShoulderError("sweeps run on Dask: pip install 'shoulder[batch]' (dask[distributed])") from None
    import logging

    cluster = None
    if scheduler:
        try:
            client = Client(scheduler, timeout="10s")
        except (OSError, TimeoutError) as exc:
            raise ShoulderError(f"cannot reach the Dask scheduler at {scheduler}: {exc}") from None
    else:
        import dask

        n = workers or os.cpu_count() or 1
        # On Linux the workers are forked from this process, which has shoulder imported: a worker is
        # ready in about 0.1 s instead of 0.5 s for a fresh interpreter, which, against cases of
        # 0.1-0.3 s, is most of what a small sweep's parallel speed-up loses (docs/benchmarks.md).
        method = "fork" if sys.platform == "linux" else "spawn"
        with dask.config.set({"distributed.worker.multiprocessing-method": method}):
            cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None, silence_logs=logging.ERROR)
        client = Client(cluster)
    try:
        futures = [client.submit(run_case, case, key=f"shoulder-case-{case.key}", pure=False) for case in todo]
        for future in as_completed(futures):
            finished(future.result())
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def _write_summary(summary, folder: Path) -> None:
    for name, write in (("summary.csv", lambda p: summary.to_csv(p)), ("summary.parquet", lambda p: summary.to_parquet(p))):
        fd, tmp = tempfile.mkstemp(prefix=f".{name}-", dir=folder)
        os.close(fd)
        try:
            write(tmp)
            os.replace(tmp, folder / name)
        except ImportError:
            os.unlink(tmp)  # no pyarrow: the CSV alone
        except BaseException:
            os.unlink(tmp)
            raise
