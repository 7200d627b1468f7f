"""An installed copy (a wheel, not the source tree) finds the bundled urdf/ and meshes/ and its compiled kernels."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


@pytest.mark.slow
def test_wheel_carries_the_model_files(tmp_path):
    wheels = tmp_path / "wheels"
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--quiet", "--no-deps", "--no-build-isolation", "-w", str(wheels), str(REPO)],
        check=True,
    )
    (wheel,) = wheels.glob("shoulder-*.whl")
    assert not wheel.name.endswith("-none-any.whl"), f"{wheel.name}: a wheel with compiled kernels is platform-specific"
    assert "-py3-none-" in wheel.name, f"{wheel.name}: the kernels do not use the Python C API, so one wheel serves every Python 3"
    site = tmp_path / "site"
    subprocess.run([sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", "--target", str(site), str(wheel)], check=True)
    probe = textwrap.dedent(
        """
        import shoulder, shoulder._resources as r
        from pathlib import Path
        assert Path(shoulder.__file__).is_relative_to(Path(r"{site}")), shoulder.__file__
        assert r.data_root() == Path(r"{site}") / "shoulder" / "_data", r.data_root()
        meshes = sorted(p.name for p in r.meshes_dir().glob("*.stl"))
        assert meshes == ["clavicle.stl", "humerus.stl", "radius.stl", "scapula.stl", "thorax_ribs.stl", "thorax_spine.stl", "ulna.stl"], meshes
        import shoulder.kernels.native as native
        lib, bindings = native._locate()  # the compiled kernels came with the wheel: nothing is built at run time
        assert lib.parent == bindings.parent == Path(r"{site}") / "shoulder" / "kernels", (lib, bindings)
        assert native.available() and native.library_hash() in lib.name
        m = shoulder.load_model()
        assert (m.nq, m.nv) == (17, 14)
        print("ok", m.urdf_path)
        """
    ).format(site=site)
    out = subprocess.run(
        [sys.executable, "-c", probe],
        cwd=tmp_path,  # not the repository: the source tree must not be importable
        env={"PYTHONPATH": str(site), "PATH": "/usr/bin:/bin"},
        capture_output=True,
        text=True,
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.startswith("ok ") and str(site) in out.stdout
