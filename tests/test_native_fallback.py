"""How the compiled kernels are named, declared and loaded, and the numpy fallback when they cannot be.

- The library is named per platform and the wheel tagged ``py3-none-<platform>``.
- Its C interface is declared once, in ``shoulder/kernels/csrc/shoulder.h``: the cffi bindings are generated from
  it, and checked here against the library (every declared function is exported, with the header's type)
  and against the C compiler (the structs' layout and the constants, as the compiler sees the header).
- Hidden (``SHOULDER_NO_NATIVE``), unbuildable (no compiler) or unloadable (a broken file), the kernels
  give way to their numpy twins with one :class:`~shoulder.errors.NativeFallbackWarning`; the twins, run
  for real in a fresh process, give the compiled results to the tolerances the twin tests use.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import sysconfig
import textwrap
from pathlib import Path

import numpy as np
import pytest

import shoulder
from shoulder.kernels import build as _build_native
from shoulder.muscles import hill
from shoulder.muscles import paths as muscles
from shoulder.kernels import native
from shoulder.kernels import wrapping
from shoulder.errors import NativeFallbackWarning

REPO = Path(__file__).resolve().parents[1]

# ----------------------------------------------------------------------------- names


@pytest.mark.parametrize(("platform", "suffix"), [("linux", ".so"), ("darwin", ".dylib"), ("win32", ".dll"), ("cygwin", ".dll"), ("freebsd14", ".so")])
def test_library_is_named_per_platform(platform, suffix):
    assert _build_native.library_name("0123abcd", platform) == f"_libshoulder-0123abcd{suffix}"


def test_loaded_library_has_this_platforms_name_and_wheel_tag():
    assert native.available()
    expected = {"darwin": ".dylib", "win32": ".dll"}.get(sys.platform, ".so")
    assert native._STATE.path.suffix == expected == _build_native.library_suffix()
    tag = _build_native.wheel_platform_tag()
    assert tag.startswith("py3-none-") and tag.endswith(sysconfig.get_platform().replace("-", "_").replace(".", "_"))


# ----------------------------------------------------------------------------- the interface, declared once


def _declared_functions(cdef: str) -> list[str]:
    return re.findall(r"\b(sh_\w+)\s*\(", cdef)


def _declared_constants(cdef: str) -> list[str]:
    return sorted(set(re.findall(r"\b(SH_[A-Z0-9_]+)\b", cdef)))


def test_header_cdef_keeps_declarations_and_integer_defines_only(tmp_path):
    cdef = _build_native.header_cdef()
    assert "#include" not in cdef and "#ifndef" not in cdef and "M_PI" not in cdef and "/*" not in cdef
    assert re.search(r"^#define SH_MAX_BODIES 32$", cdef, re.M) and "sh_path_model" in cdef
    assert set(_declared_functions(cdef)) == {
        "sh_source_hash", "sh_wrap_sphere", "sh_wrap_cylinder", "sh_wrap_ellipsoid", "sh_paths", "sh_hill_force_parts",
        "sh_pressure_balls", "sh_pressure_evaluate", "sh_pressure_match", "sh_pressure_summary",
    }  # fmt: skip


def test_bindings_have_the_headers_types_and_the_library_exports_them():
    """Every function of shoulder.h, as cffi parses the header now, has the same C type in the loaded bindings
    and is exported by the loaded library; every constant has the header's value."""
    import cffi

    cdef = _build_native.header_cdef()
    fresh = cffi.FFI()
    fresh.cdef(cdef)
    fresh_lib = fresh.dlopen(str(native._STATE.path))
    ffi, lib = native._STATE.ffi, native.library()
    names = _declared_functions(cdef)
    assert len(names) == 10
    for name in names:
        assert ffi.typeof(getattr(lib, name)).cname == fresh.typeof(getattr(fresh_lib, name)).cname, name
    for name in _declared_constants(cdef):
        assert ffi.integer_const(name) == getattr(fresh_lib, name) == getattr(lib, name), name
    assert native.LAWS == {"linear": lib.SH_LAW_LINEAR, "neo-Hookean": lib.SH_LAW_NEO_HOOKEAN, "exponential": lib.SH_LAW_EXPONENTIAL}
    assert native.MAX_BODIES == 32 and native.PRESSURE_BLOCK == 8


