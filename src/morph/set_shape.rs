//! Whether a digitized marker set has the shape of a horse at all, before the morph: not
//! flat (collinear or coplanar points: a unit or column mix-up, one coordinate lost), and
//! not a mirror image (a left-handed digitizer frame, or left and right swapped
//! throughout), which a rotation cannot undo and which would otherwise morph with nothing
//! said.

use glam::DVec3;
use nalgebra::{Matrix3, SymmetricEigen, Vector3};

/// What is wrong with a marker set's shape.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum SetShape {
    /// The points spread in fewer than three dimensions: a coordinate lost or repeated.
    #[error(
        "the markers are {}: their spreads along the principal axes are {:.3}, {:.3} and {:.3} m (the canonical's same markers: smallest {:.0} % of largest); a coordinate is lost or repeated: check the columns and the unit",
        if spread[1] < 0.02 * spread[0] { "on a line" } else { "on a plane" },
        spread[0], spread[1], spread[2], canonical_ratio * 100.0
    )]
    Flat {
        /// Standard deviation along each principal axis, largest first, metres.
        spread: [f64; 3],
        /// Smallest over largest spread of these markers on the canonical.
        canonical_ratio: f64,
    },
    /// The best orthogonal fit to the canonical is a reflection.
    #[error(
        "the markers are a mirror image of a horse (r.m.s. of the best reflection {mirrored:.3} m, of the best rotation {rotated:.3} m): the digitizer's frame is left-handed, or left and right are swapped throughout; morph again with --mirror, or with --swap-sides"
    )]
    Mirrored {
        /// R.m.s. of the best reflection, metres.
        mirrored: f64,
        /// R.m.s. of the best rotation, metres.
        rotated: f64,
    },
}

/// The points less their centroid.
fn centred(p: &[DVec3]) -> Vec<Vector3<f64>> {
    let c = p.iter().sum::<DVec3>() / p.len().max(1) as f64;
    p.iter()
        .map(|q| Vector3::new(q.x - c.x, q.y - c.y, q.z - c.z))
        .collect()
}

/// Standard deviations along the principal axes, largest first.
fn spreads(p: &[Vector3<f64>]) -> [f64; 3] {
    let n = p.len().max(1) as f64;
    let cov = p
        .iter()
        .fold(Matrix3::zeros(), |m, v| m + v * v.transpose())
        / n;
    let mut e: Vec<f64> = SymmetricEigen::new(cov)
        .eigenvalues
        .iter()
        .map(|l| l.max(0.0).sqrt())
        .collect();
    e.sort_by(|a, b| b.total_cmp(a));
    [e[0], e[1], e[2]]
}

/// R.m.s. of the best similarity from `a` to `b` (both centred) with the orthogonal part
/// a rotation (`reflect` false) or a reflection (true): Umeyama's SVD solution with the
/// sign of the last singular direction forced.
fn orthogonal_rms(a: &[Vector3<f64>], b: &[Vector3<f64>], reflect: bool) -> f64 {
    let h = a
        .iter()
        .zip(b)
        .fold(Matrix3::zeros(), |m, (x, y)| m + y * x.transpose());
    let svd = h.svd(true, true);
    let (Some(u), Some(vt)) = (svd.u, svd.v_t) else {
        return f64::INFINITY;
    };
    let natural = (u * vt).determinant();
    let want = if reflect { -1.0 } else { 1.0 };
    let mut d = Matrix3::identity();
    if natural * want < 0.0 {
        d[(2, 2)] = -1.0;
    }
    let r = u * d * vt;
    let sa: f64 = a.iter().map(|x| x.norm_squared()).sum();
    let trace: f64 = (0..3).map(|k| svd.singular_values[k] * d[(k, k)]).sum();
    let scale = if sa > 0.0 { trace / sa } else { 0.0 };
    let ss: f64 = a
        .iter()
        .zip(b)
        .map(|(x, y)| (y - r * x * scale).norm_squared())
        .sum();
    (ss / a.len().max(1) as f64).sqrt()
}

/// Smallest spread over largest below which a set is flat when the canonical's same
/// markers are not: a quarter of the canonical's ratio, and at most 0.02 absolute.
const FLAT_FRACTION: f64 = 0.25;
const FLAT_ABSOLUTE: f64 = 0.02;

/// A reflection that fits this much better than any rotation is a mirror image (a real
/// horse, however it stands, fits a rotation better).
const MIRROR_RATIO: f64 = 0.6;

