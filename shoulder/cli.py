"""The ``shoulder`` command line: ``abduction``, ``solve``, ``scale``, ``view`` and ``sweep``.

Exit codes: 0 on success, 2 on a usage error (bad arguments), 1 on a failure. A user error
(a bad file, an impossible motion, an infeasible frame, an existing output folder) prints one
line on stderr, ``shoulder <command>: error: <message>``, and no traceback. ``docs/cli.md``
describes every command.
"""

from __future__ import annotations

import argparse
import os
import shlex
import sys
import tomllib
from pathlib import Path

from shoulder.errors import ShoulderError

__all__ = ["main"]

_GH_CHOICES = ("ideal", "clearance", "both")
_TABLE_FORMATS = ("csv", "parquet", "sto")  # shoulder.io.motion_files.results_layout.FORMATS (not imported: --help stays quick)

_EPILOGS = {
    "abduction": """examples:
  shoulder abduction --out results/abduction                 both GH laws, 13-109° in 3 s at 100 Hz
  shoulder abduction --gh clearance --rate-hz 20 --hand-mass-kg 2 --out results/abd-2kg
  shoulder abduction --format parquet --out results/abd      tables as Parquet instead of CSV

The folder holds README.txt (what each file is, units, frames), metadata.json, the plots, viewer.html
and one folder per GH law with its tables in kinematics/, muscles/, joint/ and solver/ (docs/cli.md).""",
    "solve": """examples:
  shoulder solve trial.trc --gh clearance --out results/trial        markers, low-passed at 6 Hz
  shoulder solve trial.c3d --cutoff-hz none --out results/trial      markers, unfiltered
  shoulder solve angles.csv --motion-format csv --format sto --out results/angles

The folder's layout is that of `shoulder abduction` (see its --help and results/README.txt).""",
    "view": """examples:
  shoulder view results/abduction               opens results/abduction/viewer.html in the browser
  shoulder view results/abduction --no-browser  prints the page's path only""",
    "sweep": """examples:
  shoulder sweep sweep.toml --out results/sweep              a LocalCluster on every core
  shoulder sweep sweep.toml --serial                         one case after the other, no Dask
  shoulder sweep sweep.toml --scheduler tcp://host:8786      a running Dask cluster

A sweep started again on the same --out runs only the cases not yet done (docs/cli.md, "Sweeps").""",
}


