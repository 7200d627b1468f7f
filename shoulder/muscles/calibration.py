"""Calibration of the bundles' fibre and tendon lengths to the model's own kinematics.

DAS4's optimal fibre and tendon slack lengths come from a cadaver and the Delft
model's geometry. On this model's paths, with a rigid tendon, they leave some
bundles far from their optimal length: biceps brachii at 1.41-1.56 optimal lengths
over the paper's abduction, with 354 N of passive force, and clavicular trapezius at
0.39-0.64. Earlier probes with OpenSim's geometry found the serratus at 1.5-2.0.

The rule, one for every bundle:

    over a set of reference postures, the bundle's musculotendon length spans
    [L_min, L_max]; its tendon slack length is set so that the fibre is at its
    optimal length in the middle of that span, L_s = (L_min + L_max)/2 − L0·cos α0,
    keeping DAS4's L0. Where this would make L_s negative, L_s = 0 and
    L0 = (L_min + L_max)/(2 cos α0) instead.

Forces (F0) and pennation angles are kept. The normalised fibre length then spans
1 ± (L_max − L_min)/(2 L0 cos α0) over the reference postures.

The bundled model's calibration is data: ``tools/calibrate_muscles.py`` applies the
rule once over :func:`shoulder.kinematics.reference_postures` (the arm's range of
motion, not any one motion that is analysed) and stores it beside the muscle set,
where :func:`shoulder.load_model` reads it. :func:`calibrate` applies the rule to a
motion of one's own. The report is in ``docs/muscles.md``.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from shoulder._util import frozen
from shoulder.kinematics import Motion
from shoulder.model import Model
from shoulder.model.muscle_set import Calibration, with_calibration
from shoulder.muscles.hill import HillParameters, normalised_fibre_state
from shoulder.muscles.paths import bundle_lengths

__all__ = ["calibrate", "calibration_of", "fibre_length_table", "musculotendon_range"]


def musculotendon_range(model: Model, motion: Motion) -> tuple[np.ndarray, np.ndarray]:
    """(L_min, L_max) (nb,): each bundle's shortest and longest musculotendon length over the motion's frames, m."""
    data = model.create_data()
    lengths = np.array([bundle_lengths(model, data, q) for q in motion.q])
    return lengths.min(axis=0), lengths.max(axis=0)


def calibration_of(model: Model, motion: Motion) -> tuple[HillParameters, Calibration]:
    """The rule above, applied to the DAS4 values of ``model``'s muscle set over the frames of ``motion``."""
    if model.muscle_set is None:
        raise ValueError("calibration needs muscles: load the model with muscles='quental' or 'delft'")
    das4 = model.muscle_set.das4_hill
    lo, hi = musculotendon_range(model, motion)
    mid = 0.5 * (lo + hi)
    cos_a = np.cos(das4.pennation_rad)
    slack = mid - das4.optimal_fibre_length_m * cos_a
    changed = slack < 0.0
    l0 = np.where(changed, mid / cos_a, das4.optimal_fibre_length_m)
    slack = np.where(changed, 0.0, slack)
    hill = dataclasses.replace(das4, optimal_fibre_length_m=frozen(l0), tendon_slack_length_m=frozen(slack))
    calibration = Calibration(reference=motion.source, length_min_m=frozen(lo), length_max_m=frozen(hi), l0_changed=frozen(changed, bool))
    return hill, calibration


def calibrate(model: Model, motion: Motion) -> Model:
    """``model`` with its bundles' fibre and tendon lengths calibrated over the frames of ``motion``.

    The rule of this module, applied to DAS4's values (whatever calibration the model had):
    each fibre is at its optimal length in the middle of its range over ``motion``. Use it to
    calibrate to a subject's own range of motion; the bundled model is calibrated over
    :func:`shoulder.kinematics.reference_postures`.
    """
    hill, calibration = calibration_of(model, motion)
    return dataclasses.replace(model, muscle_set=with_calibration(model.muscle_set, hill, calibration))


def fibre_length_table(model: Model) -> str:
    """Markdown table of every bundle's normalised fibre length range, DAS4's and calibrated."""
    das4, hill, calibration = model.muscle_set.das4_hill, model.muscle_set.hill, model.calibration
    if calibration is None:
        raise ValueError("the model is not calibrated (load_model(calibrate=True) or shoulder.calibrate)")
    lo, hi = calibration.length_min_m, calibration.length_max_m

    def span(params):
        zero = np.zeros_like(lo)
        return normalised_fibre_state(params, lo, zero)[0], normalised_fibre_state(params, hi, zero)[0]

    (f_lo, f_hi), (d_lo, d_hi) = span(hill), span(das4)
    rows = [
        "| bundle | muscle | DAS4 L0 (mm) | DAS4 L_s (mm) | L0 (mm) | L_s (mm) | L̃ DAS4 | L̃ calibrated |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for i, (b, m) in enumerate(zip(model.bundles, model.bundle_muscle)):
        rows.append(
            f"| {b} | {m} | {1e3 * das4.optimal_fibre_length_m[i]:.1f} | {1e3 * das4.tendon_slack_length_m[i]:.1f} | "
            f"{1e3 * hill.optimal_fibre_length_m[i]:.1f}{'*' if calibration.l0_changed[i] else ''} | "
            f"{1e3 * hill.tendon_slack_length_m[i]:.1f} | "
            f"{d_lo[i]:.2f}-{d_hi[i]:.2f} | "
            f"{f_lo[i]:.2f}-{f_hi[i]:.2f} |"
        )
    return "\n".join(rows)
