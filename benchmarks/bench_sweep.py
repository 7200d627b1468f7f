"""A 32-case sweep on a 2-worker LocalCluster against a 1-worker one (target: at least 1.7× faster).

    .venv/bin/python benchmarks/bench_sweep.py [--runs 3] [--rate-hz 100]

Each run is a fresh sweep (new output folder, new cluster: its start-up is counted) of the
paper's abduction at ``--rate-hz`` (by default its own 100 Hz: 301 frames, about 0.3 s a
case) with the clearance GH law; the median wall time of ``--runs`` runs per worker count is
reported with the ratio. Worker start-up matters: with spawned workers (a fresh interpreter
each, about 0.5 s, plus 0.2 s to close) the speed-up was 1.5x; forked ones start in 0.1 s.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

from shoulder.studies import sweep

SPEC = """
[study]
name = "abduction"
gh = "clearance"
rate_hz = {rate_hz}

[grid]
clearance_mm = [1.0, 1.7]
stiffness_N_per_mm1_5 = [400, 600]
head_radius_mm = [24, 26]
muscle_strength_scale = [1.0, 1.5]
hand_mass_kg = [0.0, 1.0]
"""


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", type=int, default=3)
    p.add_argument("--rate-hz", type=float, default=100.0)
    args = p.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        spec_path = Path(tmp) / "bench.toml"
        spec_path.write_text(SPEC.format(rate_hz=args.rate_hz))
        spec = sweep.read_spec(spec_path)
        assert len(spec.cases) == 32
        times = {1: [], 2: []}
        for run in range(args.runs):
            for workers in (1, 2):
                start = time.perf_counter()
                report = sweep.run_sweep(spec, Path(tmp) / f"w{workers}-{run}", workers=workers, progress=False)
                times[workers].append(time.perf_counter() - start)
                assert report.computed == 32 and (report.summary["status"] == "ok").all()
                print(f"run {run}: {workers} worker(s): {times[workers][-1]:.1f} s", flush=True)
    t1, t2 = statistics.median(times[1]), statistics.median(times[2])
    ratio = t1 / t2
    print(f"32 cases at {args.rate_hz:g} Hz: 1 worker {t1:.1f} s, 2 workers {t2:.1f} s (medians of {args.runs}); speed-up {ratio:.2f}× (target ≥ 1.7×)")
    return 0 if ratio >= 1.7 else 1


if __name__ == "__main__":
    sys.exit(main())
