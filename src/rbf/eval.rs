//! Evaluating Σ c_i φ(|v − p_i|) + L(v) at many points, fast.
//!
//! Points go in blocks of [`LANES`] held in fixed-size arrays, with the centre loop
//! outside and the lane loop inside, so LLVM turns the lane loop into SIMD; φ uses its own
//! branch-free exp (the libm call would not vectorise). On x86-64 the AVX2+FMA build of
//! the same code is chosen at run time. Blocks are spread over threads with rayon.
//!
//! [`Precision::Single`] computes the distances and φ in f32 (eight lanes to a vector
//! instead of four) and the weighted sums in f64: each φ is within about 3e-7 of its
//! value relative to 1, so a value is within 3e-7·Σ|c_i| of the double-precision one.

use super::{Kernel, Rbf};
use glam::DVec3;
use rayon::prelude::*;

/// Points per block: four AVX2 vectors of f64, enough independent chains to hide latency.
const LANES: usize = 16;
/// Points per parallel task.
const TASK: usize = 512;

/// Centres and weights in structure-of-arrays form, distances pre-divided by s.
struct Soa {
    x: Vec<f64>,
    y: Vec<f64>,
    z: Vec<f64>,
    wx: Vec<f64>,
    wy: Vec<f64>,
    wz: Vec<f64>,
}

/// How [`evaluate`] computes the kernel values φ (the sums are always in f64).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Precision {
    /// φ in f64: relative error about 1e-15.
    #[default]
    Double,
    /// Distances and φ in f32, about twice as fast: each φ within about 3e-7 (absolute,
    /// φ ≤ 1 for the decaying kernels), so a value within 3e-7·Σ|c_i| of the exact one.
    Single,
}

pub(super) fn evaluate(rbf: &Rbf, points: &[DVec3], out: &mut [DVec3], precision: Precision) {
    let inv_s = 1.0 / rbf.kernel.shape();
    // Single precision measures from the centres' box centre, so that large coordinates
    // (a digitizer frame in millimetres) keep their small differences.
    let origin = match precision {
        Precision::Double => DVec3::ZERO,
        Precision::Single => rbf.frame.shift,
    };
    let soa = Soa {
        x: rbf
            .centres
            .iter()
            .map(|p| (p.x - origin.x) * inv_s)
            .collect(),
        y: rbf
            .centres
            .iter()
            .map(|p| (p.y - origin.y) * inv_s)
            .collect(),
        z: rbf
            .centres
            .iter()
            .map(|p| (p.z - origin.z) * inv_s)
            .collect(),
        wx: rbf.weights.iter().map(|w| w.x).collect(),
        wy: rbf.weights.iter().map(|w| w.y).collect(),
        wz: rbf.weights.iter().map(|w| w.z).collect(),
    };
    let single = (precision == Precision::Single).then(|| Soa32 {
        x: soa.x.iter().map(|&v| v as f32).collect(),
        y: soa.y.iter().map(|&v| v as f32).collect(),
        z: soa.z.iter().map(|&v| v as f32).collect(),
    });
    let n = points.len().min(out.len());
    let work = |(pts, o): (&[DVec3], &mut [DVec3])| {
        match &single {
            None => dispatch(rbf.kernel, &soa, inv_s, pts, o),
            Some(c) => dispatch32(rbf.kernel, c, &soa, origin, inv_s, pts, o),
        }
        for (p, v) in pts.iter().zip(o.iter_mut()) {
            *v += rbf.affine_at(*p);
        }
    };
    if n <= TASK {
        work((&points[..n], &mut out[..n]));
    } else {
        points[..n]
            .par_chunks(TASK)
            .zip(out[..n].par_chunks_mut(TASK))
            .for_each(work);
    }
}

/// The centres in f32, for [`Precision::Single`] (the weights stay in [`Soa`]).
struct Soa32 {
    x: Vec<f32>,
    y: Vec<f32>,
    z: Vec<f32>,
}

/// φ as a function of q² = (r/s)².
trait Phi {
    fn phi<const FMA: bool>(q2: f64) -> f64;
    fn phi32<const FMA: bool>(q2: f32) -> f32;
}

struct Soliton;
struct Gaussian;
struct Multiquadric;
struct InverseMultiquadric;

