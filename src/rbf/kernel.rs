//! The radial functions φ(r) of §4, each with a shape length s in metres.

use serde::{Deserialize, Serialize};

/// A radial basis function with its shape parameter.
///
/// - `Soliton` e^(−r/s), the paper's choice (§4): positive definite, decays, and its
///   cusp at r = 0 keeps it local without ringing. The default, with s = body length / 6
///   (the paper's s = 50 for a horse of 300 units).
/// - `Gaussian` e^(−(r/s)²): the smoothest and most local; badly conditioned when s is
///   large against the spacing of the centres. Use for smooth, dense feature sets.
/// - `InverseMultiquadric` 1/√(1 + (r/s)²): positive definite with a heavy tail; a
///   middle ground when the centres are sparse.
/// - `Multiquadric` √(1 + (r/s)²): grows with r, so it extrapolates linearly-ish far from
///   the centres; not positive definite (solved by LU), good for sparse, irregular sets.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", content = "shape_m", rename_all = "snake_case")]
pub enum Kernel {
    /// e^(−r/s).
    Soliton(f64),
    /// √(1 + (r/s)²).
    Multiquadric(f64),
    /// 1/√(1 + (r/s)²).
    InverseMultiquadric(f64),
    /// e^(−(r/s)²).
    Gaussian(f64),
}

/// Kernel names accepted by [`Kernel::named`], as the CLI spells them.
pub const KERNEL_NAMES: [&str; 4] = [
    "soliton",
    "multiquadric",
    "inverse-multiquadric",
    "gaussian",
];

impl Kernel {
    /// The kernel called `name` (one of [`KERNEL_NAMES`]) with shape `s` metres.
    pub fn named(name: &str, s: f64) -> Option<Kernel> {
        Some(match name {
            "soliton" => Kernel::Soliton(s),
            "multiquadric" => Kernel::Multiquadric(s),
            "inverse-multiquadric" => Kernel::InverseMultiquadric(s),
            "gaussian" => Kernel::Gaussian(s),
            _ => return None,
        })
    }

    /// The name of [`KERNEL_NAMES`].
    pub fn name(&self) -> &'static str {
        match self {
            Kernel::Soliton(_) => KERNEL_NAMES[0],
            Kernel::Multiquadric(_) => KERNEL_NAMES[1],
            Kernel::InverseMultiquadric(_) => KERNEL_NAMES[2],
            Kernel::Gaussian(_) => KERNEL_NAMES[3],
        }
    }

    /// The shape length s, metres.
    pub fn shape(&self) -> f64 {
        match *self {
            Kernel::Soliton(s)
            | Kernel::Multiquadric(s)
            | Kernel::InverseMultiquadric(s)
            | Kernel::Gaussian(s) => s,
        }
    }

    /// Whether the kernel matrix is positive definite for distinct centres (so Cholesky
    /// applies).
    pub fn positive_definite(&self) -> bool {
        !matches!(self, Kernel::Multiquadric(_))
    }

    /// φ(r).
    pub fn eval(&self, r: f64) -> f64 {
        let q = r / self.shape();
        match self {
            Kernel::Soliton(_) => (-q).exp(),
            Kernel::Multiquadric(_) => (1.0 + q * q).sqrt(),
            Kernel::InverseMultiquadric(_) => 1.0 / (1.0 + q * q).sqrt(),
            Kernel::Gaussian(_) => (-q * q).exp(),
        }
    }
}
