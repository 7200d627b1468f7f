"""The plots of a results folder (PNG, matplotlib's Agg canvas; no pyplot state).

:func:`write_plots` draws, for one or more GH laws on the same motion, against the humerothoracic
elevation when it rises (or falls) all along the motion and against time otherwise:

* ``gh_force.png``: the GH reaction's components and magnitude, scapula ISB frame;
* ``translation.png``: the head centre's translation, and its path in the glenoid plane;
* ``muscle_forces.png``: the ten strongest muscles;
* ``activations.png``: a heat map of each muscle's activation (its most activated bundle);
* ``glenoid_force.png``: where the GH force's line meets the glenoid, seen face-on within the rim;
* ``stability.png``: the stability ratio tan θ / tan α (1 at the rim).

The glenoid is the native rim and orientation (Churchill et al. 2001, :data:`shoulder.joint.glenoid.NATIVE`)
on the sphere of each law's contact, as :func:`shoulder.joint.glenoid.stability_for_results` takes it.
"""

from __future__ import annotations

from pathlib import Path
from typing import Mapping

import numpy as np

from shoulder.analysis.stability import stability_for_results
from shoulder.joint.glenoid import GlenoidCap
from shoulder.kinematics.angles import humerothoracic_angles_deg
from shoulder.loadsharing import Results

__all__ = ["PLOTS", "abscissa", "glenoid_cap", "write_plots"]

PLOTS = ("gh_force.png", "translation.png", "muscle_forces.png", "activations.png", "glenoid_force.png", "stability.png")
"""The files :func:`write_plots` writes (described in :data:`shoulder.io.results_layout.FILES`)."""

_STYLES = {"ideal": "-", "clearance": "--"}
_COMPONENTS = (("anterior", "C0"), ("superior", "C1"), ("lateral", "C2"), ("magnitude", "k"))
_DPI = 120


def abscissa(results: Results) -> tuple[np.ndarray, str]:
    """The x of the plots: humerothoracic elevation (°) if it is monotonic along the motion, else time (s)."""
    model = results.model
    elevation = humerothoracic_angles_deg(model, model.create_data(), results.motion.q)[:, 1]
    step = np.diff(elevation)
    if len(step) and (np.all(step > 0) or np.all(step < 0)):
        return elevation, "humerothoracic elevation (°)"
    return np.asarray(results.t, float), "time (s)"


def glenoid_cap(results: Results) -> GlenoidCap:
    """The cap of the joint the results were solved with (``results.options.geometry``)."""
    return results.options.geometry.cap


def _styles(named: Mapping[str, Results]) -> dict[str, str]:
    spare = iter(("-.", ":", (0, (5, 1, 1, 1)), (0, (1, 3))) * 4)
    return {name: _STYLES.get(name) or next(spare) for name in named}


def _legends(fig, styles: Mapping[str, str], colours: Mapping[str, str], title: str) -> None:
    """Two legends right of the axes: the laws (line styles) and what the colours are (solid lines)."""
    from matplotlib.lines import Line2D

    laws = [Line2D([], [], color="0.3", ls=ls, label=name) for name, ls in styles.items()]
    what = [Line2D([], [], color=colour, label=label) for label, colour in colours.items()]
    fig.legend(handles=laws, loc="outside right upper", fontsize=8, title="GH joint", title_fontsize=8)
    fig.legend(handles=what, loc="outside right center", fontsize=8, title=title, title_fontsize=8)


def _save(fig, folder: Path, name: str) -> None:
    fig.savefig(folder / name, dpi=_DPI)


def write_plots(named: Mapping[str, Results], folder: str | Path) -> list[str]:
    """Draw :data:`PLOTS` for the results ``named`` (law name -> Results, one motion) into ``folder``.

    Needs matplotlib (``ImportError`` otherwise). Returns the names of the files written.
    """
    from matplotlib.figure import Figure  # noqa: F401  (ImportError here when matplotlib is absent)

    folder = Path(folder)
    first = next(iter(named.values()))
    x, xlabel = abscissa(first)
    styles = _styles(named)
    _gh_force(named, folder, x, xlabel, styles)
    _translation(named, folder, x, xlabel)
    _muscle_forces(named, folder, x, xlabel, styles)
    _activations(named, folder, x, xlabel)
    stability = {name: stability_for_results(r.model, r, glenoid_cap(r)) for name, r in named.items()}
    _glenoid_force(named, stability, folder, x, xlabel, styles)
    _stability(stability, folder, x, xlabel, styles)
    return list(PLOTS)