impl Phi for Soliton {
    #[inline(always)]
    fn phi<const FMA: bool>(q2: f64) -> f64 {
        exp_neg::<FMA>(-q2.sqrt())
    }
    #[inline(always)]
    fn phi32<const FMA: bool>(q2: f32) -> f32 {
        exp_neg32::<FMA>(-q2.sqrt())
    }
}
impl Phi for Gaussian {
    #[inline(always)]
    fn phi<const FMA: bool>(q2: f64) -> f64 {
        exp_neg::<FMA>(-q2)
    }
    #[inline(always)]
    fn phi32<const FMA: bool>(q2: f32) -> f32 {
        exp_neg32::<FMA>(-q2)
    }
}
impl Phi for Multiquadric {
    #[inline(always)]
    fn phi<const FMA: bool>(q2: f64) -> f64 {
        (1.0 + q2).sqrt()
    }
    #[inline(always)]
    fn phi32<const FMA: bool>(q2: f32) -> f32 {
        (1.0 + q2).sqrt()
    }
}
impl Phi for InverseMultiquadric {
    #[inline(always)]
    fn phi<const FMA: bool>(q2: f64) -> f64 {
        1.0 / (1.0 + q2).sqrt()
    }
    #[inline(always)]
    fn phi32<const FMA: bool>(q2: f32) -> f32 {
        1.0 / (1.0 + q2).sqrt()
    }
}

fn dispatch(kernel: Kernel, c: &Soa, inv_s: f64, pts: &[DVec3], out: &mut [DVec3]) {
    match kernel {
        Kernel::Soliton(_) => run::<Soliton>(c, inv_s, pts, out),
        Kernel::Gaussian(_) => run::<Gaussian>(c, inv_s, pts, out),
        Kernel::Multiquadric(_) => run::<Multiquadric>(c, inv_s, pts, out),
        Kernel::InverseMultiquadric(_) => run::<InverseMultiquadric>(c, inv_s, pts, out),
    }
}

fn run<K: Phi>(c: &Soa, inv_s: f64, pts: &[DVec3], out: &mut [DVec3]) {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
        {
            // SAFETY: the CPU has just been checked for both features.
            unsafe { blocks_avx2::<K>(c, inv_s, pts, out) };
            return;
        }
    }
    blocks::<K, false>(c, inv_s, pts, out);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn blocks_avx2<K: Phi>(c: &Soa, inv_s: f64, pts: &[DVec3], out: &mut [DVec3]) {
    blocks::<K, true>(c, inv_s, pts, out);
}

/// The kernel sums (no affine part) for `pts` into `out`.
#[inline(always)]
fn blocks<K: Phi, const FMA: bool>(c: &Soa, inv_s: f64, pts: &[DVec3], out: &mut [DVec3]) {
    for (pb, ob) in pts.chunks(LANES).zip(out.chunks_mut(LANES)) {
        let mut px = [0.0; LANES];
        let mut py = [0.0; LANES];
        let mut pz = [0.0; LANES];
        for l in 0..LANES {
            // Short last block: repeat its last point; the extra lanes are not written.
            let p = pb[l.min(pb.len() - 1)] * inv_s;
            (px[l], py[l], pz[l]) = (p.x, p.y, p.z);
        }
        let mut ax = [0.0; LANES];
        let mut ay = [0.0; LANES];
        let mut az = [0.0; LANES];
        for j in 0..c.x.len() {
            let (cx, cy, cz) = (c.x[j], c.y[j], c.z[j]);
            let (wx, wy, wz) = (c.wx[j], c.wy[j], c.wz[j]);
            for l in 0..LANES {
                let (dx, dy, dz) = (px[l] - cx, py[l] - cy, pz[l] - cz);
                let q2 = fma::<FMA>(dz, dz, fma::<FMA>(dy, dy, dx * dx));
                let f = K::phi::<FMA>(q2);
                ax[l] = fma::<FMA>(f, wx, ax[l]);
                ay[l] = fma::<FMA>(f, wy, ay[l]);
                az[l] = fma::<FMA>(f, wz, az[l]);
            }
        }
        for (l, o) in ob.iter_mut().enumerate() {
            *o = DVec3::new(ax[l], ay[l], az[l]);
        }
    }
}

