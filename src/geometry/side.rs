//! Which side of a closed surface a point lies on, and how far from it: the closest point
//! on the triangles, the side by the surface's interpolated normal there, confirmed by how
//! many times the surface winds around the point (ray crossings out less those in) where
//! the normal says outside (near a crease or a thin part it can mislead).

use super::{Bvh, TriMesh};
use glam::DVec3;

/// Crossings a winding number counts at most along its ray: a bound on a malformed
/// surface's cost, far above any horse's sheets.
const MAX_CROSSINGS: usize = 1001;

/// A closed triangle surface ready for side queries.
#[derive(Clone, Debug)]
pub struct SurfaceSide {
    bvh: Bvh,
    triangles: Vec<[u32; 3]>,
    positions: Vec<DVec3>,
    normals: Vec<DVec3>,
}

/// A point's place relative to the surface.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Nearest {
    /// Signed distance to the surface: positive outside.
    pub distance: f64,
    /// The triangle holding the closest point.
    pub triangle: usize,
    /// The closest point's barycentric weights for the triangle's corners.
    pub weights: DVec3,
}

impl SurfaceSide {
    /// Prepares `mesh` (closed, outward-wound) for queries.
    pub fn new(mesh: &TriMesh) -> SurfaceSide {
        SurfaceSide {
            bvh: Bvh::new(mesh),
            triangles: mesh.triangles.clone(),
            positions: mesh.positions.clone(),
            normals: mesh.vertex_normals(),
        }
    }

    /// The surface's vertex positions.
    pub fn positions(&self) -> &[DVec3] {
        &self.positions
    }

    /// The surface's triangles.
    pub fn triangles(&self) -> &[[u32; 3]] {
        &self.triangles
    }

    /// The surface's vertex normals (unit, area-weighted).
    pub fn normals(&self) -> &[DVec3] {
        &self.normals
    }

    /// Where `p` lies, searching `reach` metres; `None` when the surface is not that near
    /// (or has no triangles).
    pub fn nearest(&self, p: DVec3, reach: f64) -> Option<Nearest> {
        let (c, near, by_normal) = self.closest(p, reach)?;
        let out = by_normal && self.outside_by_rays(p);
        Some(Nearest {
            distance: if out { c } else { -c },
            ..near
        })
    }

    /// Where `p` lies when it is inside the surface or less than `margin` outside it,
    /// searching `reach` metres; `None` when it is farther out (or nothing is in reach).
    /// Cheaper than [`SurfaceSide::nearest`] for points mostly well outside: those the
    /// normal puts farther out are not looked at again; the rest are judged by ray
    /// crossings alone.
    pub fn within(&self, p: DVec3, reach: f64, margin: f64) -> Option<Nearest> {
        let (c, near, by_normal) = self.closest(p, reach)?;
        if by_normal && c >= margin {
            return None;
        }
        // Near a pointed end the interpolated normal can say inside for a point outside:
        // the crossings decide.
        let out = self.outside_by_rays(p);
        if out && c >= margin {
            return None;
        }
        Some(Nearest {
            distance: if out { c } else { -c },
            ..near
        })
    }

    /// The closest point to `p` within `reach`: its distance, where it is (the distance
    /// left unsigned), and whether the interpolated normal there puts `p` outside.
    fn closest(&self, p: DVec3, reach: f64) -> Option<(f64, Nearest, bool)> {
        let c = self.bvh.closest_point(p, reach)?;
        let t = c.triangle as usize;
        let [a, b, d] = self.triangles[t].map(|i| i as usize);
        let w = barycentric(
            c.point,
            self.positions[a],
            self.positions[b],
            self.positions[d],
        );
        let normal = self.normals[a] * w.x + self.normals[b] * w.y + self.normals[d] * w.z;
        let near = Nearest {
            distance: c.distance,
            triangle: t,
            weights: w,
        };
        Some((c.distance, near, (p - c.point).dot(normal) > 0.0))
    }

