"""Store the unbounded spherical socket's default abduction (both laws), the reference of Options(stability=False).

Run once on the code before the rim constraints were added (commit d43bc1e); the file is
tests/data/socket_reference.npz. Arrays: muscle forces (n, nb) N, GH force (n, 3) N and head
translation (n, 3) m in the scapula's body axes, for the ideal and clearance laws.
"""

import sys
from pathlib import Path

import numpy as np

import shoulder
from shoulder.loadsharing import GH, Options, solve

model = shoulder.load_model()
motion = shoulder.abduction(model=model)
out = {"t": motion.t}
for gh in (GH.IDEAL, GH.CLEARANCE):
    res = solve(model, motion, gh, Options(workers=1))
    out[f"{gh.value}_forces_N"] = res.forces_N
    out[f"{gh.value}_gh_force_body_N"] = res.gh_force_body_N
    out[f"{gh.value}_translation_body_m"] = res.translation_body_m
path = Path(sys.argv[1] if len(sys.argv) > 1 else "tests/data/socket_reference.npz")
np.savez_compressed(path, **out)
print(path, {k: v.shape for k, v in out.items()})
