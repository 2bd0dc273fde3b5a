//! Parametric closed meshes generated from the anatomical spec: ellipsoids, and tubes swept
//! along a polyline with elliptical sections (long bones, ribs, skull, muscles' octagons).

use super::mesh::TriMesh;
use glam::{DMat3, DVec3};
use std::f64::consts::TAU;

/// A UV ellipsoid with its poles on the local z axis, `around` vertices per ring and
/// `rings` bands from pole to pole (at least 3 and 2). Closed, outward wound.
pub fn ellipsoid(center: DVec3, radii: DVec3, around: usize, rings: usize) -> TriMesh {
    ellipsoid_oriented(center, DMat3::IDENTITY, radii, around, rings)
}

/// An ellipsoid whose local axes are the columns of `axes` (a rotation).
pub fn ellipsoid_oriented(
    center: DVec3,
    axes: DMat3,
    radii: DVec3,
    around: usize,
    rings: usize,
) -> TriMesh {
    let around = around.max(3);
    let rings = rings.max(2);
    let mut positions = Vec::with_capacity(around * (rings - 1) + 2);
    let local = |p: DVec3| center + axes * (p * radii);
    positions.push(local(DVec3::Z));
    for r in 1..rings {
        let phi = std::f64::consts::PI * r as f64 / rings as f64;
        for a in 0..around {
            let th = TAU * a as f64 / around as f64;
            positions.push(local(DVec3::new(
                phi.sin() * th.cos(),
                phi.sin() * th.sin(),
                phi.cos(),
            )));
        }
    }
    positions.push(local(-DVec3::Z));
    let bottom = positions.len() as u32 - 1;
    let ring = |r: usize, a: usize| (1 + (r - 1) * around + a % around) as u32;
    let mut triangles = Vec::new();
    for a in 0..around {
        triangles.push([0, ring(1, a), ring(1, a + 1)]);
    }
    for r in 1..rings - 1 {
        for a in 0..around {
            let (p, q, s, t) = (
                ring(r, a),
                ring(r, a + 1),
                ring(r + 1, a),
                ring(r + 1, a + 1),
            );
            triangles.push([p, s, t]);
            triangles.push([p, t, q]);
        }
    }
    for a in 0..around {
        triangles.push([bottom, ring(rings - 1, a + 1), ring(rings - 1, a)]);
    }
    let mut m = TriMesh::new(positions, triangles);
    if axes.determinant() < 0.0 {
        for t in &mut m.triangles {
            t.swap(1, 2);
        }
    }
    m
}

/// One cross-section of a swept tube: centre, and half-extents along the section's `u`
/// (the side direction) and `v` axes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Section {
    /// Centre of the section.
    pub center: DVec3,
    /// Half-extent along the side axis `u`.
    pub ru: f64,
    /// Half-extent along `v = tangent × u`.
    pub rv: f64,
}

/// The orthonormal frames (tangent, u, v) of a polyline of section centres, with `u` kept as
/// close as possible to `side` (perpendicular to the tangent), so that a flat bone or muscle
/// keeps its flat face where the spec puts it.
pub fn section_frames(centers: &[DVec3], side: DVec3) -> Vec<(DVec3, DVec3, DVec3)> {
    let n = centers.len();
    let mut frames = Vec::with_capacity(n);
    let mut prev_u = side.normalize_or_zero();
    for i in 0..n {
        let a = centers[i.saturating_sub(1)];
        let b = centers[(i + 1).min(n - 1)];
        let mut t = (b - a).normalize_or_zero();
        if t == DVec3::ZERO {
            t = DVec3::Z;
        }
        let mut u = side - t * side.dot(t);
        if u.length_squared() < 1e-8 {
            u = prev_u - t * prev_u.dot(t);
        }
        if u.length_squared() < 1e-8 {
            u = t.any_orthonormal_vector();
        }
        let u = u.normalize();
        prev_u = u;
        frames.push((t, u, t.cross(u)));
    }
    frames
}

/// A closed tube through `sections`, `around` vertices per section (8 gives the paper's
/// octagonal muscle slices), with flat caps fanned from each end's centre.
pub fn sweep(sections: &[Section], side: DVec3, around: usize) -> TriMesh {
    let centers: Vec<DVec3> = sections.iter().map(|s| s.center).collect();
    let frames = section_frames(&centers, side);
    sweep_with_frames(sections, &frames, around)
}

/// As [`sweep`], with the frames given (tangent, u, v) for each section.
pub fn sweep_with_frames(
    sections: &[Section],
    frames: &[(DVec3, DVec3, DVec3)],
    around: usize,
) -> TriMesh {
    let around = around.max(3);
    let n = sections.len();
    if n < 2 || frames.len() != n {
        return TriMesh::default();
    }
    let mut positions = Vec::with_capacity(n * around + 2);
    for (s, (_, u, v)) in sections.iter().zip(frames) {
        for a in 0..around {
            let th = TAU * a as f64 / around as f64;
            positions.push(s.center + *u * (s.ru * th.cos()) + *v * (s.rv * th.sin()));
        }
    }
    let start = positions.len() as u32;
    positions.push(sections[0].center);
    positions.push(sections[n - 1].center);
    let idx = |i: usize, a: usize| (i * around + a % around) as u32;
    let mut triangles = Vec::with_capacity(2 * n * around);
    // With u × v = t, angle increasing turns counter-clockwise about the tangent, so these
    // windings face outward.
    for i in 0..n - 1 {
        for a in 0..around {
            let (p, q, r, s) = (idx(i, a), idx(i, a + 1), idx(i + 1, a), idx(i + 1, a + 1));
            triangles.push([p, q, s]);
            triangles.push([p, s, r]);
        }
    }
    for a in 0..around {
        triangles.push([start, idx(0, a + 1), idx(0, a)]);
        triangles.push([start + 1, idx(n - 1, a), idx(n - 1, a + 1)]);
    }
    TriMesh::new(positions, triangles)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sweep_is_closed_outward_and_near_the_cylinder_volume() {
        let secs: Vec<Section> = (0..=10)
            .map(|i| Section {
                center: DVec3::new(0.0, 0.0, i as f64 * 0.1),
                ru: 0.2,
                rv: 0.1,
            })
            .collect();
        let m = sweep(&secs, DVec3::X, 32);
        let t = m.topology();
        assert!(t.watertight && t.manifold, "{t:?}");
        let exact = std::f64::consts::PI * 0.2 * 0.1 * 1.0;
        assert!(m.volume() > 0.0);
        assert!(
            (m.volume() - exact).abs() / exact < 0.02,
            "{} vs {exact}",
            m.volume()
        );
        // u follows the side hint: the wide axis is along x.
        let (lo, hi) = m.bounds().expect("bounds");
        assert!((hi.x - lo.x - 0.4).abs() < 1e-9 && (hi.y - lo.y) < 0.21);
    }

    #[test]
    fn curved_sweep_stays_closed() {
        let secs: Vec<Section> = (0..20)
            .map(|i| {
                let a = i as f64 * 0.15;
                Section {
                    center: DVec3::new(a.cos(), a.sin(), 0.0),
                    ru: 0.05,
                    rv: 0.02,
                }
            })
            .collect();
        let t = sweep(&secs, DVec3::Z, 8).topology();
        assert!(t.watertight && t.manifold);
    }
}