def test_struct_layout_and_constants_agree_with_the_compiler(tmp_path):
    """cffi's ABI mode lays the structs out by the platform's rules: the C compiler must agree, field by field."""
    ffi = native._STATE.ffi
    lines, expected = [], []
    for struct in ("sh_path_model", "sh_path_out"):
        lines.append(f'printf("%zu\\n", sizeof({struct}));')
        expected.append(ffi.sizeof(struct))
        for field, info in ffi.typeof(struct).fields:
            lines.append(f'printf("%zu\\n", offsetof({struct}, {field}));')
            expected.append(info.offset)
    for name in _declared_constants(_build_native.header_cdef()):
        lines.append(f'printf("%lld\\n", (long long)({name}));')
        expected.append(ffi.integer_const(name))
    program = tmp_path / "layout.c"
    body = "\n    ".join(lines)
    program.write_text(f'#include <stddef.h>\n#include <stdio.h>\n#include "shoulder.h"\nint main(void) {{\n    {body}\n    return 0;\n}}\n')
    exe = tmp_path / "layout"
    subprocess.run([_build_native.compiler(), "-std=c11", f"-I{_build_native.SOURCE_DIR}", "-o", str(exe), str(program)], check=True)
    printed = [int(x) for x in subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout.split()]
    assert printed == expected
    assert len(expected) > 40


def test_a_changed_header_makes_new_bindings_and_a_bad_one_is_named(tmp_path):
    src = tmp_path / "csrc"
    shutil.copytree(_build_native.SOURCE_DIR, src)
    before = _build_native.write_bindings(tmp_path / "out", src)
    header = src / "shoulder.h"
    text, guard_end = header.read_text().rsplit("#endif", 1)
    header.write_text(text + "int64_t sh_new_kernel(int64_t n, const double *x);\n#endif" + guard_end)
    after = _build_native.write_bindings(tmp_path / "out", src)
    assert after != before and b"sh_new_kernel" in after.read_bytes() and b"sh_new_kernel" not in before.read_bytes()
    header.write_text(header.read_text().replace("int64_t sh_new_kernel", "int64_t sh_new_kernel oops"))
    with pytest.raises(_build_native.BuildError, match=r"shoulder\.h: cffi cannot read"):
        _build_native.write_bindings(tmp_path / "out", src)


# ----------------------------------------------------------------------------- the fallback, in this process


@pytest.fixture
def unloaded(monkeypatch):
    """native as before its first use (restored afterwards to the loaded library)."""
    for name in ("_STATE", "_ffi", "_lib"):
        monkeypatch.setattr(native, name, None)
    monkeypatch.delenv(native.HIDE_VARIABLE, raising=False)
    return monkeypatch


def _fresh_hill():
    ms = shoulder.load_model().muscle_set
    h = ms.hill
    return hill.HillParameters(max_isometric_force_N=h.max_isometric_force_N.copy(), optimal_fibre_length_m=h.optimal_fibre_length_m.copy(),
                               tendon_slack_length_m=h.tendon_slack_length_m.copy(), pennation_rad=h.pennation_rad.copy())  # fmt: skip


def test_hidden_library_warns_once_and_the_twins_run(unloaded):
    params = _fresh_hill()  # (load_model loads the library: unload it again, then hide it)
    native._STATE = None
    unloaded.setenv(native.HIDE_VARIABLE, "1")
    p, s = np.array([[0.03, 0.01, 0.0], [0.0, 0.04, 0.0]]), np.array([[-0.03, 0.012, 0.001], [0.0, -0.04, 0.001]])
    L = params.tendon_slack_length_m + 1.1 * params.optimal_fibre_length_m
    V = np.linspace(-0.2, 0.2, L.size)
    with pytest.warns(NativeFallbackWarning) as record:
        assert not native.available()
        assert not native.available()
        got = native.wrap_sphere(p, s, 0.02)
        forces = hill.force_parts(params, L, V)
        with pytest.raises(ImportError, match="SHOULDER_NO_NATIVE=1 is set"):
            native.library()
    assert len(record) == 1
    message = str(record[0].message)
    assert "SHOULDER_NO_NATIVE=1 is set" in message and "numpy twins" in message and "install" in message and "C compiler" in message
    want = wrapping.wrap_sphere(p, s, 0.02)
    np.testing.assert_array_equal(got.length, want.length)
    with pytest.raises(ImportError, match="not available"):
        hill.force_parts_compiled(params, L, V)
    for a, b in zip(forces, hill.force_parts_reference(params, L, V)):
        np.testing.assert_array_equal(a, b)


def test_no_compiler_means_the_twins_with_one_warning(unloaded, tmp_path):
    """A source tree without a library and without a C compiler: the build fails, and the fallback says why."""
    unloaded.setattr(native, "_HERE", tmp_path / "package")
    (tmp_path / "package").mkdir()
    unloaded.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    unloaded.setenv("CC", "no-such-compiler")
    unloaded.setattr(_build_native.shutil, "which", lambda name: None)
    with pytest.warns(NativeFallbackWarning, match=r"C compiler.*none was found.*numpy twins") as record:
        assert not native.available()
        assert not native.available()
    assert len(record) == 1
    assert not list((tmp_path / "package").glob("_libshoulder-*.so"))


