//! Least-squares similarity and rigid fits between point sets (Horn 1987, closed form with
//! unit quaternions), used to align a digitizer frame to the world and to carry a joint
//! centre with the markers around it.

use glam::{DMat3, DQuat, DVec3};

/// `p ↦ scale · rotation · p + translation`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Similarity {
    /// Rotation.
    pub rotation: DQuat,
    /// Uniform scale (1 for a rigid fit).
    pub scale: f64,
    /// Translation.
    pub translation: DVec3,
}

impl Similarity {
    /// The identity.
    pub const IDENTITY: Similarity = Similarity {
        rotation: DQuat::IDENTITY,
        scale: 1.0,
        translation: DVec3::ZERO,
    };

    /// Applies the map to a point.
    pub fn apply(&self, p: DVec3) -> DVec3 {
        self.rotation * p * self.scale + self.translation
    }

    /// Applies the rotation and scale to a vector.
    pub fn apply_vector(&self, v: DVec3) -> DVec3 {
        self.rotation * v * self.scale
    }
}

/// Eigenvector of the largest eigenvalue of a symmetric 4×4 matrix (cyclic Jacobi).
fn dominant_eigenvector(mut a: [[f64; 4]; 4]) -> [f64; 4] {
    let mut v = [[0.0; 4]; 4];
    for (i, row) in v.iter_mut().enumerate() {
        row[i] = 1.0;
    }
    for _ in 0..50 {
        let off: f64 = (0..4)
            .flat_map(|i| (0..4).map(move |j| (i, j)))
            .filter(|(i, j)| i != j)
            .map(|(i, j)| a[i][j] * a[i][j])
            .sum();
        if off < 1e-22 {
            break;
        }
        for p in 0..4 {
            for q in p + 1..4 {
                if a[p][q].abs() < 1e-300 {
                    continue;
                }
                let theta = (a[q][q] - a[p][p]) / (2.0 * a[p][q]);
                let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
                let t = if theta == 0.0 { 1.0 } else { t };
                let c = 1.0 / (t * t + 1.0).sqrt();
                let s = t * c;
                for row in a.iter_mut() {
                    let (akp, akq) = (row[p], row[q]);
                    row[p] = c * akp - s * akq;
                    row[q] = s * akp + c * akq;
                }
                let (rp, rq) = (a[p], a[q]);
                for k in 0..4 {
                    a[p][k] = c * rp[k] - s * rq[k];
                    a[q][k] = s * rp[k] + c * rq[k];
                }
                for row in v.iter_mut() {
                    let (vp, vq) = (row[p], row[q]);
                    row[p] = c * vp - s * vq;
                    row[q] = s * vp + c * vq;
                }
            }
        }
    }
    let best = (0..4)
        .max_by(|&i, &j| a[i][i].total_cmp(&a[j][j]))
        .unwrap_or(0);
    [v[0][best], v[1][best], v[2][best], v[3][best]]
}

/// The similarity (or, with `with_scale` false, the rigid motion) that best maps `src` onto
/// `dst` in the least-squares sense. `None` with fewer than two pairs or a degenerate set.
pub fn fit(src: &[DVec3], dst: &[DVec3], with_scale: bool) -> Option<Similarity> {
    let n = src.len().min(dst.len());
    if n < 2 {
        return None;
    }
    let cs = src[..n].iter().sum::<DVec3>() / n as f64;
    let cd = dst[..n].iter().sum::<DVec3>() / n as f64;
    let mut m = DMat3::ZERO;
    let (mut ss, mut sd) = (0.0, 0.0);
    for (a, b) in src[..n].iter().zip(&dst[..n]) {
        let (a, b) = (*a - cs, *b - cd);
        m += DMat3::from_cols(a * b.x, a * b.y, a * b.z);
        ss += a.length_squared();
        sd += b.length_squared();
    }
    if ss < 1e-18 || sd < 1e-18 {
        return None;
    }
    // Horn's N matrix from S = Σ a bᵀ (s[i][j] = Σ a_i b_j).
    let s = |i: usize, j: usize| m.col(j)[i];
    let (sxx, sxy, sxz) = (s(0, 0), s(0, 1), s(0, 2));
    let (syx, syy, syz) = (s(1, 0), s(1, 1), s(1, 2));
    let (szx, szy, szz) = (s(2, 0), s(2, 1), s(2, 2));
    let nmat = [
        [sxx + syy + szz, syz - szy, szx - sxz, sxy - syx],
        [syz - szy, sxx - syy - szz, sxy + syx, szx + sxz],
        [szx - sxz, sxy + syx, -sxx + syy - szz, syz + szy],
        [sxy - syx, szx + sxz, syz + szy, -sxx - syy + szz],
    ];
    let q = dominant_eigenvector(nmat);
    let rotation = DQuat::from_xyzw(q[1], q[2], q[3], q[0]).normalize();
    let scale = if with_scale {
        // Least-squares scale given the rotation.
        let mut num = 0.0;
        for (a, b) in src[..n].iter().zip(&dst[..n]) {
            num += (rotation * (*a - cs)).dot(*b - cd);
        }
        (num / ss).max(1e-9)
    } else {
        1.0
    };
    let translation = cd - rotation * cs * scale;
    Some(Similarity {
        rotation,
        scale,
        translation,
    })
}