    /// Whether `p` can lie outside the surface or less than `margin` inside it: false
    /// only where the rays find it inside with no surface within `margin`, the cheap
    /// answer for the many points of a part well inside (a short search and one ray, where
    /// the closest point within a long reach searches everything around it).
    pub fn may_reach(&self, p: DVec3, margin: f64) -> bool {
        self.bvh.closest_point(p, margin).is_some() || self.outside_by_rays(p)
    }

    /// The closest point on the surface to `p` within `reach`, its distance left unsigned
    /// (no ray is cast: [`SurfaceSide::outside`] tells the side where that matters).
    pub fn closest_unsigned(&self, p: DVec3, reach: f64) -> Option<Nearest> {
        self.closest(p, reach).map(|(_, near, _)| near)
    }

    /// Whether `p` is outside the surface by ray crossings alone: the surface winds
    /// around it no times (where it runs through itself, a point inside both sheets is
    /// inside).
    pub fn outside(&self, p: DVec3) -> bool {
        self.outside_by_rays(p)
    }

    /// Distance along the ray from `p` in direction `dir` (unit) to the first triangle it
    /// meets within `max`: from outside, where it enters the surface's outer envelope.
    pub fn first_hit(&self, p: DVec3, dir: DVec3, max: f64) -> Option<f64> {
        self.bvh.cast_ray(p, dir, 0.0, max).map(|h| h.t)
    }

    /// Whether vertex `v` of the surface is on its outer envelope: not enclosed by another
    /// part of the same surface (where a bend runs one sheet of skin through another, the
    /// sheet inside is hidden).
    pub fn exposed(&self, v: usize) -> bool {
        let (Some(p), Some(n)) = (self.positions.get(v), self.normals.get(v)) else {
            return false;
        };
        self.outside_by_rays(*p + *n * 1e-5)
    }

    /// The point on the surface that `near` names.
    pub fn point(&self, near: &Nearest) -> DVec3 {
        let [a, b, c] = self.triangles[near.triangle].map(|i| self.positions[i as usize]);
        a * near.weights.x + b * near.weights.y + c * near.weights.z
    }

    /// The surface's interpolated normal (unit) at the point `near` names.
    pub fn normal_at(&self, near: &Nearest) -> DVec3 {
        let [a, b, c] = self.triangles[near.triangle].map(|i| self.normals[i as usize]);
        (a * near.weights.x + b * near.weights.y + c * near.weights.z).normalize_or_zero()
    }

    /// `p`'s signed distance (positive outside) within `reach`.
    pub fn signed(&self, p: DVec3, reach: f64) -> Option<f64> {
        self.nearest(p, reach).map(|n| n.distance)
    }

    /// How many times the surface winds around `p`: along a ray from `p` (in a fixed
    /// direction, oblique to the body's axes), the crossings out of it less those into it.
    /// Where a bend runs one sheet of skin through another, a point inside both is
    /// inside twice (an even count of crossings would call it outside, though a viewer
    /// sees nothing of it).
    fn winding(&self, p: DVec3) -> i64 {
        let dir = DVec3::new(0.31, 0.87, 0.38).normalize();
        // A ray through an edge or a vertex meets its triangles at the same distance:
        // counted once, as one crossing.
        let mut past = 0.0;
        let mut winding = 0;
        let crossings = self.bvh.ray_hits(p, dir, 100.0).into_iter().filter(|hit| {
            let next = hit.t >= past;
            if next {
                past = hit.t + 1e-7;
            }
            next
        });
        for hit in crossings.take(MAX_CROSSINGS) {
            let [a, b, c] =
                self.triangles[hit.triangle as usize].map(|i| self.positions[i as usize]);
            winding += if (b - a).cross(c - a).dot(dir) > 0.0 {
                1
            } else {
                -1
            };
        }
        winding
    }
    fn outside_by_rays(&self, p: DVec3) -> bool {
        self.winding(p) <= 0
    }
}