def _gh_force(named, folder, x, xlabel, styles):
    from matplotlib.figure import Figure

    fig = Figure(figsize=(8.5, 4.8), layout="constrained")
    ax = fig.subplots()
    for name, r in named.items():
        g = r.gh_force_N
        for col, colour in _COMPONENTS:
            ax.plot(x, g[col], color=colour, ls=styles[name])
    ax.axhline(0.0, color="0.5", lw=0.8)
    ax.set(xlabel=xlabel, ylabel="force of the glenoid on the humerus (N)", title="GH reaction, scapula ISB frame (x anterior, y superior, z lateral)")
    _legends(fig, styles, {f"{col} ({axis})" if axis else col: colour for (col, colour), axis in zip(_COMPONENTS, ("x", "y", "z", ""))}, "component")
    ax.grid(alpha=0.3)
    _save(fig, folder, "gh_force.png")


def _translation(named, folder, x, xlabel):
    from matplotlib.figure import Figure

    moving = {name: r for name, r in named.items() if np.any(r.translation_body_m != 0.0)}
    fig = Figure(figsize=(11, 4.5), layout="constrained")
    a1, a2 = fig.subplots(1, 2, width_ratios=(1.4, 1))
    if not moving:
        for ax in (a1, a2):
            ax.text(0.5, 0.5, "the ideal joint: the head centre stays at the glenoid centre", ha="center", va="center", transform=ax.transAxes)
    for k, (name, r) in enumerate(moving.items()):
        t = r.translation_mm
        suffix = f", {name}" if len(moving) > 1 else ""
        for (col, colour), ls in zip(_COMPONENTS[:3], ("-", "-", "-")):
            a1.plot(x, t[col], color=colour, ls=("-", "--", ":")[k % 3] if len(moving) > 1 else ls, label=f"{col}{suffix}")
        a2.plot(t["anterior"], t["superior"], color="k", ls=("-", "--", ":")[k % 3], label=f"path{suffix}")
        a2.plot(t["anterior"].iloc[0], t["superior"].iloc[0], "o", color="tab:green", label=f"start, {x[0]:.0f}{xlabel[-2]}" if k == 0 else None)
        a2.plot(t["anterior"].iloc[-1], t["superior"].iloc[-1], "s", color="tab:red", label=f"end, {x[-1]:.0f}{xlabel[-2]}" if k == 0 else None)
    title = f"GH translation ({', '.join(moving)} law)" if moving else "GH translation"
    a1.set(xlabel=xlabel, ylabel="head-centre translation (mm)", title=f"{title}, scapula ISB frame")
    a2.set(xlabel="anterior (mm)", ylabel="superior (mm)", title="head centre in the glenoid plane")
    a2.set_aspect("equal", adjustable="datalim")
    for ax in (a1, a2):
        ax.grid(alpha=0.3)
        if moving:
            ax.legend(fontsize=8)
    _save(fig, folder, "translation.png")


def _muscle_forces(named, folder, x, xlabel, styles):
    from matplotlib.figure import Figure

    first = next(iter(named.values())).muscle_totals_N
    top = first.max().sort_values(ascending=False).index[:10]
    fig = Figure(figsize=(8.5, 4.8), layout="constrained")
    ax = fig.subplots()
    for name, r in named.items():
        m = r.muscle_totals_N
        for i, muscle in enumerate(top):
            ax.plot(x, m[muscle], color=f"C{i}", ls=styles[name])
    ax.set(xlabel=xlabel, ylabel="muscle force, sum of its bundles (N)", title="The ten strongest muscles (by peak force)")
    _legends(fig, styles, {muscle: f"C{i}" for i, muscle in enumerate(top)}, "muscle")
    ax.grid(alpha=0.3)
    _save(fig, folder, "muscle_forces.png")


def muscle_activations(results: Results) -> np.ndarray:
    """(n, n_muscles): each muscle's activation per frame, the largest of its bundles' (model.muscles order)."""
    muscles = list(results.model.muscles)
    owner = np.array([muscles.index(m) for m in results.model.bundle_muscle])
    out = np.full((len(results.t), len(muscles)), -np.inf)
    np.maximum.at(out, (slice(None), owner), results.activations)
    return out


def _edges(x: np.ndarray) -> np.ndarray:
    mid = 0.5 * (x[1:] + x[:-1])
    return np.concatenate([[x[0] - (mid[0] - x[0]) if len(x) > 1 else x[0] - 0.5], mid, [x[-1] + (x[-1] - mid[-1]) if len(x) > 1 else x[-1] + 0.5]])


