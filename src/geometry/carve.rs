//! A convex body cut by planes so that given points stay out of it. A soft component (fat,
//! viscera: an ellipsoid) gives way where the skin presses into it. Cut by planes it stays
//! convex, so every face of a mesh whose vertices lie in it lies in it too: a dent that
//! follows the skin into a crease is concave, and its faces stand out of the crease
//! between their corners.

use glam::{DMat3, DVec3};

/// Half-spaces through which a convex body around `centre` keeps out of a set of points.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Carving {
    centre: DVec3,
    /// Each plane keeps `normal · (x − centre) ≤ offset` (unit normal, offset > 0).
    planes: Vec<(DVec3, f64)>,
    /// Points the planes leave inside, or less than the margin out.
    uncovered: usize,
}

impl Carving {
    /// Planes that keep every point of `points` at least `margin` out of the body, taken
    /// in the order given (deepest first is the caller's choice). `shape` maps the body
    /// about its centre onto a ball (an ellipsoid's inverse axes scaled by its radii; the
    /// identity for a ball). For each point not yet out, a plane parallel to the body's
    /// tangent plane where the line from the centre to the point leaves it, as far out as
    /// the points still in allow whose lines leave the body within `window` (cosine of
    /// the angle, on the ball) of it. At most `most` planes. A point that would set a plane
    /// nearer the centre than `least` of the body's extent along its normal (a share,
    /// 0-1) sets none and is left in: a body the point lies deep in is not cut to a sliver
    /// for it. Points left in, or less than the margin out, are counted
    /// ([`Carving::uncovered`]).
    pub fn keeping_out(
        centre: DVec3,
        shape: DMat3,
        points: &[DVec3],
        margin: f64,
        window: f64,
        most: usize,
        least: f64,
    ) -> Carving {
        let mut carving = Carving {
            centre,
            ..Carving::default()
        };
        let (window, least) = (window.min(1.0), least.clamp(1e-6, 1.0));
        // The body is the ball's image under `shape`'s inverse: its extent along a unit
        // normal n is |A^T n| for A that inverse.
        let body = shape.inverse();
        let on_ball: Vec<DVec3> = points
            .iter()
            .map(|p| (shape * (*p - centre)).normalize_or_zero())
            .collect();
        let mut out: Vec<bool> = points.iter().map(|_| false).collect();
        for (i, u) in on_ball.iter().enumerate() {
            if out[i] || carving.planes.len() >= most {
                continue;
            }
            let Some(normal) = (shape.transpose() * *u).try_normalize() else {
                continue;
            };
            let floor = least * (body.transpose() * normal).length();
            let room = |p: &DVec3| normal.dot(*p - centre) - margin;
            if room(&points[i]).partial_cmp(&floor) == Some(std::cmp::Ordering::Less)
                || room(&points[i]).is_nan()
            {
                continue;
            }
            // Points of the window that would take the plane below the floor wait for
            // planes of their own.
            let offset = points
                .iter()
                .zip(&on_ball)
                .zip(&out)
                .filter(|((_, v), o)| !**o && v.dot(*u) >= window)
                .map(|((p, _), _)| room(p))
                .filter(|r| *r >= floor)
                .fold(f64::INFINITY, f64::min);
            let plane = (normal, offset);
            for (p, o) in points.iter().zip(&mut out) {
                *o = *o || plane.0.dot(*p - centre) >= plane.1 + margin * (1.0 - 1e-9);
            }
            carving.planes.push(plane);
        }
        carving.uncovered = out.iter().filter(|o| !**o).count();
        carving
    }

    /// How many planes cut the body.
    pub fn planes(&self) -> usize {
        self.planes.len()
    }

    /// Points of those it was asked to keep out that are still in, or less than the
    /// margin out.
    pub fn uncovered(&self) -> usize {
        self.uncovered
    }

