"""Studies built on load sharing: the paper's abduction, the finite-element cases, parameter sweeps."""

from shoulder.studies.abduction_study import AbductionStudy, abduction

__all__ = ["AbductionStudy", "abduction"]
