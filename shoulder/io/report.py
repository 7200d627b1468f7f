"""What a run was, in a few lines: the model, the subject, the motion, the GH laws and their options.

The same words head the results folder's ``README.txt`` and are printed by ``make demo`` and the
``shoulder`` commands, so that what a user reads on the screen is what the folder records.
"""

from __future__ import annotations

import textwrap
from pathlib import Path
from typing import Mapping

from shoulder.kinematics.motion import Motion
from shoulder.loadsharing import GH, Options, Results
from shoulder.loadsharing.parallel import segments, worker_count
from shoulder.model.model import Model

__all__ = ["describe_law", "describe_model", "describe_motion", "describe_options", "describe_outputs", "run_lines", "workers_used"]


def describe_model(model: Model) -> str:
    """``DAS4 upper limb, muscle set quental: 21 muscles in 69 bundles; subject 75 kg, 1.79 m``."""
    muscles = "no muscles" if model.muscle_set is None else f"muscle set {model.muscle_set.name}: {len(model.muscles)} muscles in {len(model.bundles)} bundles"
    return f"DAS4 upper limb, {muscles}; subject {model.subject.mass_kg:g} kg, {model.subject.height_m:g} m"


def describe_motion(motion: Motion) -> str:
    """The motion's source, frames, span and rate."""
    t = motion.t
    rate = f" at {(len(t) - 1) / (t[-1] - t[0]):.4g} Hz" if len(t) > 1 and t[-1] > t[0] else ""
    return f"{motion.source}; {motion.n_frames} frames{rate}, {t[0]:g} to {t[-1]:g} s"


def describe_law(gh: GH, options: Options) -> str:
    """The GH law and its parameters, in the units papers use."""
    if gh is GH.IDEAL:
        return "ideal: a ball joint, the head centre fixed at the glenoid centre"
    c = options.law
    k = c.stiffness / 1000.0**c.exponent  # N/m^n -> N/mm^n
    return (
        f"clearance: Hertz contact F = K δ^{c.exponent:g}, head radius {1e3 * c.head_radius_m:g} mm, "
        f"clearance {1e3 * c.clearance_m:g} mm, K = {k:g} N/mm^{c.exponent:g}"
    )


def describe_options(options: Options) -> str:
    """The options a reader asks about first, and how many others differ from the defaults."""
    default = Options()
    parts = [
        f"hand mass {options.hand_mass_kg:g} kg",
        f"thorax contact {options.thorax_contact.value}",
        f"conoid ligament {'on' if options.conoid else 'off'}",
        f"{options.weighting.value} weighting",
        "reserves on" if options.reserves else "no reserve actuators",
    ]
    if options.loads:
        parts.append(f"{len(options.loads)} external point force{'s' * (len(options.loads) > 1)}")
    if options.emg:
        parts.append(f"EMG bounds on {len(options.emg)} muscle{'s' * (len(options.emg) > 1)}")
    parts.append(f"joint {options.geometry.name}")
    parts.append("GH reaction kept inside the glenoid rim" if options.stability else "unbounded socket (no rim)")
    shown = {"hand_mass_kg", "thorax_contact", "conoid", "weighting", "reserves", "loads", "emg", "joint", "contact", "stability", "progress", "workers"}
    others = [name for name in Options.__dataclass_fields__ if name not in shown and getattr(options, name) != getattr(default, name)]
    parts.append(f"other options changed: {', '.join(others)}" if others else "other options at their defaults")
    return ", ".join(parts)


def workers_used(results: Results) -> int:
    """How many processes solved the motion's segments (loadsharing's own rule: options, cores, segments)."""
    return worker_count(results.options, len(segments(results.motion.n_frames)))


def describe_outputs(folder: Path) -> list[str]:
    """Where the outputs of a results folder are: its README, viewer page, plots and law folders."""
    folder = Path(folder)
    plots = sorted(p.name for p in folder.glob("*.png"))
    laws = sorted(p.name + "/" for p in folder.iterdir() if p.is_dir())
    tables = sorted({p.suffix for p in folder.rglob("*") if p.suffix in (".csv", ".parquet", ".sto")})
    lines = [f"{folder}/README.txt: what each file is, its units and frames"]
    if (folder / "viewer.html").is_file():
        lines.append(f"{folder}/viewer.html: open it in a browser to watch the humeral head in the glenoid")
    if plots:
        lines.append(f"{folder}/: {len(plots)} plots ({', '.join(plots)})")
    if laws:
        lines.append(f"{folder}/{{{','.join(laws)}}}: tables ({', '.join(t.lstrip('.') for t in tables)}) in kinematics/, muscles/, joint/, solver/")
    return lines


def run_lines(named: Mapping[str, Results]) -> list[str]:
    """Model, motion, GH laws and options of results on one model and motion (lines of at most 100 characters)."""
    first = next(iter(named.values()))
    lines = [f"model    {describe_model(first.model)}", f"motion   {describe_motion(first.motion)}"]
    label = "GH laws" if len(named) > 1 else "GH law"
    for i, (name, r) in enumerate(named.items()):
        law = describe_law(r.gh, r.options)
        lines.append(f"{label if i == 0 else '':<8} {law if law.startswith(name + ':') else f'{name}: {law}'}")
    options = {describe_options(r.options) for r in named.values()}
    lines += [f"options  {text}" for text in sorted(options)]
    return [wrapped for line in lines for wrapped in textwrap.wrap(line, 100, subsequent_indent=" " * 9)]
