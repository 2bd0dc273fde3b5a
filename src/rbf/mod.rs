//! Radial basis function interpolation of 3D displacements (§4, equations 1 and 2):
//! f(v) = L(v) + Σ c_i φ(|v − p_i|), with L affine and the side conditions Σ c_i = 0 and
//! Σ c_i ⊗ p_i = 0 that make the interpolant unique.
//!
//! The system is factorised once per set of centres ([`RbfSystem`]) and solved for any
//! number of value sets ([`RbfSystem::solve`]): the skin morph, the leave-one-out report
//! and animation all reuse one factorisation per zone. Solves are f64 (faer): Cholesky of
//! the kernel block plus the 4 × 4 Schur complement of the affine block for the positive
//! definite kernels, LU of the whole system for the multiquadric.

mod eval;
mod kernel;

pub use eval::Precision;
pub use kernel::{KERNEL_NAMES, Kernel};

use faer::linalg::solvers::Solve;
use faer::{Mat, MatRef, Side};
use glam::DVec3;
use rayon::prelude::*;

/// Why an interpolant cannot be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum RbfError {
    /// Fewer centres than the interpolant needs (four for the affine part, one without).
    #[error("{got} centres; the interpolant needs at least {need}")]
    TooFewCentres {
        /// Centres given.
        got: usize,
        /// Centres needed.
        need: usize,
    },
    /// Two centres at one place: the system is singular.
    #[error("centres {a} and {b} coincide ({distance:.3e} m apart): remove one")]
    Duplicate {
        /// Index of the first.
        a: usize,
        /// Index of the second.
        b: usize,
        /// Their distance.
        distance: f64,
    },
    /// The centres lie on a plane or a line, so the affine part is not determined.
    #[error(
        "the centres are coplanar or collinear: the affine part is not determined (use no affine part, or add centres off the plane)"
    )]
    Coplanar,
    /// The kernel matrix is numerically singular even after regularisation.
    #[error(
        "the kernel matrix is singular or badly conditioned (shape {shape} m too wide for centres this close?)"
    )]
    Singular {
        /// The kernel's shape parameter, metres.
        shape: f64,
    },
    /// A value or a centre is NaN or infinite.
    #[error("centre or value {index} is not finite")]
    NotFinite {
        /// Its index.
        index: usize,
    },
    /// A smoothing weight is negative or not finite.
    #[error("the smoothing of centre {index} is negative or not finite")]
    BadSmoothing {
        /// Its index.
        index: usize,
    },
    /// The number of values does not match the number of centres.
    #[error("{values} values for {centres} centres")]
    Mismatch {
        /// Values given.
        values: usize,
        /// Centres of the system.
        centres: usize,
    },
}

/// How the system is factorised.
#[derive(Debug)]
enum Factor {
    /// K = L Lᵀ; with an affine part, P, K⁻¹ P and the Schur complement Pᵀ K⁻¹ P
    /// factorised.
    Cholesky {
        llt: faer::linalg::solvers::Llt<f64>,
        affine: Option<AffineBlock>,
    },
    /// LU with partial pivoting of the whole (n + 4) system, or of K alone.
    Lu(faer::linalg::solvers::PartialPivLu<f64>),
}

/// The affine block of a Cholesky-factorised system.
#[derive(Debug)]
struct AffineBlock {
    p: Mat<f64>,
    kp: Mat<f64>,
    schur: faer::linalg::solvers::Llt<f64>,
}

/// A factorised interpolation system on fixed centres: solve it for values with
/// [`RbfSystem::solve`].
#[derive(Debug)]
pub struct RbfSystem {
    centres: Vec<DVec3>,
    kernel: Kernel,
    affine: bool,
    frame: PolyFrame,
    /// Diagonal added to K when it was not numerically positive definite (0 when exact).
    ridge: f64,
    /// Per centre, everything added to K's diagonal: its smoothing and the ridge.
    diagonal: Vec<f64>,
    factor: Factor,
}

/// Shift and scale that keep the affine block well conditioned: the polynomial is in
/// x̂ = (x − centre) / extent, as scipy's `RBFInterpolator` does.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PolyFrame {
    /// Centre of the centres' bounding box.
    pub shift: DVec3,
    /// Half the largest extent of the box (1 when degenerate).
    pub scale: f64,
}

