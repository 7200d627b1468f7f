"""The geometry kernels: the numpy references (:mod:`.wrapping`) and their compiled twins (:mod:`.native`).

The C sources are in ``csrc/``; :mod:`.build` compiles them. Nothing here imports Pinocchio or a ``Model``.
"""
