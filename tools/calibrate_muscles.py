"""Write the bundled muscle sets' calibration: ``urdf/muscles_<set>.calibration.json``.

    python tools/calibrate_muscles.py [--set quental|delft|all] [--check]

Run after ``tools/import_das4.py`` (which never imports the package): the calibration
needs the package's muscle paths. For each set, the model is loaded at the data set's
own subject with DAS4's fibre and tendon lengths (``load_model(calibrate=False)``), the
rule of :mod:`shoulder.muscles.calibration` is applied over
:func:`shoulder.kinematics.reference_postures`, and the result is written at that
subject's scale (``load_model`` scales it to each subject). The output is deterministic;
``--check`` only compares it with the files on disk (exit 1 if they differ).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from shoulder.kinematics import reference_postures  # noqa: E402  (after the path above)
from shoulder.model import load_model  # noqa: E402
from shoulder.model.loading import reference_subject  # noqa: E402
from shoulder.model.muscle_set import MUSCLE_SETS, calibration_path, calibration_record  # noqa: E402
from shoulder.muscles.calibration import calibration_of  # noqa: E402


def calibration_text(muscles: str) -> str:
    """The calibration file of a bundled muscle set, as written."""
    subject = reference_subject()
    model = load_model(mass_kg=subject.mass_kg, height_m=subject.height_m, muscles=muscles, calibrate=False)
    hill, calibration = calibration_of(model, reference_postures(model))
    record = calibration_record(
        calibration.reference, hill, calibration.length_min_m, calibration.length_max_m, calibration.l0_changed,
        model.bundles, length_scale=model.length_scale,
    )
    return json.dumps(record, indent=1) + "\n"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--set", default="all", choices=(*MUSCLE_SETS, "all"))
    parser.add_argument("--check", action="store_true", help="compare with the files on disk instead of writing them")
    args = parser.parse_args(argv)
    status = 0
    for name in MUSCLE_SETS if args.set == "all" else (args.set,):
        path = calibration_path(ROOT / "urdf" / f"muscles_{name}.json")
        text = calibration_text(name)
        if args.check:
            same = path.is_file() and path.read_text() == text
            print(f"{path.relative_to(ROOT)}: {'up to date' if same else 'differs: run tools/calibrate_muscles.py'}")
            status |= not same
        else:
            path.write_text(text)
            print(f"wrote {path.relative_to(ROOT)}")
    return status


if __name__ == "__main__":
    sys.exit(main())
