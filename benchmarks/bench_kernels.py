"""Per-call cost of the compiled kernels through their Python bindings (median of many calls, µs).

Run ``python benchmarks/bench_kernels.py``; with ``SHOULDER_NO_NATIVE=1`` the same calls run on the
numpy twins (the fallback when the library cannot be built or loaded). Figures:

- ``paths_<set>``: :func:`shoulder.muscles.paths.lengths_and_jacobian` at one pose of the default abduction
  (warm workspace), and ``paths_<set>_kernel`` the kernel call alone (``PathWorkspace.evaluate``);
- ``hill_force_parts``: :func:`shoulder.muscles.hill.force_parts` of the 69 bundles at one frame, with its checks,
  and ``hill_kernel`` the kernel call alone;
- ``pressure_match``: one force match on the native cap (``PressureMatcher``), and
  ``wrap_sphere_1``: :func:`shoulder.kernels.native.wrap_sphere` of one segment (the binding's fixed cost).
"""

from __future__ import annotations

import json
import statistics
import sys
import time
import warnings


def _median_us(fn, calls: int, rounds: int = 7) -> float:
    """Median over rounds of the mean time of ``calls`` calls, µs."""
    fn()
    samples = []
    for _ in range(rounds):
        t0 = time.perf_counter()
        for _ in range(calls):
            fn()
        samples.append((time.perf_counter() - t0) / calls)
    return 1e6 * statistics.median(samples)


def main() -> dict:
    import numpy as np

    warnings.simplefilter("ignore")  # the fallback's one warning, when SHOULDER_NO_NATIVE is set
    import shoulder
    from shoulder.muscles import hill
    from shoulder.muscles import paths as muscles
    from shoulder.kernels import native

    compiled = native.available()
    out = {"compiled": compiled}
    for name in ("quental", "delft"):
        model = shoulder.load_model(muscles=name)
        data = model.create_data()
        qs = shoulder.abduction(model=model).q
        it = iter(range(10**9))

        def paths():
            muscles.lengths_and_jacobian(model, data, qs[next(it) % len(qs)])

        out[f"paths_{name}"] = _median_us(paths, 20 if not compiled else 300)
        if compiled:
            ws = data.paths
            out[f"paths_{name}_kernel"] = _median_us(lambda: ws.evaluate(lines=True), 2000)

    model = shoulder.load_model()
    params = model.muscle_set.hill
    data = model.create_data()
    L, _ = muscles.lengths_and_jacobian(model, data, qs[100] if len(qs) > 100 else qs[0])
    L = np.ascontiguousarray(L)
    V = np.linspace(-0.05, 0.05, L.size)
    out["hill_force_parts"] = _median_us(lambda: hill.force_parts(params, L, V), 5000)
    if compiled:
        out["hill_kernel"] = _median_us(lambda: hill.force_parts_compiled(params, L, V), 5000)
        p = np.array([[0.03, 0.01, 0.0]])
        s = np.array([[-0.03, 0.012, 0.001]])
        out["wrap_sphere_1"] = _median_us(lambda: native.wrap_sphere(p, s, 0.02), 5000)

    from shoulder.joint import glenoid
    from shoulder.joint import cartilage as pressure

    geometry = glenoid.PRESETS[0]
    mesh = pressure.cap_mesh(geometry.cap)
    layers = pressure.CartilageLayers()
    F = 400.0 * geometry.cap.frame[:, 2]
    r_h = geometry.contact.head_radius_m
    out["pressure_match"] = _median_us(lambda: pressure.contact_pressure(mesh, layers, head_radius_m=r_h, force_N=F), 50 if compiled else 3)
    return out


if __name__ == "__main__":
    res = main()
    for k, v in res.items():
        print(f"{k:<22} {v:10.2f} µs" if not isinstance(v, bool) else f"{k:<22} {v}")
    if len(sys.argv) > 1:
        with open(sys.argv[1], "w") as f:
            json.dump(res, f, indent=2)