/// Barycentric weights of `p` (on the triangle's plane) for corners `a`, `b`, `c`.
pub fn barycentric(p: DVec3, a: DVec3, b: DVec3, c: DVec3) -> DVec3 {
    let (v0, v1, v2) = (b - a, c - a, p - a);
    let (d00, d01, d11) = (v0.dot(v0), v0.dot(v1), v1.dot(v1));
    let (d20, d21) = (v2.dot(v0), v2.dot(v1));
    let den = d00 * d11 - d01 * d01;
    if den.abs() < 1e-30 {
        return DVec3::new(1.0, 0.0, 0.0);
    }
    let v = (d11 * d20 - d01 * d21) / den;
    let w = (d00 * d21 - d01 * d20) / den;
    DVec3::new(1.0 - v - w, v, w)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::shapes;

    fn unit_sphere() -> SurfaceSide {
        SurfaceSide::new(&shapes::ellipsoid_oriented(
            DVec3::ZERO,
            glam::DMat3::IDENTITY,
            DVec3::splat(1.0),
            48,
            24,
        ))
    }

    #[test]
    fn only_a_point_deep_inside_cannot_reach_the_surface() {
        let s = unit_sphere();
        // Far outside (no surface within the margin, the rays say outside), just inside,
        // and deep inside; each as the long search would say it.
        for (p, reaches) in [
            (DVec3::new(0.0, 0.0, 3.0), true),
            (DVec3::new(0.0, 0.0, 0.9995), true),
            (DVec3::new(0.0, 0.5, 0.0), false),
        ] {
            assert_eq!(s.may_reach(p, 0.01), reaches, "{p}");
            let long = s.signed(p, 5.0).expect("within 5");
            assert_eq!(long > -0.01, reaches, "{p}: {long}");
        }
    }

    #[test]
    fn points_in_and_out_of_a_sphere_get_their_signed_distance() {
        let s = unit_sphere();
        let out = s.signed(DVec3::new(0.0, 0.0, 1.2), 1.0).expect("near");
        let inside = s.signed(DVec3::new(0.0, 0.5, 0.0), 1.0).expect("near");
        assert!((out - 0.2).abs() < 0.01, "{out}");
        assert!((inside + 0.5).abs() < 0.01, "{inside}");
        assert_eq!(s.signed(DVec3::new(0.0, 0.0, 3.0), 0.5), None);
    }

    #[test]
    fn a_sheet_run_through_another_part_of_the_surface_is_not_exposed() {
        // Two balls of 10 cm, 10 cm apart, as one surface: each passes through the other.
        let mut mesh = shapes::ellipsoid(DVec3::ZERO, DVec3::splat(0.1), 48, 24);
        let other = shapes::ellipsoid(DVec3::X * 0.1, DVec3::splat(0.1), 48, 24);
        let first = mesh.positions.len();
        mesh.append(&other);
        let side = SurfaceSide::new(&mesh);
        let nearest_to = |q: DVec3, from: std::ops::Range<usize>| {
            from.min_by(|&a, &b| {
                mesh.positions[a]
                    .distance(q)
                    .total_cmp(&mesh.positions[b].distance(q))
            })
            .expect("vertices")
        };
        // The second ball's far side is out in the open; its near side lies in the first.
        assert!(side.exposed(nearest_to(DVec3::X * 0.2, first..mesh.positions.len())));
        assert!(!side.exposed(nearest_to(DVec3::ZERO, first..mesh.positions.len())));
        assert!(side.exposed(nearest_to(DVec3::X * -0.1, 0..first)));
    }

    #[test]
    fn within_finds_points_inside_or_near_and_leaves_the_rest() {
        let ball = SurfaceSide::new(&shapes::ellipsoid(DVec3::ZERO, DVec3::splat(0.1), 48, 24));
        let inside = ball
            .within(DVec3::new(0.0, 0.0, 0.05), 0.2, 0.001)
            .expect("inside");
        assert!((inside.distance + 0.05).abs() < 1e-3, "{inside:?}");
        let near = ball
            .within(DVec3::new(0.0, 0.1005, 0.0), 0.2, 0.001)
            .expect("near");
        assert!(near.distance > 0.0 && near.distance < 0.001, "{near:?}");
        let on = ball.point(&near);
        assert!((on.length() - 0.1).abs() < 1e-3, "{on}");
        assert!(
            ball.within(DVec3::new(0.0, 0.12, 0.0), 0.2, 0.001)
                .is_none()
        );
    }
}
