"""shoulder: biomechanics of the human shoulder on Pinocchio.

A multibody model of the upper limb (thorax, clavicle, scapula, humerus, ulna,
radius) from the DAS4 data set, with a scapulothoracic constraint and a
glenohumeral joint with clearance (Quental et al. 2016).

>>> import shoulder
>>> model = shoulder.load_model()
>>> motion = shoulder.abduction(start_deg=13, stop_deg=109, duration_s=3.0, rate_hz=100)

``import shoulder`` loads nothing but this file: each name below is imported on first
use (PEP 562), so ``shoulder.load_model()`` loads the model layer alone. The layers and
what each may import are in ``docs/design.md``.
"""

from __future__ import annotations

import importlib

__version__ = "0.1.0.dev0"

# public name -> the module that defines it
_NAMES = {
    # model
    "Model": "shoulder.model", "Data": "shoulder.model", "Subject": "shoulder.model", "load_model": "shoulder.model",
    # kinematics
    "ANGLE_NAMES": "shoulder.kinematics", "Motion": "shoulder.kinematics", "motion_from_angles": "shoulder.kinematics",
    "joint_angles": "shoulder.kinematics", "abduction": "shoulder.kinematics", "girdle_rhythm": "shoulder.kinematics",
    "isb_angles_deg": "shoulder.kinematics", "humerothoracic_angles_deg": "shoulder.kinematics",
    "scapulothoracic_residual": "shoulder.kinematics", "scapulothoracic_jacobian": "shoulder.kinematics",
    "scapulothoracic_bias": "shoulder.kinematics",
    # muscles
    "bundle_lengths": "shoulder.muscles", "length_jacobian": "shoulder.muscles",
    "calibrate": "shoulder.muscles.calibration",
    # joint
    "GlenoidCap": "shoulder.joint", "JointGeometry": "shoulder.joint", "NATIVE": "shoulder.joint",
    "OSTEOARTHRITIC": "shoulder.joint", "ANATOMICAL_TSA": "shoulder.joint", "HertzContact": "shoulder.joint",
    # load sharing
    "GH": "shoulder.loadsharing", "Options": "shoulder.loadsharing", "Results": "shoulder.loadsharing",
    "ThoraxContact": "shoulder.loadsharing", "Weighting": "shoulder.loadsharing", "solve": "shoulder.loadsharing",
    # analyses
    "stability_test": "shoulder.analysis.stability",
    # files
    "read_motion": "shoulder.io", "write_motion": "shoulder.io", "read_angles_csv": "shoulder.io",
    "write_angles_csv": "shoulder.io", "write_results": "shoulder.io",
    # viewer (needs shoulder[viewer])
    "view": "shoulder.viewer",
}
_SUBPACKAGES = (
    "errors", "math", "kernels", "model", "kinematics", "muscles", "joint", "loadsharing", "analysis",
    "io", "studies", "viewer", "cli",
)  # fmt: skip

__all__ = sorted([*_NAMES, *_SUBPACKAGES, "__version__"])


def __getattr__(name: str):
    if name in _NAMES:
        value = getattr(importlib.import_module(_NAMES[name]), name)
    elif name in _SUBPACKAGES:
        value = importlib.import_module(f"shoulder.{name}")
    else:
        raise AttributeError(f"module 'shoulder' has no attribute {name!r}")
    globals()[name] = value
    return value


def __dir__():
    return __all__