/// Checks the shape of the taken markers of `target` against the same markers of
/// `canonical` (protocol order, `None` where not taken); `None` when it is a horse's.
pub fn check(canonical: &[DVec3], target: &[Option<DVec3>]) -> Option<SetShape> {
    let (src, dst): (Vec<DVec3>, Vec<DVec3>) = canonical
        .iter()
        .zip(target)
        .filter_map(|(c, t)| Some((*c, (*t)?)))
        .unzip();
    if src.len() < 4 {
        return None;
    }
    let (a, b) = (centred(&src), centred(&dst));
    let sa = spreads(&a);
    let sb = spreads(&b);
    let canonical_ratio = sa[2] / sa[0].max(1e-12);
    let ratio = sb[2] / sb[0].max(1e-300);
    if !ratio.is_finite() || ratio < (FLAT_FRACTION * canonical_ratio).min(FLAT_ABSOLUTE) {
        return Some(SetShape::Flat {
            spread: sb,
            canonical_ratio,
        });
    }
    let rotated = orthogonal_rms(&a, &b, false);
    let mirrored = orthogonal_rms(&a, &b, true);
    (mirrored < MIRROR_RATIO * rotated).then_some(SetShape::Mirrored { mirrored, rotated })
}

/// `target` reflected through its own x = 0 plane: undoes a left-handed frame.
pub fn mirror(target: &[Option<DVec3>]) -> Vec<Option<DVec3>> {
    target
        .iter()
        .map(|p| p.map(|p| DVec3::new(-p.x, p.y, p.z)))
        .collect()
}

/// `target` with every `l_`/`r_` pair exchanged (protocol order in and out).
pub fn swap_sides(target: &[Option<DVec3>]) -> Vec<Option<DVec3>> {
    let ids = crate::protocol::markers();
    (0..target.len())
        .map(|i| {
            let twin = ids
                .get(i)
                .and_then(|m| super::align::twin(&m.id))
                .and_then(|t| super::align::index(&t));
            target[twin.unwrap_or(i)]
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn horse() -> Vec<DVec3> {
        crate::glb::test_canonical()
            .markers
            .iter()
            .map(|m| m.position)
            .collect()
    }

    /// A digitizer frame: turned, moved, in millimetres.
    fn framed(p: &[DVec3]) -> Vec<Option<DVec3>> {
        let q = glam::DQuat::from_euler(glam::EulerRot::YXZ, 0.7, 0.2, -0.1);
        p.iter()
            .map(|x| Some((q * *x + DVec3::new(0.3, -1.0, 2.0)) * 1000.0))
            .collect()
    }

    #[test]
    fn a_horse_in_any_frame_passes_and_flat_and_mirrored_sets_are_named() {
        let c = horse();
        assert_eq!(check(&c, &framed(&c)), None);
        // One side only (the left and the midline) is still a horse.
        let ids = crate::protocol::markers();
        let left: Vec<Option<DVec3>> = framed(&c)
            .into_iter()
            .zip(ids)
            .map(|(p, m)| (!m.id.starts_with("r_")).then_some(p).flatten())
            .collect();
        assert_eq!(check(&c, &left), None);
        let flat: Vec<Option<DVec3>> = c.iter().map(|p| Some(DVec3::new(p.x, p.y, 0.0))).collect();
        assert!(matches!(check(&c, &flat), Some(SetShape::Flat { .. })));
        let line: Vec<Option<DVec3>> = c.iter().map(|p| Some(DVec3::splat(p.z))).collect();
        assert!(matches!(check(&c, &line), Some(SetShape::Flat { .. })));
        let mirrored = mirror(&framed(&c));
        assert!(matches!(
            check(&c, &mirrored),
            Some(SetShape::Mirrored { .. })
        ));
        let swapped = swap_sides(&framed(&c));
        assert!(matches!(
            check(&c, &swapped),
            Some(SetShape::Mirrored { .. })
        ));
        // Each fix undoes its fault.
        assert_eq!(check(&c, &mirror(&mirrored)), None);
        assert_eq!(check(&c, &swap_sides(&swapped)), None);
        // One pair swapped is not a mirror image (the leave-one-out check finds it).
        let mut one = framed(&c);
        let (i, j) = (
            super::super::align::index("l_elbow").unwrap(),
            super::super::align::index("r_elbow").unwrap(),
        );
        one.swap(i, j);
        assert_eq!(check(&c, &one), None);
    }
}
