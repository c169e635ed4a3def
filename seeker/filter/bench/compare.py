#!/usr/bin/env python3
"""Times the Python non-dominance libraries against seeker-filter on the same points.

Runs the Rust benchmark (`cargo bench -p seeker-filter --bench front`), which generates the
three 4-criterion families with a fixed seed, times our incremental archive and batch path,
and writes the points as .npy files; then times moocore `is_nondominated`, pymoo
`find_non_dominated` and paretoset (numba) on those same files in this one run, and prints a
table with the ratios. The libraries are installed from PyPI into a virtual environment
(default: ~/.cache/seeker-filter-bench-venv) on first use.

Usage: python3 seeker/filter/bench/compare.py [--n 1000000] [--paretoset-max 20000]
"""

import argparse
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

PACKAGES = ["numpy", "moocore", "pymoo", "paretoset"]
FAMILIES = ["uniform", "noisy_simplex", "simplex"]
REPO = Path(__file__).resolve().parents[3]


def ensure_venv(venv: Path) -> None:
    """Re-runs this script inside a venv that has the libraries, creating it if needed."""
    if Path(sys.prefix).resolve() == venv.resolve():
        return
    python = venv / "bin" / "python"
    if not python.exists():
        print(f"creating {venv} and installing {' '.join(PACKAGES)} from PyPI", flush=True)
        subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
        subprocess.run([str(python), "-m", "pip", "install", "-q", *PACKAGES], check=True)
    os.execv(str(python), [str(python), *sys.argv])


def run_rust(n: int, points_dir: Path) -> dict:
    """Runs the Rust bench, which also writes the points; returns its figures per family."""
    env = dict(os.environ, FILTER_BENCH_N=str(n), FILTER_BENCH_WRITE=str(points_dir))
    out = subprocess.run(
        ["cargo", "bench", "-p", "seeker-filter", "--bench", "front"],
        cwd=REPO, env=env, check=True, capture_output=True, text=True,
    ).stdout
    print(out, flush=True)
    rows = {}
    for line in out.splitlines():
        parts = line.split()
        if parts and parts[0] in FAMILIES:
            rows[parts[0]] = {
                "survivors": int(parts[1]),
                "inc_s": float(parts[3]), "batch_s": float(parts[4]),
                "inc_cpu": float(parts[5]), "batch_cpu": float(parts[6]),
            }
    return rows


def timed(f, *args):
    """Wall and CPU seconds of one call, and its result."""
    w, c = time.perf_counter(), time.process_time()
    r = f(*args)
    return time.perf_counter() - w, time.process_time() - c, r


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=1_000_000, help="points per family")
    ap.add_argument("--venv", type=Path,
                    default=Path.home() / ".cache" / "seeker-filter-bench-venv")
    ap.add_argument("--paretoset-max", type=int, default=20_000,
                    help="paretoset (quadratic on large fronts) runs on the first this many "
                         "points of the simplex families; the uniform family always in full")
    args = ap.parse_args()
    ensure_venv(args.venv)

    import numpy as np
    import moocore
    import pymoo
    from paretoset import paretoset
    from pymoo.util.nds.non_dominated_sorting import find_non_dominated

    print(f"numpy {np.__version__}, moocore {moocore.__version__}, pymoo {pymoo.__version__}")
    # numba compiles on the first call; that is not what is being measured.
    paretoset(np.random.default_rng(0).random((100, 4)), sense=["min"] * 4, distinct=False)

    with tempfile.TemporaryDirectory() as tmp:
        ours = run_rust(args.n, Path(tmp))
        table = []
        for fam in FAMILIES:
            pts = np.load(Path(tmp) / f"{fam}.npy")
            mw, mc, mask = timed(lambda p: moocore.is_nondominated(p, keep_weakly=True), pts)
            pw, pc, idx = timed(find_non_dominated, pts)
            m = len(pts) if fam == "uniform" else min(len(pts), args.paretoset_max)
            sw, sc, smask = timed(
                lambda p: paretoset(p, sense=["min"] * 4, distinct=False), pts[:m])
            # Every library must find the same survivors as we do, or the timings mean nothing.
            assert int(mask.sum()) == ours[fam]["survivors"], (fam, int(mask.sum()))
            assert len(idx) == ours[fam]["survivors"], (fam, len(idx))
            if m == len(pts):
                assert int(smask.sum()) == ours[fam]["survivors"], (fam, int(smask.sum()))
            table.append((fam, ours[fam], (mw, mc), (pw, pc), (sw, sc, m)))

    n = args.n
    # The machine is shared: wall-clock time includes waiting for a core, CPU time does not,
    # so both are printed and the ratios are given for both.
    for label, wi in (("wall-clock", 0), ("CPU", 1)):
        print()
        print(f"{label} seconds, {n:,} points per family, 4 minimized criteria")
        print()
        print("| family | survivors | seeker incremental | seeker batch | moocore | pymoo "
              "| paretoset | best library | incremental vs best | batch vs best |")
        print("|---|---|---|---|---|---|---|---|---|---|")
        for fam, o, m_t, p_t, (sw, sc, m) in table:
            inc = o["inc_s"] if wi == 0 else o["inc_cpu"]
            bat = o["batch_s"] if wi == 0 else o["batch_cpu"]
            s_t = (sw, sc)[wi]
            libs = [m_t[wi], p_t[wi]] + ([s_t] if m == n else [])
            best = min(libs)
            ps = f"{s_t:.3f}" if m == n else f"{s_t:.3f} at {m:,} points"
            print(f"| {fam} | {o['survivors']:,} ({100 * o['survivors'] / n:.1f} %) "
                  f"| {inc:.3f} | {bat:.3f} | {m_t[wi]:.3f} | {p_t[wi]:.3f} | {ps} "
                  f"| {best:.3f} | {best / inc:.2f}x | {best / bat:.2f}x |")
    print("\nratios are best library time / ours: above 1 we are faster; the best library is "
          "taken over those run on the full set")


if __name__ == "__main__":
    main()