impl PolyFrame {
    fn of(points: &[DVec3]) -> PolyFrame {
        let (lo, hi) = points.iter().fold(
            (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY)),
            |(lo, hi), p| (lo.min(*p), hi.max(*p)),
        );
        let half = ((hi - lo) * 0.5).max_element();
        PolyFrame {
            shift: (lo + hi) * 0.5,
            scale: if half > 0.0 && half.is_finite() {
                half
            } else {
                1.0
            },
        }
    }

    fn map(&self, p: DVec3) -> DVec3 {
        (p - self.shift) / self.scale
    }
}

/// A fitted interpolant: kernel weights per centre and the affine part.
#[derive(Clone, Debug)]
pub struct Rbf {
    centres: Vec<DVec3>,
    kernel: Kernel,
    /// c_i, one 3-vector per centre.
    weights: Vec<DVec3>,
    /// The affine part in the [`PolyFrame`]: constant, then the x̂, ŷ, ẑ columns.
    affine: [DVec3; 4],
    frame: PolyFrame,
}

impl RbfSystem {
    /// Factorises the system on `centres` for `kernel`, with the affine part L when
    /// `affine` (§4 equation 2's side conditions).
    pub fn new(centres: &[DVec3], kernel: Kernel, affine: bool) -> Result<RbfSystem, RbfError> {
        RbfSystem::smoothing(centres, kernel, affine, &[])
    }

    /// [`RbfSystem::new`] for a smoothing interpolant: `smoothing[i]` (a fraction of the
    /// kernel's value at 0; missing entries 0) is added to centre i's diagonal, so the
    /// interpolant passes near centre i instead of through it, by less the more its
    /// neighbours agree with it (Tikhonov's regularisation, the smoothing spline of Wahba,
    /// "Spline models for observational data", 1990, §1.3). Centres close together whose
    /// values differ much no longer force a steep, overshooting interpolant between them.
    pub fn smoothing(
        centres: &[DVec3],
        kernel: Kernel,
        affine: bool,
        smoothing: &[f64],
    ) -> Result<RbfSystem, RbfError> {
        let n = centres.len();
        if let Some(index) = smoothing.iter().position(|l| !l.is_finite() || *l < 0.0) {
            return Err(RbfError::BadSmoothing { index });
        }
        let need = if affine { 4 } else { 1 };
        if n < need {
            return Err(RbfError::TooFewCentres { got: n, need });
        }
        if let Some(index) = centres.iter().position(|p| !p.is_finite()) {
            return Err(RbfError::NotFinite { index });
        }
        check_duplicates(centres)?;
        let frame = PolyFrame::of(centres);
        let mut k = kernel_matrix(centres, kernel);
        let unit = kernel.eval(0.0).abs();
        for (i, l) in smoothing.iter().enumerate().take(n) {
            k[(i, i)] += l * unit;
        }
        let p = Mat::<f64>::from_fn(n, 4, |i, j| poly(frame.map(centres[i]), j));
        if affine {
            check_rank(&p)?;
        }
        let (factor, ridge) = if kernel.positive_definite() {
            let (llt, ridge) = cholesky_with_ridge(&k, kernel)?;
            let affine = if affine {
                let kp = llt.solve(&p);
                let schur = (p.transpose() * &kp)
                    .llt(Side::Lower)
                    .map_err(|_| RbfError::Coplanar)?;
                Some(AffineBlock { p, kp, schur })
            } else {
                None
            };
            (Factor::Cholesky { llt, affine }, ridge)
        } else {
            let m = if affine { n + 4 } else { n };
            let full = Mat::<f64>::from_fn(m, m, |i, j| match (i < n, j < n) {
                (true, true) => k[(i, j)],
                (true, false) => p[(i, j - n)],
                (false, true) => p[(j, i - n)],
                (false, false) => 0.0,
            });
            let lu = full.partial_piv_lu();
            (Factor::Lu(lu), 0.0)
        };
        clear_upper();
        let diagonal = (0..n)
            .map(|i| smoothing.get(i).copied().unwrap_or(0.0) * unit + ridge)
            .collect();
        Ok(RbfSystem {
            centres: centres.to_vec(),
            kernel,
            affine,
            frame,
            ridge,
            diagonal,
            factor,
        })
    }

