"""Hatchling build hook: compile shoulder's C kernels into the wheel (see shoulder/kernels/build.py).

The library does not use the Python C API (cffi's ABI mode loads it), so a wheel with it is tagged
``py3-none-<platform>``. Without a C compiler the build does not fail: it warns and makes a pure wheel,
whose kernels run as their numpy twins (``shoulder.kernels.native.available()`` is then False, with one warning),
or are built on first use once a compiler is installed.
"""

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
        try:
            if version == "editable":  # the source tree is the package: build the library into it
                native.build(ROOT / "shoulder" / "kernels")
                return
            self._tmp = tempfile.TemporaryDirectory()
            lib = native.build(Path(self._tmp.name))
        except native.BuildError as err:
            self.app.display_warning(
                f"shoulder: the compiled kernels were not built, so this is a pure-Python wheel whose kernels run "
                f"as their numpy twins (slower, same results); install a C compiler and rebuild to get them.\n{err}"
            )
            return
        bindings = lib.with_name(native.bindings_name(native.source_hash()))
        for path in (lib, bindings):
            build_data["force_include"][str(path)] = f"shoulder/kernels/{path.name}"
        build_data["pure_python"] = False
        build_data["tag"] = native.wheel_platform_tag()

    def finalize(self, version, build_data, artifact_path):
        tmp = getattr(self, "_tmp", None)
        if tmp is not None:
            tmp.cleanup()