/// The affine map `p ↦ m·p + t` that best maps `src` onto `dst`, regularised toward
/// `prior` (weight `lambda`, relative to the spread of `src`) so that few or nearly coplanar
/// points fall back on the similarity instead of an ill-posed fit.
pub fn affine_fit(src: &[DVec3], dst: &[DVec3], prior: &Similarity, lambda: f64) -> (DMat3, DVec3) {
    let n = src.len().min(dst.len());
    let cs = src[..n].iter().sum::<DVec3>() / n.max(1) as f64;
    let cd = dst[..n].iter().sum::<DVec3>() / n.max(1) as f64;
    // Centred least squares: m = (Σ b aᵀ + λ P)(Σ a aᵀ + λ I)⁻¹, P the prior's linear part.
    let mut aa = DMat3::ZERO;
    let mut ba = DMat3::ZERO;
    for (a, b) in src[..n].iter().zip(&dst[..n]) {
        let (a, b) = (*a - cs, *b - cd);
        aa += DMat3::from_cols(a * a.x, a * a.y, a * a.z);
        ba += DMat3::from_cols(b * a.x, b * a.y, b * a.z);
    }
    let w = lambda * (aa.x_axis.x + aa.y_axis.y + aa.z_axis.z).max(1e-18) / 3.0;
    let prior_m = DMat3::from_quat(prior.rotation) * prior.scale;
    let lhs = aa + DMat3::IDENTITY * w;
    if lhs.determinant().abs() < 1e-30 {
        return (prior_m, prior.translation);
    }
    let m = (ba + prior_m * w) * lhs.inverse();
    (m, cd - m * cs)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #[test]
        fn recovers_a_known_similarity(ax in -3.0f64..3.0, ay in -3.0f64..3.0, az in -3.0f64..3.0,
                                       s in 0.1f64..5.0, tx in -2.0f64..2.0) {
            let pts = [DVec3::new(0.1, 0.2, 0.3), DVec3::new(1.0, -0.5, 0.2), DVec3::new(-0.4, 0.9, 1.1),
                       DVec3::new(0.3, 0.3, -0.8), DVec3::new(2.0, 0.1, 0.0)];
            let r = DQuat::from_euler(glam::EulerRot::XYZ, ax, ay, az);
            let truth = Similarity { rotation: r, scale: s, translation: DVec3::new(tx, 1.0, -2.0) };
            let dst: Vec<DVec3> = pts.iter().map(|p| truth.apply(*p)).collect();
            let got = fit(&pts, &dst, true).expect("fit");
            for (p, q) in pts.iter().zip(&dst) {
                prop_assert!((got.apply(*p) - *q).length() < 1e-8 * s.max(1.0));
            }
            prop_assert!((got.scale - s).abs() < 1e-8 * s);
        }
    }

    #[test]
    fn affine_fit_recovers_an_anisotropic_map() {
        let pts = [
            DVec3::new(0.1, 0.2, 0.3),
            DVec3::new(1.0, -0.5, 0.2),
            DVec3::new(-0.4, 0.9, 1.1),
            DVec3::new(0.3, 0.3, -0.8),
            DVec3::new(2.0, 0.1, 0.0),
        ];
        let m = DMat3::from_diagonal(DVec3::new(1.3, 0.9, 1.0));
        let dst: Vec<DVec3> = pts.iter().map(|p| m * *p + DVec3::X).collect();
        let prior = fit(&pts, &dst, true).expect("fit");
        let (a, t) = affine_fit(&pts, &dst, &prior, 1e-9);
        for (p, q) in pts.iter().zip(&dst) {
            assert!((a * *p + t - *q).length() < 1e-6);
        }
    }

    #[test]
    fn degenerate_sets_give_none() {
        assert!(fit(&[DVec3::ZERO], &[DVec3::ONE], true).is_none());
        assert!(fit(&[DVec3::ZERO, DVec3::ZERO], &[DVec3::ONE, DVec3::ONE], true).is_none());
    }
}