    /// `x` moved along the line to the centre onto the planes' side of each: a point of
    /// the convex body before the cut is a point of the body after it.
    pub fn pull_in(&self, x: DVec3) -> DVec3 {
        let r = x - self.centre;
        let t = self
            .planes
            .iter()
            .filter_map(|(n, d)| {
                let along = n.dot(r);
                (along > *d).then(|| d / along)
            })
            .fold(1.0, f64::min);
        self.centre + r * t
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::shapes::ellipsoid_oriented;
    use proptest::prelude::*;

    #[test]
    fn a_point_pressed_into_a_sphere_cuts_a_cap_off_it_and_the_rest_stays() {
        let c = DVec3::new(1.0, 2.0, 3.0);
        let q = c + DVec3::X * 0.6;
        let carving = Carving::keeping_out(c, DMat3::IDENTITY, &[q], 0.01, 0.9, 8, 0.05);
        assert_eq!((carving.planes(), carving.uncovered()), (1, 0));
        let cut = carving.pull_in(c + DVec3::X);
        assert!((cut.x - c.x - 0.59).abs() < 1e-12, "{cut}");
        assert_eq!(carving.pull_in(c - DVec3::X), c - DVec3::X);
        assert_eq!(carving.pull_in(c + DVec3::Y), c + DVec3::Y);
    }

    #[test]
    fn a_point_deep_in_the_body_sets_no_plane_and_is_counted() {
        let c = DVec3::ZERO;
        // A long body (radius 0.3 along x): a point 2 cm along x would cut away nine
        // tenths of that half; with a quarter of the extent as the floor it cuts nothing.
        let shape = DMat3::from_diagonal(DVec3::new(1.0 / 0.3, 10.0, 10.0));
        let deep = DVec3::X * 0.02;
        let carving = Carving::keeping_out(c, shape, &[deep], 0.001, 0.9, 8, 0.25);
        assert_eq!((carving.planes(), carving.uncovered()), (0, 1));
        assert_eq!(carving.pull_in(DVec3::X * 0.3), DVec3::X * 0.3);
        // One farther out than the floor is kept out, and another deep one beside it does
        // not drag its plane down.
        let far = DVec3::new(0.2, 0.001, 0.0);
        let carving = Carving::keeping_out(c, shape, &[far, deep], 0.001, 0.9, 8, 0.25);
        assert_eq!((carving.planes(), carving.uncovered()), (1, 1));
        assert!((carving.pull_in(DVec3::X * 0.3).x - 0.199).abs() < 1e-3);
    }

    proptest! {
        /// Every point asked to be kept out lies beyond a plane by the margin, each plane
        /// lies as far out as one of them allows, and every point of every face of an
        /// ellipsoid's mesh pulled in is on the body's side of each plane.
        #[test]
        fn faces_of_a_mesh_pulled_in_keep_out_of_the_points_too(
            pts in prop::collection::vec((-1.0f64..1.0, -1.0f64..1.0, -1.0f64..1.0, 0.3f64..0.95), 1..12),
            window in 0.7f64..0.99,
            radii in (0.05f64..1.0, 0.05f64..1.0, 0.05f64..1.0),
            turn in (-3.0f64..3.0, -3.0f64..3.0),
        ) {
            let c = DVec3::new(0.2, -0.1, 0.4);
            let radii = DVec3::new(radii.0, radii.1, radii.2);
            let axes = DMat3::from_rotation_z(turn.0) * DMat3::from_rotation_x(turn.1);
            let shape = DMat3::from_diagonal(radii.recip()) * axes.transpose();
            let points: Vec<DVec3> = pts
                .iter()
                .filter_map(|&(x, y, z, r)| DVec3::new(x, y, z).try_normalize().map(|u| c + axes * (u * radii * r)))
                .collect();
            // Every point's plane lies farther out than the floor: on the ball at least 0.3
            // of the way out, so at least 0.3 · 0.7 · 0.05 − margin along its normal.
            let margin = 0.001;
            let carving = Carving::keeping_out(c, shape, &points, margin, window, 64, 1e-4);
                        prop_assert_eq!(carving.uncovered(), 0);
            // Each point kept out lies beyond a plane by the margin, and each plane is as
            // far out as a point it keeps out allows: no deeper cut than needed.
            for q in &points {
                let beyond = carving.planes.iter().any(|(n, off)| n.dot(*q - c) >= off + margin - 1e-9);
                prop_assert!(beyond);
            }
            for (n, off) in &carving.planes {
                let tight = points.iter().any(|q| (n.dot(*q - c) - margin - off).abs() < 1e-9);
                prop_assert!(tight);
            }
            let mut mesh = ellipsoid_oriented(c, axes, radii, 24, 12);
            for p in &mut mesh.positions {
                *p = carving.pull_in(*p);
            }
            for t in &mesh.triangles {
                let [a, b, d] = t.map(|v| mesh.positions[v as usize]);
                for (u, v) in [(1.0 / 3.0, 1.0 / 3.0), (0.5, 0.0), (0.0, 0.5), (0.5, 0.5), (0.1, 0.8)] {
                    let x = a + (b - a) * u + (d - a) * v;
                    for (n, off) in &carving.planes {
                        prop_assert!(n.dot(x - c) <= off + 1e-9);
                    }
                }
            }
        }
    }
}