class _UsageError(Exception):
    """Raised by the parser instead of exiting, so that main() returns 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # noqa: D102  (argparse's hook)
        raise _UsageError(f"{self.prog}: error: {message}")


def _positive(kind):
    def parse(text):
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
        if not value > 0:
            raise argparse.ArgumentTypeError(f"{text!r} must be positive")
        return value

    parse.__name__ = kind.__name__
    return parse


def _non_negative(text):
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not value >= 0:
        raise argparse.ArgumentTypeError(f"{text!r} must be zero or positive")
    return value


def _cutoff(text):
    if text.lower() in ("none", "off", "0"):
        return None
    return _positive(float)(text)


def _parser() -> _Parser:
    p = _Parser(prog="shoulder", description="Shoulder biomechanics on Pinocchio: studies, motions, results and sweeps.")
    from shoulder import __version__

    p.add_argument("--version", action="version", version=f"shoulder {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)

    def command(name, **kw):
        return sub.add_parser(name, epilog=_EPILOGS[name], formatter_class=argparse.RawDescriptionHelpFormatter, **kw)
    sub.required = True

    def common(sp, *, gh_default="both"):
        sp.add_argument("--gh", choices=_GH_CHOICES, default=gh_default, help=f"GH joint law (default {gh_default})")
        sp.add_argument("--hand-mass-kg", type=_non_negative, default=0.0, metavar="M", help="mass held in the hand, kg (default 0)")
        sp.add_argument("--reserves", action="store_true", help="reserve actuators on every coordinate, heavily penalised: a frame the muscles cannot hold is solved, and what they lacked is the solver/reserves table")
        sp.add_argument("--muscles", choices=("quental", "delft"), default="quental", help="muscle set (default quental: 21 muscles, 69 bundles)")
        sp.add_argument("--out", type=Path, metavar="DIR", help="write a results folder (README.txt, tables by GH law and kind, plots, viewer.html, metadata.json)")
        sp.add_argument("--format", choices=_TABLE_FORMATS, default="csv", help="format of the tables: csv (default), parquet (needs pyarrow) or sto (OpenSim storage)")
        sp.add_argument("--force", action="store_true", help="replace DIR if it exists")
        sp.add_argument("--no-progress", action="store_true", help="no progress bars")
        sp.add_argument("--workers", type=_positive(int), metavar="N", help="processes that solve the motion's segments (default: every core; 1 for this process only)")
        sp.add_argument("--subject", type=Path, metavar="SUBJECT.json", help="scale the model to a subject file written by `shoulder scale`")

    a = command("abduction", help="the abduction study of Quental et al. (2016)", description="Frontal-plane abduction with the Ludewig rhythm, solved with the ideal and/or the clearance GH joint.")
    a.add_argument("--start-deg", type=float, default=13.0, help="start elevation, degrees (default 13)")
    a.add_argument("--stop-deg", type=float, default=109.0, help="stop elevation, degrees (default 109)")
    a.add_argument("--duration-s", type=_positive(float), default=3.0, help="duration, s (default 3)")
    a.add_argument("--rate-hz", type=_positive(float), default=100.0, help="sampling rate, Hz (default 100)")
    common(a)

    s = command("solve", help="load sharing along a motion file", description="Read a motion (.csv ISB angles, .mot/.sto coordinates, .trc/.c3d markers) and solve it.")
    s.add_argument("motion_file", type=Path, metavar="MOTION_FILE")
    s.add_argument("--motion-format", choices=("csv", "mot", "sto", "trc", "c3d"), help="the motion file's format (default: from its suffix)")
    s.add_argument("--cutoff-hz", type=_cutoff, default=6.0, metavar="HZ", help="marker low-pass cut-off, Hz, or 'none' (default 6; marker files only)")
    s.add_argument("--markers", type=Path, metavar="MAP.toml", help="marker map: solve a .trc/.c3d by inverse kinematics (file labels -> model markers)")
    s.add_argument("--hold", action="append", default=[], metavar="NAME=DEG", help="hold a coordinate the markers do not determine (elbow_flexion, forearm_pronation, clavicle_axial_rotation; degrees, or 'rhythm')")
    s.add_argument("--max-gap-s", type=_non_negative, default=0.1, metavar="S", help="longest marker gap interpolated where the pose needs it, s (default 0.1)")
    s.add_argument("--ik-method", choices=("sequential", "batch"), default="sequential", help="frame by frame (default), or key frames then the rest as one batch (faster)")
    common(s)

    c = sub.add_parser("scale", help="fit the model's scale to a static marker trial", description="Fit segment scale factors from marker distances in a static trial and write a subject file (--subject, load_model(subject=...)).")
    c.add_argument("static_file", type=Path, metavar="STATIC_FILE")
    c.add_argument("--markers", type=Path, required=True, metavar="MAP.toml", help="marker map (file labels -> model markers)")
    c.add_argument("--mass-kg", type=_positive(float), required=True, metavar="KG", help="the subject's body mass, kg")
    c.add_argument("--frames", type=_positive(int), metavar="N", help="use the first N frames (default: all)")
    c.add_argument("--out", type=Path, metavar="SUBJECT.json", help="subject file to write (default: <static file>.subject.json)")
    c.add_argument("--force", action="store_true", help="replace the subject file if it exists")

    v = command("view", help="open a results folder in the viewer", description="Show a results folder in the 3-D viewer.")
    v.add_argument("results_dir", type=Path, metavar="RESULTS_DIR")
    v.add_argument("--no-browser", action="store_true", help="print the page's path without opening a browser")

    w = command("sweep", help="a parameter sweep on Dask", description="Run (or resume) the sweep of SPEC.toml on a Dask cluster; writes DIR/cases/*.json and DIR/summary.csv.")
    w.add_argument("spec", type=Path, metavar="SPEC.toml")
    w.add_argument("--scheduler", metavar="ADDRESS", help="address of a running Dask scheduler (default: a LocalCluster)")
    w.add_argument("--workers", type=_positive(int), metavar="N", help=f"LocalCluster worker processes (default the number of cores, {os.cpu_count()})")
    w.add_argument("--out", type=Path, metavar="DIR", help="output folder (default: ./<spec name>); an existing one is resumed")
    w.add_argument("--serial", action="store_true", help="run the cases one by one in this process, without Dask")
    w.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p


def main(argv: list[str] | None = None) -> int:
    """Run the command line; returns the exit code (0 success, 1 failure, 2 usage error)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = _parser()
    try:
        args = parser.parse_args(argv)
    except _UsageError as exc:
        print(str(exc), file=sys.stderr)
        return 2
    except SystemExit as exc:  # --help, --version
        return int(exc.code or 0)
    command = "shoulder " + shlex.join(argv)
    try:
        return _COMMANDS[args.command](args, command)
    except KeyboardInterrupt:
        print(f"shoulder {args.command}: interrupted", file=sys.stderr)
        return 130
    except (ShoulderError, ValueError, OSError, tomllib.TOMLDecodeError) as exc:
        message = " ".join(str(exc).split()) or type(exc).__name__
        if isinstance(exc, OSError) and exc.filename and str(exc.filename) not in message:
            message = f"{exc.filename}: {message}"
        print(f"shoulder {args.command}: error: {message}", file=sys.stderr)
        return 1