@pytest.mark.parametrize("kind", ["not a library", "exports nothing"])
def test_unloadable_library_means_the_twins_with_one_warning(unloaded, tmp_path, kind):
    """A file of the library's name that dlopen refuses (another platform's, a truncated copy), or a library
    without the kernels' symbols (what clang makes on Windows without exports): the twins, and one warning."""
    unloaded.setattr(native, "_HERE", tmp_path)
    unloaded.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    target = tmp_path / _build_native.library_name(_build_native.source_hash())
    if kind == "not a library":
        target.write_bytes(b"\x7fELF not really")
    else:
        (tmp_path / "empty.c").write_text("int sh_something_else(void) { return 0; }\n")
        subprocess.run([_build_native.compiler(), "-shared", "-fPIC", "-o", str(target), str(tmp_path / "empty.c")], check=True)
    with pytest.warns(NativeFallbackWarning, match="numpy twins") as record:
        assert not native.available()
    assert len(record) == 1
    assert (kind == "exports nothing") == ("sh_source_hash" in str(record[0].message))


# ----------------------------------------------------------------------------- the twins against the kernels

_PROBE = textwrap.dedent(
    """
    import json, sys, warnings
    import numpy as np
    warnings.simplefilter("always")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        import shoulder
        from shoulder.muscles import hill
        from shoulder.muscles import paths as muscles
        from shoulder.kernels import native
        from shoulder.analysis.pressure import pressure_for_forces
        from shoulder.joint import cartilage as pressure
        from shoulder.joint.glenoid import NATIVE
        out = {"available": native.available()}
        for name in ("quental", "delft"):
            model = shoulder.load_model(muscles=name)
            data = model.create_data()
            q = shoulder.abduction(model=model, rate_hz=10.0).q
            rows = [muscles.lengths_jacobian_and_lines(model, data, qk) for qk in q]
            out[name] = {"length": [r[0].tolist() for r in rows], "R": [r[1].tolist() for r in rows], "W": [r[2].tolist() for r in rows],
                         "wraps": [{k: v.tolist() for k, v in muscles.path_state(model, data, qk).wraps.items()} for qk in q[::6]]}
            if name == "quental":
                L = np.array(out[name]["length"])
                V = np.gradient(L, 0.1, axis=0)
                active, passive = hill.force_parts(model.muscle_set.hill, L, V)
                out["hill"] = [active.tolist(), passive.tolist()]
                res = shoulder.solve(model, shoulder.abduction(model=model, duration_s=1.0, rate_hz=10.0), shoulder.GH.IDEAL)
                out["activations"] = res.activations.tolist()
        mesh = pressure.cap_mesh(NATIVE.cap)
        forces = [F * NATIVE.cap.frame[:, 2] + d for F in (50.0, 400.0, 1500.0) for d in ([0, 0, 0], [20.0, -30.0, 10.0])]
        out["pressure"] = []
        for F in forces:
            p = pressure.contact_pressure(mesh, None, head_radius_m=NATIVE.contact.head_radius_m, force_N=F)
            out["pressure"].append([p.displacement_m.tolist(), p.pressure_Pa.tolist(), p.iterations, p.peak_Pa, p.area_m2])
        table = pressure_for_forces(NATIVE, np.array(forces), mesh=mesh)
        out["table"] = [list(table.columns), table.drop(columns="force_error_pct").to_numpy(float).tolist()]
        out["warnings"] = [[type(w.message).__name__, str(w.message)] for w in caught]
    json.dump(out, sys.stdout)
    """
)


def _probe(env_extra: dict) -> dict:
    env = {**os.environ, "PYTHONPATH": str(REPO), **env_extra}
    proc = subprocess.run([sys.executable, "-c", _PROBE], cwd=REPO, env=env, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout)


@pytest.fixture(scope="module")
def twins_and_kernels():
    return _probe({native.HIDE_VARIABLE: "1"}), _probe({native.HIDE_VARIABLE: "0"})


def test_hidden_library_gives_one_warning_in_a_fresh_process(twins_and_kernels):
    twins, kernels = twins_and_kernels
    assert not twins["available"] and kernels["available"]
    assert [w[0] for w in twins["warnings"]] == ["NativeFallbackWarning"]
    assert kernels["warnings"] == []


def test_twins_give_the_compiled_paths(twins_and_kernels):
    """Lengths, R and W at every pose of the abduction (10 Hz), both sets: the tolerances of tests/test_native.py."""
    twins, kernels = twins_and_kernels
    for name in ("quental", "delft"):
        a, b = twins[name], kernels[name]
        np.testing.assert_allclose(a["length"], b["length"], atol=1e-10, rtol=0)  # the ellipsoid to its Newton tolerance
        np.testing.assert_allclose(a["W"], b["W"], atol=1e-8, rtol=0)
        np.testing.assert_allclose(a["R"], b["R"], atol=1e-8, rtol=0)
        assert a["wraps"] == b["wraps"]
        assert np.array(b["length"]).shape[0] == 31


