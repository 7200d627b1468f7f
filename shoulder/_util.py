"""Small helpers every layer may use: read-only arrays and per-model caches."""

from __future__ import annotations

import functools
import weakref

import numpy as np


def frozen(a, dtype=float) -> np.ndarray:
    """A read-only copy of ``a`` as an array of ``dtype``."""
    out = np.array(a, dtype=dtype)
    out.setflags(write=False)
    return out


def per_model(build):
    """Decorate ``build(key) -> value`` so that it runs once per key object (a Model, a MuscleSet) and the
    value is kept while the key lives: look-ups that a study repeats every frame are done once."""
    cache = weakref.WeakKeyDictionary()

    @functools.wraps(build)
    def get(key):
        value = cache.get(key)
        if value is None:
            value = cache[key] = build(key)
        return value

    return get