def _progress(args) -> bool:
    return not args.no_progress and sys.stderr.isatty()


def _laws(gh: str):
    from shoulder.loadsharing import GH

    return [GH.CLEARANCE, GH.IDEAL] if gh == "both" else [GH(gh)]  # the first is the viewer's main scene


def _check_out(args) -> None:
    if args.out is not None and args.out.exists() and not args.force:
        raise FileExistsError(f"{args.out} exists; choose another folder or pass --force to replace it")
    if args.out is not None:
        from shoulder.io.results_folder import check_format

        check_format(args.format)  # before solving: Parquet without pyarrow


def _solve_all(model, motion, args):
    import time

    from shoulder.loadsharing import Options, solve

    options = Options(hand_mass_kg=args.hand_mass_kg, reserves=args.reserves, progress=_progress(args), workers=args.workers)
    start = time.perf_counter()
    results = {law.value: solve(model, motion, law, options) for law in _laws(args.gh)}
    return results, time.perf_counter() - start


def _report(results, elapsed_s, out) -> None:
    import numpy as np

    from shoulder.io.report import describe_outputs, run_lines

    print("\n".join(run_lines(results)))
    frames = next(iter(results.values())).motion.n_frames
    print(f"solved   {' and '.join(results)} in {elapsed_s:.1f} s ({1e3 * elapsed_s / (frames * len(results)):.2f} ms per frame and law)")
    for name, r in results.items():
        g = np.linalg.norm(r.gh_force_body_N, axis=1)
        tr = np.linalg.norm(r.translation_body_m, axis=1) * 1e3
        print(f"{name:>9} GH: {r.motion.n_frames} frames, peak GH force {g.max():.1f} N ({100 * g.max() / (9.81 * r.model.subject.mass_kg):.1f} % BW), "
              f"largest translation {tr.max():.3f} mm, peak activation {r.activations.max():.3f}")  # fmt: skip
    if out is None:
        print("(pass --out DIR to write the results folder)")
        return
    print(f"results written to {out}")
    for line in describe_outputs(out):
        print(f"  {line}")


def _abduction(args, command) -> int:
    from shoulder.io.results_folder import write_results
    from shoulder.kinematics.rhythm import abduction
    from shoulder.model import load_model
    from shoulder.studies.abduction_study import AbductionStudy

    _check_out(args)
    model = load_model(muscles=args.muscles, subject=args.subject)
    motion = abduction(start_deg=args.start_deg, stop_deg=args.stop_deg, duration_s=args.duration_s, rate_hz=args.rate_hz, model=model)
    results, elapsed = _solve_all(model, motion, args)
    if args.out is not None:
        extra = {}
        if len(results) == 2:
            from shoulder.kinematics.angles import humerothoracic_angles_deg

            elevation = humerothoracic_angles_deg(model, model.create_data(), motion.q)[:, 1]
            extra["comparison"] = AbductionStudy(model, motion, elevation, results["ideal"], results["clearance"]).comparison()
        parameters = {
            "study": "abduction (Quental et al. 2016)", "start_deg": args.start_deg, "stop_deg": args.stop_deg,
            "duration_s": args.duration_s, "rate_hz": args.rate_hz, "hand_mass_kg": args.hand_mass_kg,
            "muscles": args.muscles, "gh": args.gh, "format": args.format,
        }  # fmt: skip
        write_results(args.out, results, parameters=parameters, command=command, extra_tables=extra, force=args.force, format=args.format, page=viewer_page())
    _report(results, elapsed, args.out)
    return 0


