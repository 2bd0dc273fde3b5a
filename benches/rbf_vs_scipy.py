"""canter's RBF engine against scipy.interpolate.RBFInterpolator, side by side.

Run from the repository root:

    python3 benches/rbf_vs_scipy.py

One global problem, solved by both in the same run: 1,500 centres uniform in a
horse-sized box (x in [-0.4, 0.4] m, y in [0, 1.8] m, z in [-1.2, 1.2] m), 87,000
evaluation points in the same box, smooth 3-component values, the Gaussian kernel
exp(-(r/s)^2) (scipy's 'gaussian' with epsilon = 1/s) and a degree-1 polynomial part.
Each side fits and evaluates --repeat times; the medians of fit + evaluate are compared.

canter runs as `examples/rbf_global.rs` (built here with
`cargo build --release --example rbf_global`); scipy runs in a subprocess of this
script without OPENBLAS_CORETYPE and OPENBLAS_L2_SIZE in its environment, so OpenBLAS
picks its fastest kernel for the processor (reported through threadpoolctl). numpy,
scipy and threadpoolctl are installed once into a venv under target/ when this Python
lacks them; later runs reuse it without downloading.

The last line printed is `ratio_scipy_over_canter=X max_rel_diff=Y`: X is scipy's median
over canter's median (fit + evaluate), Y the largest difference of the two evaluations
over all points and components, relative to the max-norm of scipy's values.
"""

import argparse
import importlib.util
import json
import os
import struct
import subprocess
import sys
import tempfile
import time
import venv
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
VENV = REPO / "target" / "scipy-venv"
REQUIREMENTS = ["numpy", "scipy", "threadpoolctl"]

CENTRES = 1_500
POINTS = 87_000
BOX_LO = (-0.4, 0.0, -1.2)  # metres
BOX_HI = (0.4, 1.8, 1.2)
SEED = 20261214
# The Gaussian shape s: with s = 0.15 m the 1,500 x 1,500 kernel matrix has a condition
# number near 3e4 (about 1e3 at 0.1 m, 9e5 at 0.2 m, 6e7 at 0.25 m), so both solvers
# agree to near rounding.
SHAPE_M = 0.15
# Variables that slow a current OpenBLAS when set; removed for scipy's command only.
OPENBLAS_OVERRIDES = ("OPENBLAS_CORETYPE", "OPENBLAS_L2_SIZE")


def venv_python() -> Path:
    return VENV / ("Scripts/python.exe" if os.name == "nt" else "bin/python")


def venv_has_requirements() -> bool:
    probe = "import " + ", ".join(REQUIREMENTS)
    return subprocess.run([venv_python(), "-c", probe], capture_output=True).returncode == 0


def ensure_requirements() -> None:
    """Re-runs this script under a Python that has numpy, scipy and threadpoolctl: this
    one if it has them, else the venv under target/ (created and filled once)."""
    if all(importlib.util.find_spec(r) for r in REQUIREMENTS):
        return
    python = venv_python()
    if not python.exists():
        print(f"creating {VENV}", file=sys.stderr)
        venv.create(VENV, with_pip=True)
    if not venv_has_requirements():
        print(f"installing {' '.join(REQUIREMENTS)} into {VENV}", file=sys.stderr)
        subprocess.run([python, "-m", "pip", "install", "-q", *REQUIREMENTS], check=True)
    os.execv(python, [str(python), str(Path(__file__).resolve()), *sys.argv[1:]])


def median(xs):
    xs = sorted(xs)
    k = len(xs) // 2
    return xs[k] if len(xs) % 2 else 0.5 * (xs[k - 1] + xs[k])


def make_problem():
    """Centres, values at them and evaluation points, the same on every run."""
    import numpy as np

    rng = np.random.default_rng(SEED)
    centres = rng.uniform(BOX_LO, BOX_HI, size=(CENTRES, 3))
    points = rng.uniform(BOX_LO, BOX_HI, size=(POINTS, 3))
    x, y, z = centres.T
    values = np.column_stack(
        [np.sin(2 * x) + np.cos(3 * y), np.sin(2 * y) * np.cos(z), np.sin(1.5 * z + x)]
    )
    return centres, values, points


def write_problem(path: Path, shape_m: float, centres, values, points) -> None:
    """The format `examples/rbf_global.rs` reads: u64 n, u64 m, f64 s, then the f64 rows
    of the centres, the values and the points, all little-endian."""
    with open(path, "wb") as f:
        f.write(struct.pack("<QQd", len(centres), len(points), shape_m))
        for a in (centres, values, points):
            f.write(a.astype("<f8").tobytes())


def read_values(path: Path):
    import numpy as np

    return np.fromfile(path, dtype="<f8").reshape(-1, 3)