#[allow(clippy::too_many_arguments)]
fn dispatch32(
    kernel: Kernel,
    c: &Soa32,
    w: &Soa,
    origin: DVec3,
    inv_s: f64,
    pts: &[DVec3],
    out: &mut [DVec3],
) {
    let b = Block32 {
        c,
        w,
        origin,
        inv_s,
    };
    match kernel {
        Kernel::Soliton(_) => run32::<Soliton>(&b, pts, out),
        Kernel::Gaussian(_) => run32::<Gaussian>(&b, pts, out),
        Kernel::Multiquadric(_) => run32::<Multiquadric>(&b, pts, out),
        Kernel::InverseMultiquadric(_) => run32::<InverseMultiquadric>(&b, pts, out),
    }
}

/// What the single-precision blocks read: centres in f32, weights in f64, and how a
/// point is brought into the centres' scaled frame.
struct Block32<'a> {
    c: &'a Soa32,
    w: &'a Soa,
    origin: DVec3,
    inv_s: f64,
}

fn run32<K: Phi>(b: &Block32, pts: &[DVec3], out: &mut [DVec3]) {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
        {
            // SAFETY: the CPU has just been checked for both features.
            unsafe { blocks32_avx2::<K>(b, pts, out) };
            return;
        }
    }
    blocks32::<K, false>(b, pts, out);
}

/// [`blocks32`] for AVX2: φ by the same portable code (which LLVM vectorises), the f64
/// sums written with intrinsics, since LLVM leaves the widening multiply-adds scalar.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn blocks32_avx2<K: Phi>(b: &Block32, pts: &[DVec3], out: &mut [DVec3]) {
    use std::arch::x86_64::*;
    let (c, w) = (b.c, b.w);
    for (pb, ob) in pts.chunks(LANES).zip(out.chunks_mut(LANES)) {
        let (px, py, pz) = lanes32(b, pb);
        // Accumulators: x, y, z sums of lanes 0-3, 4-7, 8-11, 12-15.
        let mut acc = [_mm256_setzero_pd(); 3 * LANES / 4];
        for j in 0..c.x.len() {
            let f = phi_lanes::<K, true>(&px, &py, &pz, [c.x[j], c.y[j], c.z[j]]);
            let wv = [w.wx[j], w.wy[j], w.wz[j]].map(|v| _mm256_set1_pd(v));
            for q in 0..LANES / 8 {
                // SAFETY: f holds LANES f32, q < LANES / 8.
                let f8 = unsafe { _mm256_loadu_ps(f.as_ptr().add(8 * q)) };
                let halves = [
                    _mm256_cvtps_pd(_mm256_castps256_ps128(f8)),
                    _mm256_cvtps_pd(_mm256_extractf128_ps::<1>(f8)),
                ];
                for (h, fh) in halves.into_iter().enumerate() {
                    for (axis, wa) in wv.iter().enumerate() {
                        let a = &mut acc[axis * LANES / 4 + 2 * q + h];
                        *a = _mm256_fmadd_pd(fh, *wa, *a);
                    }
                }
            }
        }
        let mut sums = [[0.0f64; LANES]; 3];
        for (axis, s) in sums.iter_mut().enumerate() {
            for k in 0..LANES / 4 {
                // SAFETY: s holds LANES f64, k < LANES / 4.
                unsafe { _mm256_storeu_pd(s.as_mut_ptr().add(4 * k), acc[axis * LANES / 4 + k]) };
            }
        }
        for (l, o) in ob.iter_mut().enumerate() {
            *o = DVec3::new(sums[0][l], sums[1][l], sums[2][l]);
        }
    }
}

/// A block's points in the centres' scaled frame, in f32 (a short block repeats its
/// last point; the extra lanes are not written).
#[inline(always)]
fn lanes32(b: &Block32, pb: &[DVec3]) -> ([f32; LANES], [f32; LANES], [f32; LANES]) {
    let mut px = [0.0f32; LANES];
    let mut py = [0.0f32; LANES];
    let mut pz = [0.0f32; LANES];
    for l in 0..LANES {
        let p = (pb[l.min(pb.len() - 1)] - b.origin) * b.inv_s;
        (px[l], py[l], pz[l]) = (p.x as f32, p.y as f32, p.z as f32);
    }
    (px, py, pz)
}