def viewer_page():
    """The viewer's page writer for a results folder (with the glenoid pressure); without meshcat, one that says
    what to install (the folder then notes the page as skipped)."""
    try:
        from shoulder.viewer import page_writer
    except ImportError as exc:
        reason = f"{exc}; pip install 'shoulder[viewer]'"

        def missing(named, path):
            raise ImportError(reason)

        return missing
    return page_writer(pressure=True)


def _solve(args, command) -> int:
    from shoulder.io import read_motion, write_results
    from shoulder.model import load_model

    _check_out(args)
    model = load_model(muscles=args.muscles, subject=args.subject)
    ik = None
    if args.markers is not None:
        from shoulder.io.ik_output import solve_for_cli

        ik = solve_for_cli(args, model)
        motion = ik.motion
    elif args.hold:
        raise ShoulderError("--hold needs --markers (a marker map): it holds coordinates of the inverse kinematics")
    else:
        motion = read_motion(args.motion_file, model, format=args.motion_format, cutoff_hz=args.cutoff_hz)
    results, elapsed = _solve_all(model, motion, args)
    if args.out is not None:
        parameters = {
            "motion_file": str(args.motion_file), "motion_format": args.motion_format or args.motion_file.suffix.lstrip("."),
            "cutoff_hz": args.cutoff_hz, "hand_mass_kg": args.hand_mass_kg, "muscles": args.muscles, "gh": args.gh,
            "format": args.format,
        }  # fmt: skip
        extra, extra_files = {}, None
        if ik is not None:
            from shoulder.io.ik_output import results_folder_parts

            more, extra, extra_files = results_folder_parts(ik, model)
            parameters.update(more)
        write_results(
            args.out, results, parameters=parameters, command=command, force=args.force, format=args.format,
            extra_tables=extra, extra_files=extra_files, page=viewer_page(),
        )  # fmt: skip
    _report(results, elapsed, args.out)
    return 0


def _scale(args, command) -> int:
    from shoulder.io.motion_files import read_marker_file
    from shoulder.kinematics.marker_map import read_marker_map
    from shoulder.kinematics.scaling import fit_scale, write_subject
    from shoulder.model import load_model

    out = args.out if args.out is not None else args.static_file.with_suffix(".subject.json")
    if out.exists() and not args.force:
        raise FileExistsError(f"{out} exists; choose another file or pass --force to replace it")
    model = load_model(muscles=None)
    fit = fit_scale(model, read_marker_file(args.static_file), read_marker_map(args.markers, model), frames=args.frames)
    write_subject(out, fit, mass_kg=args.mass_kg)
    factors = ", ".join(f"{b} {f:.3f}" for b, f in fit.segment_scale.items())
    print(f"length scale {fit.length_scale:.4f} (stature {fit.height_m:.3f} m) from {len(fit.pairs)} marker pairs; per body: {factors}")
    print(f"subject written to {out}")
    return 0


def _view(args, command) -> int:
    import importlib.util
    import webbrowser

    if importlib.util.find_spec("shoulder.viewer") is None:
        raise ShoulderError("the viewer is not available in this version of shoulder (no shoulder.viewer module)")
    if not args.results_dir.is_dir():
        raise ShoulderError(f"{args.results_dir}: no such results folder")
    page = args.results_dir / "viewer.html"
    if not page.is_file():
        raise ShoulderError(f"{args.results_dir}: no viewer.html in this results folder (it is written when meshcat is installed: pip install 'shoulder[viewer]', then run the study again with --out)")
    print(f"viewer page: {page.resolve()}")
    if not args.no_browser:
        webbrowser.open(page.resolve().as_uri())
    return 0


def _sweep(args, command) -> int:
    from shoulder.studies.sweep import read_spec, run_sweep

    spec = read_spec(args.spec)
    out = args.out if args.out is not None else Path(args.spec.stem)
    report = run_sweep(spec, out, workers=args.workers, scheduler=args.scheduler, progress=not args.no_progress and sys.stderr.isatty(),
                       command=command, executor="serial" if args.serial else "dask")  # fmt: skip
    failed = int((report.summary["status"] != "ok").sum())
    print(f"{len(report.summary)} cases ({report.computed} run, {report.reused} already done, {failed} failed); summary in {out / 'summary.csv'}")
    return 0


_COMMANDS = {"abduction": _abduction, "solve": _solve, "scale": _scale, "view": _view, "sweep": _sweep}


if __name__ == "__main__":
    sys.exit(main())