    /// The centres, in the order given.
    pub fn centres(&self) -> &[DVec3] {
        &self.centres
    }

    /// The kernel.
    pub fn kernel(&self) -> Kernel {
        self.kernel
    }

    /// The diagonal regularisation that was needed (0 for an exact interpolant).
    pub fn ridge(&self) -> f64 {
        self.ridge
    }

    /// The interpolant through `values` ([`RbfSystem::solve`]) at its own centres,
    /// without a kernel evaluated: (K + D)c + Pa = u gives Kc + Pa = u − Dc, with D the
    /// diagonal the smoothing and the ridge added. For an exact system these are `values`
    /// (up to the ridge's share, when one was needed).
    pub fn at_centres(&self, values: &[DVec3]) -> Result<Vec<DVec3>, RbfError> {
        let rbf = self.solve(values)?;
        Ok(values
            .iter()
            .zip(&rbf.weights)
            .zip(&self.diagonal)
            .map(|((v, w), d)| *v - *w * *d)
            .collect())
    }

    /// Solves for the interpolant that takes `values[i]` at centre `i` (O(n²): the
    /// factorisation is reused).
    pub fn solve(&self, values: &[DVec3]) -> Result<Rbf, RbfError> {
        let n = self.centres.len();
        if values.len() != n {
            return Err(RbfError::Mismatch {
                values: values.len(),
                centres: n,
            });
        }
        if let Some(index) = values.iter().position(|p| !p.is_finite()) {
            return Err(RbfError::NotFinite { index });
        }
        let u = Mat::<f64>::from_fn(n, 3, |i, j| values[i][j]);
        let (c, a) = self.coefficients(u.as_ref());
        let weights: Vec<DVec3> = (0..n)
            .map(|i| DVec3::new(c[(i, 0)], c[(i, 1)], c[(i, 2)]))
            .collect();
        let mut affine = [DVec3::ZERO; 4];
        if let Some(a) = a {
            for (k, col) in affine.iter_mut().enumerate() {
                *col = DVec3::new(a[(k, 0)], a[(k, 1)], a[(k, 2)]);
            }
        }
        clear_upper();
        if weights.iter().chain(&affine).any(|w| !w.is_finite()) {
            return Err(RbfError::Singular {
                shape: self.kernel.shape(),
            });
        }
        Ok(Rbf {
            centres: self.centres.clone(),
            kernel: self.kernel,
            weights,
            affine,
            frame: self.frame,
        })
    }
}

impl RbfSystem {
    /// Kernel weights c (n × k) and affine part a (4 × k, in the [`PolyFrame`]) of the
    /// interpolants through each column of `u` (n × k).
    fn coefficients(&self, u: MatRef<'_, f64>) -> (Mat<f64>, Option<Mat<f64>>) {
        let (n, k) = (u.nrows(), u.ncols());
        match &self.factor {
            Factor::Cholesky { llt, affine } => {
                let y = llt.solve(u);
                match affine {
                    Some(b) => {
                        // a = S⁻¹ Pᵀ K⁻¹ u, c = K⁻¹ u − K⁻¹ P a.
                        let a = b.schur.solve(b.p.transpose() * &y);
                        let c = &y - &b.kp * &a;
                        (c, Some(a))
                    }
                    None => (y, None),
                }
            }
            Factor::Lu(lu) => {
                let m = if self.affine { n + 4 } else { n };
                let rhs = Mat::<f64>::from_fn(m, k, |i, j| if i < n { u[(i, j)] } else { 0.0 });
                let x = lu.solve(&rhs);
                let c = Mat::<f64>::from_fn(n, k, |i, j| x[(i, j)]);
                let a = self
                    .affine
                    .then(|| Mat::<f64>::from_fn(4, k, |i, j| x[(n + i, j)]));
                (c, a)
            }
        }
    }