def build_canter() -> Path:
    """Builds the example (incremental) and returns its executable."""
    cmd = ["cargo", "build", "--release", "--example", "rbf_global", "--message-format=json"]
    run = subprocess.run(cmd, cwd=REPO, stdout=subprocess.PIPE, text=True, check=True)
    for line in run.stdout.splitlines():
        msg = json.loads(line)
        if msg.get("reason") == "compiler-artifact" and msg.get("executable"):
            if msg["target"]["name"] == "rbf_global":
                return Path(msg["executable"])
    sys.exit("cargo built no rbf_global executable")


def run_canter(exe: Path, problem: Path, out: Path, repeat: int) -> dict:
    cmd = [str(exe), str(problem), str(out), "--repeat", str(repeat)]
    run = subprocess.run(cmd, stdout=subprocess.PIPE, text=True, check=True)
    return json.loads(run.stdout.strip().splitlines()[-1])


def run_scipy(problem: Path, out: Path, repeat: int) -> dict:
    env = {k: v for k, v in os.environ.items() if k not in OPENBLAS_OVERRIDES}
    cmd = [sys.executable, str(Path(__file__).resolve()), "--scipy-worker",
           str(problem), str(out), "--repeat", str(repeat)]
    run = subprocess.run(cmd, stdout=subprocess.PIPE, text=True, check=True, env=env)
    return json.loads(run.stdout.strip().splitlines()[-1])


def scipy_worker(problem: Path, out: Path, repeat: int) -> None:
    """scipy's half, in its own process: fit + evaluate `repeat` times, one JSON line."""
    import numpy as np
    from scipy.interpolate import RBFInterpolator
    from threadpoolctl import threadpool_info

    raw = problem.read_bytes()
    n, m, shape_m = struct.unpack_from("<QQd", raw)
    data = np.frombuffer(raw, dtype="<f8", offset=24).reshape(-1, 3)
    centres, values, points = data[:n], data[n : 2 * n], data[2 * n :]
    assert len(points) == m

    fit, evaluate, total = [], [], []
    for _ in range(repeat):
        t0 = time.perf_counter()
        rbf = RBFInterpolator(centres, values, kernel="gaussian", epsilon=1 / shape_m, degree=1)
        t1 = time.perf_counter()
        result = rbf(points)
        t2 = time.perf_counter()
        fit.append(t1 - t0)
        evaluate.append(t2 - t1)
        total.append(t2 - t0)
    result.astype("<f8").tofile(out)

    blas = [i for i in threadpool_info() if i["user_api"] == "blas"]
    blas.sort(key=lambda b: b["version"])
    print(json.dumps({
        "repeat": repeat,
        "blas": [f"{b['internal_api']} {b['version']} {b.get('architecture')}" for b in blas],
        "threads": max((b["num_threads"] for b in blas), default=1),
        "median_total_s": median(total),
        "median_fit_s": median(fit),
        "median_evaluate_s": median(evaluate),
    }))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeat", type=int, default=5, help="runs per side (median)")
    parser.add_argument("--shape", type=float, default=SHAPE_M, help="Gaussian s, metres")
    parser.add_argument("--scipy-worker", nargs=2, metavar=("PROBLEM", "OUT"),
                        help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.scipy_worker:
        scipy_worker(*map(Path, args.scipy_worker), args.repeat)
        return

    ensure_requirements()
    import numpy as np
    import scipy

    exe = build_canter()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        problem, canter_out, scipy_out = tmp / "problem.bin", tmp / "canter.bin", tmp / "scipy.bin"
        write_problem(problem, args.shape, *make_problem())
        canter = run_canter(exe, problem, canter_out, args.repeat)
        sp = run_scipy(problem, scipy_out, args.repeat)
        ours, theirs = read_values(canter_out), read_values(scipy_out)

    # Max over points and components of |canter - scipy|, over the max-norm of scipy's.
    max_rel_diff = np.abs(ours - theirs).max() / np.abs(theirs).max()
    ratio = sp["median_total_s"] / canter["median_total_s"]

    print(f"problem: {CENTRES} centres, {POINTS} points, gaussian s = {args.shape} m "
          f"(epsilon = {1 / args.shape:.6g}), degree-1 polynomial, 3 components, "
          f"{args.repeat} runs each")
    print(f"canter: median fit+evaluate {canter['median_total_s']:.4f} s "
          f"(fit {canter['median_fit_s']:.4f} s, evaluate {canter['median_evaluate_s']:.4f} s), "
          f"{canter['threads']} threads, ridge {canter['ridge']:g}")
    print(f"scipy {scipy.__version__} (numpy {np.__version__}, {', '.join(sp['blas'])}): "
          f"median fit+evaluate {sp['median_total_s']:.4f} s "
          f"(fit {sp['median_fit_s']:.4f} s, evaluate {sp['median_evaluate_s']:.4f} s), "
          f"{sp['threads']} BLAS threads")
    print(f"ratio_scipy_over_canter={ratio:.3f} max_rel_diff={max_rel_diff:.3e}")


if __name__ == "__main__":
    main()
