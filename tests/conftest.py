"""Shared fixtures: one model per session (it is immutable), a fresh workspace per test."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import numpy as np
import pytest

import shoulder

REPO = Path(__file__).resolve().parents[1]

CHROMIUM_NAMES = ("chromium", "chromium-browser", "google-chrome")
"""Where the viewer's screenshot test looks for a headless browser (as the Makefile's chromium target)."""


def _no_chromium_reason() -> str | None:
    """Why the screenshot tests cannot run here, or None when a Chromium is on PATH."""
    if any(shutil.which(name) for name in CHROMIUM_NAMES):
        return None
    how = "make test installs it when run as root on Debian" if shutil.which("apt-get") else "install it with the system's package manager"
    return (
        f"no headless Chromium on PATH ({', '.join(CHROMIUM_NAMES)}): {how}; "
        "or run 'sudo apt-get install -y --no-install-recommends chromium'"
    )


def pytest_collection_modifyitems(config, items):
    """Skip the tests that drive a headless Chromium (marked ``chromium``, or named ``*screenshot*``) when
    there is none, with the reason; unless SHOULDER_REQUIRE_CHROMIUM is set (CI), when they run and fail."""
    needs = [item for item in items if item.get_closest_marker("chromium") or "screenshot" in item.name]
    if not needs or os.environ.get("SHOULDER_REQUIRE_CHROMIUM"):
        return
    reason = _no_chromium_reason()
    if reason is not None:
        for item in needs:
            item.add_marker(pytest.mark.skip(reason=reason))


def shared_dir() -> Path | None:
    """The project's ../shared folder (source data), or None where it is absent (a user's machine)."""
    env = os.environ.get("SHOULDER_SHARED_DIR")
    path = Path(env) if env else REPO.parent / "shared"
    return path if path.is_dir() else None


@pytest.fixture(scope="session")
def model() -> shoulder.Model:
    return shoulder.load_model()


@pytest.fixture
def data(model) -> shoulder.Data:
    return model.create_data()


@pytest.fixture(scope="session")
def abduction_motion(model) -> shoulder.Motion:
    return shoulder.abduction(start_deg=13.0, stop_deg=109.0, duration_s=3.0, rate_hz=100.0, model=model)


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20261212)


def random_configuration(model, rng, *, gh_translation_m: float = 0.003) -> np.ndarray:
    """A random configuration: random unit quaternions, small GH translation, joint angles in range."""
    pm = model.pin_model
    q = np.zeros(model.nq)
    for j in model.joints.values():
        if j.kind == "revolute":
            q[j.idx_q] = rng.uniform(*j.range_rad[0])
            continue
        i = j.idx_q if j.kind == "spherical" else j.idx_q + 3
        quat = rng.normal(size=4)
        q[i : i + 4] = quat / np.linalg.norm(quat)
        if j.kind == "free_flyer":
            q[j.idx_q : j.idx_q + 3] = rng.uniform(-gh_translation_m, gh_translation_m, 3)
    assert pm.nq == len(q)
    return q