def test_twins_give_the_compiled_hill_forces_and_load_sharing(twins_and_kernels):
    """The fallback's Hill forces are the kernel's of the same lengths and rates, to rounding (the tolerance of
    tests/test_hill.py); its load sharing gives the compiled activations."""
    twins, kernels = twins_and_kernels
    params = shoulder.load_model().muscle_set.hill
    L = np.array(twins["quental"]["length"])
    V = np.gradient(L, 0.1, axis=0)  # as in the probe (JSON carries the floats exactly)
    assert hill.force_parts_compiled(params, L, V) is not None
    compiled = hill.force_parts(params, L, V)
    f0 = params.max_isometric_force_N
    np.testing.assert_allclose(twins["hill"][0], compiled[0], rtol=2e-15, atol=0)
    np.testing.assert_allclose(twins["hill"][1], compiled[1], rtol=2e-15, atol=1e-15 * np.max(f0))
    # Two QPs of terms that agree to ~1e-14 (paths above), each solved to ProxSuite's eps_abs of 1e-10
    # (Options.qp_eps_abs) from the same warm starts: 6e-15 measured.
    np.testing.assert_allclose(twins["activations"], kernels["activations"], rtol=0, atol=1e-8)


def test_twins_give_the_compiled_pressure(twins_and_kernels):
    """Force matches on the native cap: the same Newton iterations, head position to rounding (tests/test_native_pressure.py)."""
    twins, kernels = twins_and_kernels
    for (H_a, p_a, it_a, peak_a, area_a), (H_b, p_b, it_b, peak_b, area_b) in zip(twins["pressure"], kernels["pressure"], strict=True):
        assert it_a == it_b
        np.testing.assert_allclose(H_a, H_b, rtol=0, atol=1e-14)
        np.testing.assert_allclose(p_a, p_b, rtol=0, atol=1e-11 * peak_b)
        assert peak_a == pytest.approx(peak_b, rel=1e-11) and area_a == pytest.approx(area_b, rel=1e-12)
    # The table of those forces (its per-frame loop): the tolerances of the compiled table against the reference's.
    assert twins["table"][0] == kernels["table"][0]
    np.testing.assert_allclose(twins["table"][1], kernels["table"][1], rtol=1e-10, atol=1e-12)


# ----------------------------------------------------------------------------- a wheel built without a compiler


@pytest.mark.slow
def test_wheel_without_a_compiler_is_pure_and_runs_the_twins(tmp_path):
    """No C compiler on the PATH: the wheel still builds (py3-none-any, no library), installs and runs, with one warning."""
    empty = tmp_path / "bin"
    empty.mkdir()
    env = {"PATH": str(empty), "HOME": str(tmp_path), "CC": "no-such-compiler"}
    wheels = tmp_path / "wheels"
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--quiet", "--no-deps", "--no-build-isolation", "-w", str(wheels), str(REPO)], check=True, env=env)
    (wheel,) = wheels.glob("shoulder-*.whl")
    assert wheel.name.endswith("-py3-none-any.whl"), wheel.name
    site = tmp_path / "site"
    subprocess.run([sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", "--target", str(site), str(wheel)], check=True, env=env)
    assert not list((site / "shoulder").glob("_libshoulder-*"))
    probe = textwrap.dedent(
        """
        import json, warnings
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            import shoulder
            from shoulder.muscles import paths as muscles
            from shoulder.kernels import native
            model = shoulder.load_model()
            q = shoulder.abduction(model=model).q[150]
            L = muscles.bundle_lengths(model, model.create_data(), q)
            print(json.dumps({"file": shoulder.__file__, "available": native.available(), "L": L.tolist(),
                              "warnings": [[type(w.message).__name__, str(w.message)] for w in caught]}))
        """
    )
    out = subprocess.run([sys.executable, "-c", probe], cwd=tmp_path, capture_output=True, text=True,
                         env={**env, "PYTHONPATH": str(site), "XDG_CACHE_HOME": str(tmp_path / "cache")})  # fmt: skip
    assert out.returncode == 0, out.stderr
    got = json.loads(out.stdout)
    assert Path(got["file"]).is_relative_to(site) and not got["available"]
    assert len(got["warnings"]) == 1 and got["warnings"][0][0] == "NativeFallbackWarning"
    assert "C compiler" in got["warnings"][0][1]
    model = shoulder.load_model()
    expected = muscles.bundle_lengths(model, model.create_data(), shoulder.abduction(model=model).q[150])
    np.testing.assert_allclose(got["L"], expected, atol=1e-10, rtol=0)
