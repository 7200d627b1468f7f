"""The glenohumeral joint: the Hertz contact law (:mod:`.hertz`), the glenoid cap and presets (:mod:`.glenoid`)."""

from shoulder.joint.glenoid import (
    ANATOMICAL_TSA,
    NATIVE,
    OSTEOARTHRITIC,
    PRESETS,
    GlenoidCap,
    JointGeometry,
)
from shoulder.joint.hertz import HertzContact

__all__ = ["ANATOMICAL_TSA", "NATIVE", "OSTEOARTHRITIC", "PRESETS", "GlenoidCap", "HertzContact", "JointGeometry"]
