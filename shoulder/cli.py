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

from .errors import ShoulderError

__all__ = ["main"]

_GH_CHOICES = ("ideal", "clearance", "both")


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
    from . import __version__

    p.add_argument("--version", action="version", version=f"shoulder {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True

    def common(sp, *, gh_default="both"):
        sp.add_argument("--gh", choices=_GH_CHOICES, default=gh_default, help=f"GH joint law (default {gh_default})")
        sp.add_argument("--hand-mass-kg", type=_non_negative, default=0.0, metavar="M", help="mass held in the hand, kg (default 0)")
        sp.add_argument("--muscles", choices=("quental", "delft"), default="quental", help="muscle set (default quental: 21 muscles, 69 bundles)")
        sp.add_argument("--out", type=Path, metavar="DIR", help="write a results folder (tables, .sto, metadata.json, plots)")
        sp.add_argument("--force", action="store_true", help="replace DIR if it exists")
        sp.add_argument("--no-progress", action="store_true", help="no progress bars")
        sp.add_argument("--workers", type=_positive(int), metavar="N", help="processes that solve the motion's segments (default: every core; 1 for this process only)")
        sp.add_argument("--subject", type=Path, metavar="SUBJECT.json", help="scale the model to a subject file written by `shoulder scale`")

    a = sub.add_parser("abduction", help="the abduction study of Quental et al. (2016)", description="Frontal-plane abduction with the Ludewig rhythm, solved with the ideal and/or the clearance GH joint.")
    a.add_argument("--start-deg", type=float, default=13.0, help="start elevation, degrees (default 13)")
    a.add_argument("--stop-deg", type=float, default=109.0, help="stop elevation, degrees (default 109)")
    a.add_argument("--duration-s", type=_positive(float), default=3.0, help="duration, s (default 3)")
    a.add_argument("--rate-hz", type=_positive(float), default=100.0, help="sampling rate, Hz (default 100)")
    common(a)

    s = sub.add_parser("solve", help="load sharing along a motion file", description="Read a motion (.csv ISB angles, .mot/.sto coordinates, .trc/.c3d markers) and solve it.")
    s.add_argument("motion_file", type=Path, metavar="MOTION_FILE")
    s.add_argument("--format", choices=("csv", "mot", "sto", "trc", "c3d"), help="file format (default: from the suffix)")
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

    v = sub.add_parser("view", help="open a results folder in the viewer", description="Show a results folder in the 3-D viewer.")
    v.add_argument("results_dir", type=Path, metavar="RESULTS_DIR")
    v.add_argument("--no-browser", action="store_true", help="print the page's path without opening a browser")

    w = sub.add_parser("sweep", help="a parameter sweep on Dask", description="Run (or resume) the sweep of SPEC.toml on a Dask cluster; writes DIR/cases/*.json and DIR/summary.csv.")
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
    from .loadsharing import GH

    return [GH.IDEAL, GH.CLEARANCE] if gh == "both" else [GH(gh)]


def _check_out(args) -> None:
    if args.out is not None and args.out.exists() and not args.force:
        raise FileExistsError(f"{args.out} exists; choose another folder or pass --force to replace it")


def _solve_all(model, motion, args):
    from .loadsharing import Options, solve

    options = Options(hand_mass_kg=args.hand_mass_kg, progress=_progress(args), workers=args.workers)
    return {law.value: solve(model, motion, law, options) for law in _laws(args.gh)}


def _report(results, out) -> None:
    import numpy as np

    for name, r in results.items():
        g = np.linalg.norm(r.gh_force_body_N, axis=1)
        tr = np.linalg.norm(r.translation_body_m, axis=1) * 1e3
        print(f"{name:>9} GH: {r.motion.n_frames} frames, peak GH force {g.max():.1f} N ({100 * g.max() / (9.81 * r.model.subject.mass_kg):.1f} % BW), "
              f"largest translation {tr.max():.3f} mm, peak activation {r.activations.max():.3f}")  # fmt: skip
    print(f"results written to {out}" if out is not None else "(pass --out DIR to write the results folder)")


def _abduction(args, command) -> int:
    from .kinematics import humerothoracic_angles_deg
    from .model import load_model
    from .output import write_results
    from .rhythm import abduction
    from .studies import AbductionStudy

    _check_out(args)
    model = load_model(muscles=args.muscles, subject=args.subject)
    motion = abduction(start_deg=args.start_deg, stop_deg=args.stop_deg, duration_s=args.duration_s, rate_hz=args.rate_hz, model=model)
    results = _solve_all(model, motion, args)
    if args.out is not None:
        extra = {}
        if len(results) == 2:
            elevation = humerothoracic_angles_deg(model, model.create_data(), motion.q)[:, 1]
            extra["comparison"] = AbductionStudy(model, motion, elevation, results["ideal"], results["clearance"]).comparison()
        parameters = {
            "study": "abduction (Quental et al. 2016)", "start_deg": args.start_deg, "stop_deg": args.stop_deg,
            "duration_s": args.duration_s, "rate_hz": args.rate_hz, "hand_mass_kg": args.hand_mass_kg,
            "muscles": args.muscles, "gh": args.gh,
        }  # fmt: skip
        write_results(args.out, results, parameters=parameters, command=command, extra_tables=extra, force=args.force)
    _report(results, args.out)
    return 0


def _solve(args, command) -> int:
    from .io import read_motion
    from .model import load_model
    from .output import write_results

    _check_out(args)
    model = load_model(muscles=args.muscles, subject=args.subject)
    ik = None
    if args.markers is not None:
        from .ik_output import solve_for_cli

        ik = solve_for_cli(args, model)
        motion = ik.motion
    elif args.hold:
        raise ShoulderError("--hold needs --markers (a marker map): it holds coordinates of the inverse kinematics")
    else:
        motion = read_motion(args.motion_file, model, format=args.format, cutoff_hz=args.cutoff_hz)
    results = _solve_all(model, motion, args)
    if args.out is not None:
        parameters = {
            "motion_file": str(args.motion_file), "format": args.format or args.motion_file.suffix.lstrip("."),
            "cutoff_hz": args.cutoff_hz, "hand_mass_kg": args.hand_mass_kg, "muscles": args.muscles, "gh": args.gh,
        }  # fmt: skip
        extra = {}
        if ik is not None:
            from .ik_output import results_folder_parts

            more, extra, plots = results_folder_parts(ik, model, results)
            parameters.update(more)
        write_results(args.out, results, parameters=parameters, command=command, force=args.force, extra_tables=extra, **({"plots": plots} if ik is not None else {}))
    _report(results, args.out)
    return 0


def _scale(args, command) -> int:
    from .io import read_marker_file
    from .markermap import read_marker_map
    from .model import load_model
    from .scaling import fit_scale, write_subject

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
    from .sweep import read_spec, run_sweep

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
