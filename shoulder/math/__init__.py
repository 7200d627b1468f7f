"""Numerical building blocks that know nothing of the model: rotations, anatomical frames, filters.

numpy only (SciPy where a filter needs it); nothing here imports Pinocchio or a ``Model``.
"""
