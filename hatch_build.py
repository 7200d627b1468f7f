"""Hatchling build hook: compile shoulder's C kernels into the wheel (see shoulder/kernels/build.py)."""

from __future__ import annotations

import importlib.util
import tempfile
from pathlib import Path

from hatchling.builders.hooks.plugin.interface import BuildHookInterface

ROOT = Path(__file__).resolve().parent


def _builder():
    spec = importlib.util.spec_from_file_location("_build_native", ROOT / "shoulder" / "kernels" / "build.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


class CustomBuildHook(BuildHookInterface):
    def initialize(self, version, build_data):
        if self.target_name != "wheel":
            return
        native = _builder()
        if version == "editable":  # the source tree is the package: build the library into it
            native.build(ROOT / "shoulder" / "kernels")
            return
        self._tmp = tempfile.TemporaryDirectory()
        lib = native.build(Path(self._tmp.name))
        build_data["force_include"][str(lib)] = f"shoulder/kernels/{lib.name}"
        build_data["pure_python"] = False
        build_data["infer_tag"] = True

    def finalize(self, version, build_data, artifact_path):
        tmp = getattr(self, "_tmp", None)
        if tmp is not None:
            tmp.cleanup()