/// φ of one centre at each lane's point.
#[inline(always)]
fn phi_lanes<K: Phi, const FMA: bool>(
    px: &[f32; LANES],
    py: &[f32; LANES],
    pz: &[f32; LANES],
    centre: [f32; 3],
) -> [f32; LANES] {
    let mut f = [0.0f32; LANES];
    for l in 0..LANES {
        let (dx, dy, dz) = (px[l] - centre[0], py[l] - centre[1], pz[l] - centre[2]);
        let q2 = fma32::<FMA>(dz, dz, fma32::<FMA>(dy, dy, dx * dx));
        f[l] = K::phi32::<FMA>(q2);
    }
    f
}

/// [`blocks`] with the distances and φ in f32 and the sums in f64.
fn blocks32<K: Phi, const FMA: bool>(b: &Block32, pts: &[DVec3], out: &mut [DVec3]) {
    let (c, w) = (b.c, b.w);
    for (pb, ob) in pts.chunks(LANES).zip(out.chunks_mut(LANES)) {
        let (px, py, pz) = lanes32(b, pb);
        let mut ax = [0.0; LANES];
        let mut ay = [0.0; LANES];
        let mut az = [0.0; LANES];
        for j in 0..c.x.len() {
            let f = phi_lanes::<K, FMA>(&px, &py, &pz, [c.x[j], c.y[j], c.z[j]]);
            let (wx, wy, wz) = (w.wx[j], w.wy[j], w.wz[j]);
            for l in 0..LANES {
                let f = f64::from(f[l]);
                ax[l] = fma::<FMA>(f, wx, ax[l]);
                ay[l] = fma::<FMA>(f, wy, ay[l]);
                az[l] = fma::<FMA>(f, wz, az[l]);
            }
        }
        for (l, o) in ob.iter_mut().enumerate() {
            *o = DVec3::new(ax[l], ay[l], az[l]);
        }
    }
}

#[inline(always)]
fn fma32<const FMA: bool>(a: f32, b: f32, c: f32) -> f32 {
    if FMA { a.mul_add(b, c) } else { a * b + c }
}

/// e^x for x ≤ 0 in f32, branch-free, within about 2e-7 relative: as [`exp_neg`], with
/// Cephes' split of ln 2 and the Taylor series to degree 7 (its remainder, 5e-9 on
/// |r| ≤ ln 2 / 2, is below f32's rounding). Arguments below −87 give e^−87 (2e-38).
#[inline(always)]
fn exp_neg32<const FMA: bool>(x: f32) -> f32 {
    const MAGIC: f32 = 12_582_912.0; // 1.5 · 2^23
    const LN2_HI: f32 = 0.693_359_4; // 355/512: k · LN2_HI is exact
    const LN2_LO: f32 = -2.121_944_4e-4;
    let x = x.max(-87.0);
    let t = fma32::<FMA>(x, std::f32::consts::LOG2_E, MAGIC);
    let k = t - MAGIC;
    let r = fma32::<FMA>(-k, LN2_LO, fma32::<FMA>(-k, LN2_HI, x));
    const C: [f32; 8] = inverse_factorials32();
    let r2 = r * r;
    let r4 = r2 * r2;
    let pair = |k: usize| fma32::<FMA>(C[k + 1], r, C[k]);
    let b0 = fma32::<FMA>(pair(2), r2, pair(0));
    let b1 = fma32::<FMA>(pair(6), r2, pair(4));
    let p = fma32::<FMA>(b1, r4, b0);
    // t's low mantissa bits hold 2^22 + k; move k + 127 into the exponent field.
    let scale = f32::from_bits(t.to_bits().wrapping_add(127) << 23);
    p * scale
}

/// 1/k! for k < N, the Taylor coefficients of e^r: k! is exact (N ≤ 19), so each is
/// rounded once, as the literal 1.0 / k! would be.
const fn inverse_factorials<const N: usize>() -> [f64; N] {
    let (mut c, mut k, mut fact) = ([1.0; N], 1, 1u64);
    while k < N {
        fact *= k as u64;
        c[k] = 1.0 / fact as f64;
        k += 1;
    }
    c
}

