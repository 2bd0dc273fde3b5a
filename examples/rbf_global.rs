//! Times canter's RBF engine on one global problem read from a file: the canter half of
//! the side-by-side benchmark against scipy.interpolate.RBFInterpolator.
//!
//! `benches/rbf_vs_scipy.py` writes the problem, builds this example with
//! `cargo build --release --example rbf_global`, runs it, then runs scipy on the same
//! problem and compares the evaluated values and the wall times. By hand:
//!
//! ```text
//! cargo run --release --example rbf_global -- PROBLEM OUTPUT [--repeat N]
//! ```
//!
//! PROBLEM is little-endian binary: the u64 counts n (centres) and m (evaluation points),
//! the f64 Gaussian shape s in metres (φ(r) = exp(−(r/s)²), scipy's `gaussian` with
//! epsilon = 1/s), then f64 rows of three: the n centres, the n values at them and the m
//! evaluation points. The interpolant has the affine part (scipy's `degree=1`).
//!
//! The fit (factorise and solve) and the evaluation at the m points run N times (default
//! 5); OUTPUT gets the last run's m × 3 values as little-endian f64, row by row. One JSON
//! line on standard output gives the median wall times of fit + evaluate, fit and
//! evaluate (each a median over the runs, seconds), the thread count and the ridge that
//! the Cholesky needed (0 for an exact interpolant).

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail, ensure};
use canter::rbf::{Kernel, RbfSystem};
use glam::DVec3;

/// The problem as read from the file.
struct Problem {
    shape: f64,
    centres: Vec<DVec3>,
    values: Vec<DVec3>,
    points: Vec<DVec3>,
}

/// Command line: input, output, repeats.
struct Args {
    problem: PathBuf,
    output: PathBuf,
    repeat: usize,
}

fn main() -> Result<()> {
    let args = parse_args(std::env::args().skip(1))?;
    let problem = read_problem(&args.problem)?;
    let kernel = Kernel::Gaussian(problem.shape);

    let (mut fit, mut evaluate, mut total) = (Vec::new(), Vec::new(), Vec::new());
    let mut ridge = 0.0;
    let mut out = Vec::new();
    for _ in 0..args.repeat {
        let t0 = Instant::now();
        let system =
            RbfSystem::new(&problem.centres, kernel, true).context("factorising the RBF system")?;
        let rbf = system
            .solve(&problem.values)
            .context("solving the RBF system")?;
        let t1 = Instant::now();
        out = rbf.evaluate(&problem.points);
        let t2 = Instant::now();
        ridge = system.ridge();
        fit.push((t1 - t0).as_secs_f64());
        evaluate.push((t2 - t1).as_secs_f64());
        total.push((t2 - t0).as_secs_f64());
    }
    write_values(&args.output, &out)?;

    let report = serde_json::json!({
        "centres": problem.centres.len(),
        "points": problem.points.len(),
        "shape_m": problem.shape,
        "repeat": args.repeat,
        "threads": rayon::current_num_threads(),
        "ridge": ridge,
        "median_total_s": median(&mut total),
        "median_fit_s": median(&mut fit),
        "median_evaluate_s": median(&mut evaluate),
    });
    println!("{report}");
    Ok(())
}

fn parse_args(mut it: impl Iterator<Item = String>) -> Result<Args> {
    const USAGE: &str = "usage: rbf_global PROBLEM OUTPUT [--repeat N]";
    let mut paths = Vec::new();
    let mut repeat = 5;
    while let Some(a) = it.next() {
        if a == "--repeat" {
            let n = it.next().context("--repeat needs a count")?;
            repeat = n
                .parse()
                .with_context(|| format!("--repeat {n:?}: not a count"))?;
            ensure!(repeat > 0, "--repeat must be at least 1");
        } else if a.starts_with("--") {
            bail!("unknown option {a}\n{USAGE}");
        } else {
            paths.push(PathBuf::from(a));
        }
    }
    let [problem, output]: [PathBuf; 2] = paths
        .try_into()
        .map_err(|p: Vec<PathBuf>| anyhow::anyhow!("{} paths given\n{USAGE}", p.len()))?;
    Ok(Args {
        problem,
        output,
        repeat,
    })
}

fn read_problem(path: &Path) -> Result<Problem> {
    let bytes =
        std::fs::read(path).with_context(|| format!("reading the problem {}", path.display()))?;
    let ctx = || format!("problem file {}", path.display());
    ensure!(
        bytes.len() >= 24,
        "{}: shorter than its 24-byte header",
        ctx()
    );
    // Only called below the length checked against the counts.
    let word = |i: usize| -> [u8; 8] {
        let mut w = [0; 8];
        w.copy_from_slice(&bytes[8 * i..8 * i + 8]);
        w
    };
    let n = usize::try_from(u64::from_le_bytes(word(0))).with_context(ctx)?;
    let m = usize::try_from(u64::from_le_bytes(word(1))).with_context(ctx)?;
    let shape = f64::from_le_bytes(word(2));
    ensure!(
        shape.is_finite() && shape > 0.0,
        "{}: shape {shape} is not a positive length",
        ctx()
    );
    let floats = n
        .checked_mul(6)
        .and_then(|a| m.checked_mul(3).and_then(|b| a.checked_add(b)))
        .with_context(|| format!("{}: counts n = {n}, m = {m} too large", ctx()))?;
    ensure!(
        bytes.len() == 24 + 8 * floats,
        "{}: {} bytes, expected {} for n = {n} centres and m = {m} points",
        ctx(),
        bytes.len(),
        24 + 8 * floats
    );
    let rows = |first: usize, count: usize| -> Vec<DVec3> {
        (0..count)
            .map(|r| {
                let w = 3 + first + 3 * r;
                DVec3::new(
                    f64::from_le_bytes(word(w)),
                    f64::from_le_bytes(word(w + 1)),
                    f64::from_le_bytes(word(w + 2)),
                )
            })
            .collect()
    };
    Ok(Problem {
        shape,
        centres: rows(0, n),
        values: rows(3 * n, n),
        points: rows(6 * n, m),
    })
}

fn write_values(path: &Path, values: &[DVec3]) -> Result<()> {
    let bytes: Vec<u8> = values
        .iter()
        .flat_map(|v| v.to_array())
        .flat_map(f64::to_le_bytes)
        .collect();
    std::fs::write(path, bytes).with_context(|| format!("writing the values {}", path.display()))
}

/// The median (mean of the middle two for an even count); `xs` is not empty.
fn median(xs: &mut [f64]) -> f64 {
    xs.sort_by(f64::total_cmp);
    let k = xs.len() / 2;
    if xs.len() % 2 == 1 {
        xs[k]
    } else {
        0.5 * (xs[k - 1] + xs[k])
    }
}