    /// The interpolation as a linear map (§5.2: weights computed once, each frame a small
    /// product). With `combine` an n × k matrix G, the interpolant that takes the values
    /// G·D at the centres (D any k × 3 matrix) evaluates at `points` to M·D; this returns
    /// the m × k matrix M. G = I gives each point's weight row over the centres; a G that
    /// sums rigidly moving centres gives rows over their segments instead.
    pub fn linear_map(
        &self,
        points: &[DVec3],
        combine: MatRef<'_, f64>,
    ) -> Result<Mat<f64>, RbfError> {
        let n = self.centres.len();
        if combine.nrows() != n {
            return Err(RbfError::Mismatch {
                values: combine.nrows(),
                centres: n,
            });
        }
        let k = combine.ncols();
        let (c, a) = self.coefficients(combine);
        clear_upper();
        const BLOCK: usize = 512;
        let blocks: Vec<Mat<f64>> = points
            .par_chunks(BLOCK)
            .map(|pts| {
                let phi = Mat::<f64>::from_fn(pts.len(), n, |i, j| {
                    self.kernel.eval(pts[i].distance(self.centres[j]))
                });
                let mut m = Mat::<f64>::zeros(pts.len(), k);
                faer::linalg::matmul::matmul(
                    m.as_mut(),
                    faer::Accum::Replace,
                    phi.as_ref(),
                    c.as_ref(),
                    1.0,
                    faer::Par::Seq,
                );
                if let Some(a) = &a {
                    let poly_rows =
                        Mat::<f64>::from_fn(pts.len(), 4, |i, j| poly(self.frame.map(pts[i]), j));
                    faer::linalg::matmul::matmul(
                        m.as_mut(),
                        faer::Accum::Add,
                        poly_rows.as_ref(),
                        a.as_ref(),
                        1.0,
                        faer::Par::Seq,
                    );
                }
                clear_upper();
                m
            })
            .collect();
        let mut out = Mat::<f64>::zeros(points.len(), k);
        for (b, m) in blocks.iter().enumerate() {
            for j in 0..k {
                for i in 0..m.nrows() {
                    out[(b * BLOCK + i, j)] = m[(i, j)];
                }
            }
        }
        if (0..k).any(|j| (0..out.nrows()).any(|i| !out[(i, j)].is_finite())) {
            return Err(RbfError::Singular {
                shape: self.kernel.shape(),
            });
        }
        Ok(out)
    }
}

impl Rbf {
    /// Fits the interpolant through `values` at `centres` (factorise and solve once).
    pub fn fit(
        centres: &[DVec3],
        values: &[DVec3],
        kernel: Kernel,
        affine: bool,
    ) -> Result<Rbf, RbfError> {
        RbfSystem::new(centres, kernel, affine)?.solve(values)
    }

    /// The value at `p`.
    pub fn at(&self, p: DVec3) -> DVec3 {
        let mut out = [DVec3::ZERO];
        self.evaluate_into(&[p], &mut out);
        out[0]
    }

    /// The values at `points`, in parallel over blocks of points.
    pub fn evaluate(&self, points: &[DVec3]) -> Vec<DVec3> {
        let mut out = vec![DVec3::ZERO; points.len()];
        self.evaluate_into(points, &mut out);
        out
    }

    /// [`Rbf::evaluate`] into `out` (same length as `points`).
    pub fn evaluate_into(&self, points: &[DVec3], out: &mut [DVec3]) {
        eval::evaluate(self, points, out, Precision::Double);
    }

    /// The values at `points` with the kernel values in the given precision: single is
    /// about twice as fast and within 3e-7·Σ|c_i| (see [`Precision`]).
    pub fn evaluate_with(&self, points: &[DVec3], precision: Precision) -> Vec<DVec3> {
        let mut out = vec![DVec3::ZERO; points.len()];
        eval::evaluate(self, points, &mut out, precision);
        out
    }

    /// How far [`Precision::Single`] may put a value from the exact one: 3e-7·Σ|c_i| for
    /// the kernels with φ ≤ 1 (soliton, Gaussian, inverse multiquadric); `None` for the
    /// multiquadric, whose φ grows with distance (and whose weights cancel).
    pub fn single_precision_error(&self) -> Option<f64> {
        match self.kernel {
            Kernel::Multiquadric(_) => None,
            _ => Some(
                3e-7 * self
                    .weights
                    .iter()
                    .map(|w| w.abs().max_element())
                    .sum::<f64>(),
            ),
        }
    }

    /// The kernel weights c_i, one per centre.
    pub fn weights(&self) -> &[DVec3] {
        &self.weights
    }