def _activations(named, folder, x, xlabel):
    from matplotlib.figure import Figure

    muscles = list(next(iter(named.values())).model.muscles)
    values = {name: muscle_activations(r) for name, r in named.items()}
    peak = max(float(v.max()) for v in values.values())
    vmax = min(1.0, max(0.05, np.ceil(peak / 0.05) * 0.05))  # the colours span the activations seen, up to 1
    height = 0.9 + 0.16 * len(muscles)
    fig = Figure(figsize=(8.5, 0.6 + height * len(named)), layout="constrained")
    axes = np.atleast_1d(fig.subplots(len(named), 1, sharex=True, squeeze=False)[:, 0])
    for ax, (name, r) in zip(axes, named.items()):
        image = ax.pcolormesh(_edges(x), np.arange(len(muscles) + 1), values[name].T, cmap="viridis", vmin=0.0, vmax=vmax)
        ax.set_yticks(np.arange(len(muscles)) + 0.5, muscles, fontsize=7)
        ax.invert_yaxis()
        ax.set_title(f"Muscle activations, {name} GH joint", fontsize=10)
    axes[-1].set_xlabel(xlabel)
    fig.colorbar(image, ax=list(axes), label=f"activation, most activated bundle of the muscle (0-1; colours to {vmax:g})", shrink=0.9)
    _save(fig, folder, "activations.png")


def _law_colours(named) -> dict[str, str]:
    spare = iter(f"C{i}" for i in range(2, 10))
    return {name: {"clearance": "C3", "ideal": "C0"}.get(name) or next(spare) for name in named}


def _glenoid_force(named, stability, folder, x, xlabel, styles):
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7.0, 7.6), layout="constrained")
    ax = fig.subplots()
    colours = _law_colours(named)
    unit = xlabel[xlabel.rindex("(") + 1 : -1]
    marks = np.arange(np.ceil(min(x[0], x[-1]) / 20.0) * 20.0, max(x[0], x[-1]) + 1e-9, 20.0) if unit == "°" else np.linspace(x[0], x[-1], 5)
    for k, (name, r) in enumerate(named.items()):
        cap = glenoid_cap(r)
        phi = np.linspace(-np.pi, np.pi, 361)
        rim = 1e3 * cap.rim_radius_m(phi)
        if k == 0 or cap != glenoid_cap(next(iter(named.values()))):
            ax.fill(rim * np.cos(phi), rim * np.sin(phi), color="0.93", zorder=0)
            ax.plot(rim * np.cos(phi), rim * np.sin(phi), color="0.3", lw=1.5, label="glenoid rim (stability ratio 1)" if k == 0 else None)
        s = stability[name]
        theta, az = np.deg2rad(s["angle_deg"].to_numpy()), np.deg2rad(s["azimuth_deg"].to_numpy())
        # where the line of the force meets the glenoid sphere (radius R), projected on the glenoid plane: R sin θ
        rho = 1e3 * cap.sphere_radius_m * np.sin(np.minimum(theta, np.pi / 2))
        px, py = rho * np.cos(az), rho * np.sin(az)
        top = 2 + 0.1 * (len(named) - k)  # the first law on top
        ax.plot(px, py, color=colours[name], ls=styles[name], lw=1.8, label=f"{name} GH joint", zorder=top)
        ax.plot(px[0], py[0], "o", color=colours[name], ms=6, zorder=top)
        ax.plot(px[-1], py[-1], "s", color=colours[name], ms=6, zorder=top)
        for m in marks:
            j = int(np.argmin(np.abs(x - m)))
            ax.plot(px[j], py[j], ".", color="k", ms=5, zorder=3)
            if k == 0:
                ax.annotate(f"{m:.0f}{unit if unit == '°' else ' ' + unit}", (px[j], py[j]), xytext=(7, -4), textcoords="offset points", fontsize=8)
    ax.plot([], [], "o", color="0.4", label=f"start ({x[0]:.0f}{unit}); square: end ({x[-1]:.0f}{unit})")
    ax.plot(0, 0, "+", color="k", ms=12, label="glenoid axis (a force along it)")
    ax.set_aspect("equal")
    ax.set(xlabel="anterior (mm)", ylabel="superior (mm)",
           title=f"Where the GH force's line meets the glenoid, face-on\n(native rim; dots every {'20°' if unit == '°' else 'quarter of the motion'} of {xlabel.split(' (')[0]})")  # fmt: skip
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="lower right")
    _save(fig, folder, "glenoid_force.png")


def _stability(stability, folder, x, xlabel, styles):
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7.5, 4.5), layout="constrained")
    ax = fig.subplots()
    top = 1.1
    for name, s in stability.items():
        ratio = s["stability_ratio"].to_numpy(float)
        finite = np.where(np.isfinite(ratio), ratio, np.nan)
        ax.plot(x, finite, color=_law_colours(stability)[name], ls=styles[name], label=f"{name} GH joint")
        top = max(top, 1.05 * np.nanmax(finite) if np.isfinite(finite).any() else top)
    ax.axhline(1.0, color="k", lw=1, ls=":", label="glenoid rim: the force leaves the cap")
    ax.set(xlabel=xlabel, ylabel="stability ratio tan θ / tan α (1)", ylim=(0, top), title="GH stability: the force's angle to the glenoid axis over the rim's")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    _save(fig, folder, "stability.png")
