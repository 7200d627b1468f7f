"""Load sharing: muscle activations, joint reactions and GH translations by a sequence of QPs.

The modules, in the order data flows through them: :mod:`.options` (what a solve is asked),
:mod:`.loads` (external loads), :mod:`.terms` (what one frame's QP needs), :mod:`.qp` (the QP),
:mod:`.ideal` and :mod:`.clearance` (the two GH laws), :mod:`.checks` (a frame's solution
checked, an infeasible frame diagnosed), :mod:`.reactions` (joint reactions), :mod:`.parallel`
(segments and workers), :mod:`.results` and :mod:`.study` (:func:`solve`).
"""

from shoulder.loadsharing.loads import PointForce, held_mass_force
from shoulder.loadsharing.options import (
    GH,
    HertzStart,
    Options,
    ThoraxContact,
    Weighting,
)
from shoulder.loadsharing.parallel import segments
from shoulder.loadsharing.qp import StaticOptimisation
from shoulder.loadsharing.reactions import joint_reactions
from shoulder.loadsharing.results import Results
from shoulder.loadsharing.study import solve
from shoulder.loadsharing.terms import REACTION_JOINTS, FrameTerms, frame_terms

__all__ = [
    "GH", "REACTION_JOINTS", "FrameTerms", "HertzStart", "Options", "PointForce", "Results", "StaticOptimisation",
    "ThoraxContact", "Weighting", "frame_terms", "held_mass_force", "joint_reactions", "segments", "solve",
]  # fmt: skip
