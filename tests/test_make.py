"""The Makefile's test target: it installs what the tests need, Chromium included where the system allows.

The target's branches are run for real with a PATH that holds only ``id`` (no browser, no apt-get), so
nothing is installed; the branch that installs (root with apt-get) is what .ci/run takes on CI.
"""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import pytest

from conftest import REPO, _no_chromium_reason


def _make(*args, path: str, env: dict | None = None) -> subprocess.CompletedProcess:
    make = shutil.which("make")
    assert make, "make is needed to run the project's tests (make test)"
    environ = {"PATH": path, "HOME": os.environ.get("HOME", "/tmp"), **(env or {})}
    return subprocess.run([make, "-s", "-C", str(REPO), *args], capture_output=True, text=True, env=environ, timeout=60)


@pytest.fixture
def bare_path(tmp_path):
    """A PATH with ``id`` and nothing else: no Chromium, no apt-get."""
    (tmp_path / "id").symlink_to(shutil.which("id"))
    return str(tmp_path)


def test_make_test_installs_chromium_before_pytest():
    make = shutil.which("make")
    assert make, "make is needed to run the project's tests (make test)"
    plan = subprocess.run([make, "-n", "-C", str(REPO), "test"], capture_output=True, text=True, check=True, timeout=60).stdout
    assert plan.index("apt-get install -y -qq --no-install-recommends chromium") < plan.index("-m pytest")
    assert "apt-get update" in plan


def test_chromium_target_is_quick_and_silent_when_a_browser_is_there(tmp_path, bare_path):
    browser = tmp_path / "chromium"
    browser.write_text("#!/bin/sh\n")
    browser.chmod(0o755)
    done = _make("chromium", path=bare_path)
    assert done.returncode == 0 and done.stdout == "" and done.stderr == ""


def test_chromium_target_says_why_it_cannot_install(bare_path):
    done = _make("chromium", path=bare_path)
    assert done.returncode == 0, done.stderr
    assert "no headless Chromium (chromium chromium-browser google-chrome) on PATH" in done.stdout
    assert "no apt-get here: install Chromium with your system's package manager" in done.stdout
    assert "the viewer's screenshot test will be skipped" in done.stdout
    required = _make("chromium", path=bare_path, env={"SHOULDER_REQUIRE_CHROMIUM": "1"})
    assert required.returncode != 0 and "SHOULDER_REQUIRE_CHROMIUM is set: stopping" in required.stdout


def test_screenshot_tests_skip_with_the_reason_without_chromium(bare_path, monkeypatch):
    monkeypatch.setenv("PATH", bare_path)
    reason = _no_chromium_reason()
    assert reason.startswith("no headless Chromium on PATH (chromium, chromium-browser, google-chrome)")
    assert "sudo apt-get install -y --no-install-recommends chromium" in reason
    (Path(bare_path) / "chromium-browser").symlink_to(shutil.which("id"))
    assert _no_chromium_reason() is None
