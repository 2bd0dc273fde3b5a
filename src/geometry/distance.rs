//! Distance between two surfaces of different topology (a morphed skin and a target's own
//! skin), both ways: every vertex of one to the nearest point of the other.

use super::{Bvh, TriMesh};
use glam::DVec3;
use rayon::prelude::*;

/// How far two surfaces are apart, metres, over the vertices of both.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SurfaceDistance {
    /// Mean over the vertices of both of the distance to the other surface.
    pub mean: f64,
    /// 99th percentile of the same.
    pub p99: f64,
    /// The largest.
    pub max: f64,
}

/// Distances of `points` to the surface in `bvh`.
fn to_surface(points: &[DVec3], bvh: &Bvh) -> Vec<f64> {
    points
        .par_iter()
        .map(|p| {
            bvh.closest_point(*p, f64::INFINITY)
                .map_or(f64::INFINITY, |c| c.point.distance(*p))
        })
        .collect()
}

/// [`SurfaceDistance`] of `a` (its vertices moved by `map`, e.g. a frame fit) and `b`.
pub fn surface_distance(
    a: &TriMesh,
    b: &TriMesh,
    map: &(dyn Fn(DVec3) -> DVec3 + Sync),
) -> SurfaceDistance {
    surface_distance_of(a, b, map, &|_| true, &|_| true)
}

/// [`surface_distance`] over the vertices of `a` and of `b` that `keep_a` and `keep_b`
/// keep (by index), each to the whole of the other surface.
pub fn surface_distance_of(
    a: &TriMesh,
    b: &TriMesh,
    map: &(dyn Fn(DVec3) -> DVec3 + Sync),
    keep_a: &(dyn Fn(usize) -> bool + Sync),
    keep_b: &(dyn Fn(usize) -> bool + Sync),
) -> SurfaceDistance {
    let moved = TriMesh::new(
        a.positions.par_iter().map(|p| map(*p)).collect(),
        a.triangles.clone(),
    );
    let pick = |m: &TriMesh, keep: &(dyn Fn(usize) -> bool + Sync)| -> Vec<DVec3> {
        m.positions
            .iter()
            .enumerate()
            .filter(|(i, _)| keep(*i))
            .map(|(_, p)| *p)
            .collect()
    };
    let mut d = to_surface(&pick(&moved, keep_a), &Bvh::new(b));
    d.extend(to_surface(&pick(b, keep_b), &Bvh::new(&moved)));
    d.retain(|x| x.is_finite());
    if d.is_empty() {
        return SurfaceDistance::default();
    }
    let mean = d.iter().sum::<f64>() / d.len() as f64;
    d.sort_by(f64::total_cmp);
    let at = |q: f64| d[((d.len() - 1) as f64 * q).round() as usize];
    SurfaceDistance {
        mean,
        p99: at(0.99),
        max: at(1.0),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_sphere_and_a_larger_one_are_their_radii_apart() {
        let s = crate::geometry::shapes::ellipsoid_oriented(
            DVec3::ZERO,
            glam::DMat3::IDENTITY,
            DVec3::splat(1.0),
            48,
            24,
        );
        let d = surface_distance(&s, &s, &|p| p * 1.1);
        assert!((d.mean - 0.1).abs() < 0.01, "{d:?}");
        let same = surface_distance(&s, &s, &|p| p);
        assert!(same.max < 1e-9);
    }
}