/// [`inverse_factorials`] in f32 (k! exact for N ≤ 14).
const fn inverse_factorials32<const N: usize>() -> [f32; N] {
    let (mut c, mut k, mut fact) = ([1.0; N], 1, 1u64);
    while k < N {
        fact *= k as u64;
        c[k] = 1.0 / fact as f32;
        k += 1;
    }
    c
}

#[inline(always)]
fn fma<const FMA: bool>(a: f64, b: f64, c: f64) -> f64 {
    if FMA { a.mul_add(b, c) } else { a * b + c }
}

/// e^x for x ≤ 0, branch-free, relative error about 2e-16: x = k ln 2 + r with
/// |r| ≤ ln 2 / 2, e^r by its Taylor series to degree 12 (Estrin's scheme), 2^k built in
/// the exponent bits.
/// Arguments below −700 give e^−700 (about 1e-304), not 0: harmless as a kernel value.
#[inline(always)]
fn exp_neg<const FMA: bool>(x: f64) -> f64 {
    const MAGIC: f64 = 6_755_399_441_055_744.0; // 1.5 · 2^52: adding it rounds to an integer
    // ln 2 split in two (fdlibm's): k · LN2_HI is exact for the k that occur.
    const LN2_HI: f64 = f64::from_bits(0x3FE6_2E42_FEE0_0000);
    const LN2_LO: f64 = f64::from_bits(0x3DEA_39EF_3579_3C76);
    let x = x.max(-700.0);
    let t = fma::<FMA>(x, std::f64::consts::LOG2_E, MAGIC);
    let k = t - MAGIC;
    let r = fma::<FMA>(-k, LN2_LO, fma::<FMA>(-k, LN2_HI, x));
    const C: [f64; 13] = inverse_factorials();
    // Estrin's scheme: the same polynomial as Horner's, in four levels of independent
    // multiply-adds instead of a chain of twelve.
    let r2 = r * r;
    let r4 = r2 * r2;
    let r8 = r4 * r4;
    let pair = |k: usize| fma::<FMA>(C[k + 1], r, C[k]);
    let b0 = fma::<FMA>(pair(2), r2, pair(0));
    let b1 = fma::<FMA>(pair(6), r2, pair(4));
    let b2 = fma::<FMA>(pair(10), r2, pair(8));
    let d0 = fma::<FMA>(b1, r4, b0);
    let d1 = fma::<FMA>(C[12], r4, b2);
    let p = fma::<FMA>(d1, r8, d0);
    // t's low mantissa bits hold 2^51 + k; move k + 1023 into the exponent field.
    let scale = f64::from_bits(t.to_bits().wrapping_add(1023) << 52);
    p * scale
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exp_matches_libm() {
        let mut worst = 0.0f64;
        let mut x = 0.0;
        while x > -700.0 {
            let (a, b) = (exp_neg::<false>(x), x.exp());
            worst = worst.max(((a - b) / b).abs());
            x -= 0.0137;
        }
        assert!(worst < 1e-15, "worst relative error {worst:e}");
        assert_eq!(exp_neg::<false>(0.0), 1.0);
        assert!(exp_neg::<false>(-1e6) < 1e-300);
    }

    #[test]
    fn the_taylor_coefficients_are_the_literals() {
        let c: [f64; 13] = inverse_factorials();
        assert_eq!(c[0], 1.0);
        assert_eq!(c[7], 1.0 / 5040.0);
        assert_eq!(c[12], 1.0 / 479_001_600.0);
        let c32: [f32; 8] = inverse_factorials32();
        assert_eq!(c32[7], 1.0f32 / 5040.0);
    }

    #[test]
    fn single_precision_exp_matches_libm() {
        let mut worst = 0.0f64;
        let mut x = 0.0f32;
        while x > -87.0 {
            let (a, b) = (f64::from(exp_neg32::<false>(x)), f64::from(x).exp());
            worst = worst.max(((a - b) / b).abs());
            x -= 0.00137;
        }
        assert!(worst < 3e-7, "worst relative error {worst:e}");
        assert_eq!(exp_neg32::<false>(0.0), 1.0);
        assert!(exp_neg32::<false>(-1e6) < 1e-37);
        assert!(exp_neg32::<false>(-1e6) > 0.0);
    }
}
