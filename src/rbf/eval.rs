//! Evaluating Σ c_i φ(|v − p_i|) + L(v) at many points, fast.
//!
//! Points go in blocks of [`LANES`] held in fixed-size arrays, with the centre loop
//! outside and the lane loop inside, so LLVM turns the lane loop into SIMD; φ uses its own
//! branch-free exp (the libm call would not vectorise). On x86-64 the AVX2+FMA build of
//! the same code is chosen at run time. Blocks are spread over threads with rayon.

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

pub(super) fn evaluate(rbf: &Rbf, points: &[DVec3], out: &mut [DVec3]) {
    let inv_s = 1.0 / rbf.kernel.shape();
    let soa = Soa {
        x: rbf.centres.iter().map(|p| p.x * inv_s).collect(),
        y: rbf.centres.iter().map(|p| p.y * inv_s).collect(),
        z: rbf.centres.iter().map(|p| p.z * inv_s).collect(),
        wx: rbf.weights.iter().map(|w| w.x).collect(),
        wy: rbf.weights.iter().map(|w| w.y).collect(),
        wz: rbf.weights.iter().map(|w| w.z).collect(),
    };
    let n = points.len().min(out.len());
    let work = |(pts, o): (&[DVec3], &mut [DVec3])| {
        dispatch(rbf.kernel, &soa, inv_s, pts, o);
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

/// φ as a function of q² = (r/s)².
trait Phi {
    fn phi<const FMA: bool>(q2: f64) -> f64;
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
}
impl Phi for Gaussian {
    #[inline(always)]
    fn phi<const FMA: bool>(q2: f64) -> f64 {
        exp_neg::<FMA>(-q2)
    }
}
impl Phi for Multiquadric {
    #[inline(always)]
    fn phi<const FMA: bool>(q2: f64) -> f64 {
        (1.0 + q2).sqrt()
    }
}
impl Phi for InverseMultiquadric {
    #[inline(always)]
    fn phi<const FMA: bool>(q2: f64) -> f64 {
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

#[inline(always)]
fn fma<const FMA: bool>(a: f64, b: f64, c: f64) -> f64 {
    if FMA { a.mul_add(b, c) } else { a * b + c }
}

/// e^x for x ≤ 0, branch-free, relative error about 2e-16: x = k ln 2 + r with
/// |r| ≤ ln 2 / 2, e^r by its Taylor series to degree 12, 2^k built in the exponent bits.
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
    const C: [f64; 13] = [
        1.0,
        1.0,
        1.0 / 2.0,
        1.0 / 6.0,
        1.0 / 24.0,
        1.0 / 120.0,
        1.0 / 720.0,
        1.0 / 5040.0,
        1.0 / 40320.0,
        1.0 / 362_880.0,
        1.0 / 3_628_800.0,
        1.0 / 39_916_800.0,
        1.0 / 479_001_600.0,
    ];
    let mut p = C[12];
    for &c in C[..12].iter().rev() {
        p = fma::<FMA>(p, r, c);
    }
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
}