    /// The affine part L as a function: L(p).
    pub fn affine_at(&self, p: DVec3) -> DVec3 {
        let q = self.frame.map(p);
        self.affine[0] + self.affine[1] * q.x + self.affine[2] * q.y + self.affine[3] * q.z
    }
}

/// Clears the upper halves of the vector registers after faer's AVX-512 kernels: without
/// it the SSE code that runs next (libm's exp, most of the crate) pays a state-transition
/// penalty on every instruction, measured as a 16-fold slowdown of building K.
pub(crate) fn clear_upper() {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx") {
            // SAFETY: the CPU has just been checked for AVX.
            unsafe { zero_upper() }
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
fn zero_upper() {
    std::arch::x86_64::_mm256_zeroupper();
}

fn poly(q: DVec3, j: usize) -> f64 {
    match j {
        0 => 1.0,
        1 => q.x,
        2 => q.y,
        _ => q.z,
    }
}

fn kernel_matrix(centres: &[DVec3], kernel: Kernel) -> Mat<f64> {
    let n = centres.len();
    Mat::<f64>::from_fn(n, n, |i, j| kernel.eval(centres[i].distance(centres[j])))
}

/// The largest condition number of K accepted (estimated from its Cholesky factor).
const MAX_CONDITION: f64 = 1e12;

/// Cholesky of K; when rounding makes a positive definite K fail (near-duplicate centres,
/// a very wide kernel), retries with a small ridge λ I, λ growing from 1e-12 of the
/// diagonal by factors of 100 up to 1e-6: the interpolant then misses its values by about
/// λ |c|, documented in docs/skin-morph.md.
fn cholesky_with_ridge(
    k: &Mat<f64>,
    kernel: Kernel,
) -> Result<(faer::linalg::solvers::Llt<f64>, f64), RbfError> {
    if let Ok(l) = k.llt(Side::Lower) {
        // (max Lᵢᵢ / min Lᵢᵢ)² bounds cond(K) from below: far past 1e12 the solve has lost
        // every digit of the interpolant, so say so instead of returning noise.
        let d = l.L().diagonal().column_vector();
        let (mn, mx) = (0..d.nrows()).fold((f64::INFINITY, 0.0f64), |(a, b), i| {
            (a.min(d[i]), b.max(d[i]))
        });
        if (mx / mn).powi(2) > MAX_CONDITION {
            return Err(RbfError::Singular {
                shape: kernel.shape(),
            });
        }
        return Ok((l, 0.0));
    }
    let diag = kernel.eval(0.0).abs().max(1e-300);
    let mut lambda = 1e-12 * diag;
    while lambda <= 1e-6 * diag {
        let mut r = k.clone();
        for i in 0..r.nrows() {
            r[(i, i)] += lambda;
        }
        if let Ok(l) = r.llt(Side::Lower) {
            return Ok((l, lambda));
        }
        lambda *= 100.0;
    }
    Err(RbfError::Singular {
        shape: kernel.shape(),
    })
}

/// Duplicate centres (closer than 1e-9 of the extent) make every kernel matrix singular.
fn check_duplicates(centres: &[DVec3]) -> Result<(), RbfError> {
    let frame = PolyFrame::of(centres);
    let tol = 1e-9 * frame.scale;
    let mut order: Vec<usize> = (0..centres.len()).collect();
    order.sort_by(|&a, &b| centres[a].x.total_cmp(&centres[b].x));
    for (k, &a) in order.iter().enumerate() {
        for &b in &order[k + 1..] {
            if centres[b].x - centres[a].x > tol {
                break;
            }
            let d = centres[a].distance(centres[b]);
            if d <= tol {
                return Err(RbfError::Duplicate {
                    a: a.min(b),
                    b: a.max(b),
                    distance: d,
                });
            }
        }
    }
    Ok(())
}

/// The polynomial block must have full column rank (centres not on a plane).
fn check_rank(p: &Mat<f64>) -> Result<(), RbfError> {
    let s = p.singular_values().map_err(|_| RbfError::Coplanar)?;
    let (mx, mn) = (s[0], s[s.len() - 1]);
    if mn.is_nan() || mn <= mx * 1e-10 {
        return Err(RbfError::Coplanar);
    }
    Ok(())
}

#[cfg(test)]
mod tests;
