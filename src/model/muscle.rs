//! Muscles as in §2: polygonal generalized cylinders of octagonal cross-section slices.
//! The origin and insertion slices are attached to bones, intermediate slices optionally
//! anchored; the free slices lie on a smooth curve through the attachments, their
//! orientation interpolates between the end slices, and the cross-sections scale so that
//! the muscle keeps its rest volume when its length changes.

use crate::geometry::{TriMesh, shapes};
use glam::{DAffine3, DVec3};
use serde::{Deserialize, Serialize};

/// A point fixed in a segment's frame.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Attachment {
    /// Index of the segment.
    pub segment: usize,
    /// Position in the segment's frame.
    pub local: DVec3,
}

/// Rest half-extents of one octagonal slice.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct MuscleSlice {
    /// Half-thickness, along the slice's `u` axis (out from the body).
    pub half_thickness: f64,
    /// Half-width, along the slice's `v` axis (across the body surface).
    pub half_width: f64,
}

/// One muscle of the canonical model.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Muscle {
    /// Unique name, e.g. `l_gluteus_medius`.
    pub name: String,
    /// Attachments in slice order: the first is the origin (slice 0), the last the
    /// insertion (the last slice); those between are anchors of intermediate slices.
    pub attachments: Vec<Attachment>,
    /// Slice index of each attachment, increasing, first 0 and last `slices.len() - 1`.
    pub attached_slices: Vec<usize>,
    /// Rest half-extents, origin to insertion.
    pub slices: Vec<MuscleSlice>,
    /// Outward (`u`) direction of the origin slice, in the origin segment's frame.
    pub origin_outward: DVec3,
    /// Outward (`u`) direction of the insertion slice, in the insertion segment's frame.
    pub insertion_outward: DVec3,
    /// Volume at rest, cubic metres: kept when the muscle stretches or shortens.
    pub rest_volume: f64,
}

/// A muscle's shape in one pose: slice centres, frames and half-extents, world frame.
#[derive(Clone, Debug, PartialEq)]
pub struct MuscleShape {
    /// Slice centres.
    pub centers: Vec<DVec3>,
    /// (tangent, u, v) of each slice, orthonormal, u outward.
    pub frames: Vec<(DVec3, DVec3, DVec3)>,
    /// (along u, along v) half-extents of each slice.
    pub radii: Vec<(f64, f64)>,
}

/// Catmull-Rom point between `p1` and `p2`.
fn catmull(p0: DVec3, p1: DVec3, p2: DVec3, p3: DVec3, t: f64) -> DVec3 {
    let t2 = t * t;
    let t3 = t2 * t;
    0.5 * ((2.0 * p1)
        + (p2 - p0) * t
        + (2.0 * p0 - 5.0 * p1 + 4.0 * p2 - p3) * t2
        + (3.0 * p1 - p0 - 3.0 * p2 + p3) * t3)
}

/// Slice centres on a Catmull-Rom curve through the attachment points, with the attached
/// slices exactly on their attachments.
pub fn slice_centers(points: &[DVec3], attached: &[usize], slices: usize) -> Vec<DVec3> {
    let mut out = Vec::with_capacity(slices);
    let k = points.len();
    for seg in 0..k.saturating_sub(1) {
        let (i0, i1) = (attached[seg], attached[seg + 1]);
        let p0 = if seg == 0 {
            2.0 * points[0] - points[1]
        } else {
            points[seg - 1]
        };
        let p3 = if seg + 2 < k {
            points[seg + 2]
        } else {
            2.0 * points[k - 1] - points[k - 2]
        };
        for i in i0..i1 {
            let t = (i - i0) as f64 / (i1 - i0) as f64;
            out.push(catmull(p0, points[seg], points[seg + 1], p3, t));
        }
    }
    if let Some(last) = points.last() {
        out.push(*last);
    }
    out
}

/// Volume of a chain of elliptical frusta (ellipse area π·ru·rv at each slice).
fn chain_volume(centers: &[DVec3], radii: &[(f64, f64)]) -> f64 {
    centers
        .windows(2)
        .zip(radii.windows(2))
        .map(|(c, r)| {
            let a1 = std::f64::consts::PI * r[0].0 * r[0].1;
            let a2 = std::f64::consts::PI * r[1].0 * r[1].1;
            c[0].distance(c[1]) / 3.0 * (a1 + a2 + (a1 * a2).sqrt())
        })
        .sum()
}

impl Muscle {
    /// The muscle's shape when its segments are at `world` (world_from_segment per segment).
    /// Cross-sections are scaled uniformly so the volume equals the rest volume.
    pub fn shape(&self, world: &[DAffine3]) -> MuscleShape {
        let pts: Vec<DVec3> = self
            .attachments
            .iter()
            .map(|a| world[a.segment].transform_point3(a.local))
            .collect();
        let n = self.slices.len();
        let centers = slice_centers(&pts, &self.attached_slices, n);
        let (first, last) = (
            self.attachments[0],
            self.attachments[self.attachments.len() - 1],
        );
        let u0 = world[first.segment].transform_vector3(self.origin_outward);
        let u1 = world[last.segment].transform_vector3(self.insertion_outward);
        let mut frames = Vec::with_capacity(n);
        for i in 0..n {
            let a = centers[i.saturating_sub(1)];
            let b = centers[(i + 1).min(n - 1)];
            let t = (b - a).normalize_or(DVec3::Z);
            let s = if n > 1 {
                i as f64 / (n - 1) as f64
            } else {
                0.0
            };
            let hint = u0.normalize_or_zero().lerp(u1.normalize_or_zero(), s);
            let mut u = hint - t * hint.dot(t);
            if u.length_squared() < 1e-10 {
                u = t.any_orthonormal_vector();
            }
            let u = u.normalize();
            frames.push((t, u, t.cross(u)));
        }
        let mut radii: Vec<(f64, f64)> = self
            .slices
            .iter()
            .map(|s| (s.half_thickness, s.half_width))
            .collect();
        let v = chain_volume(&centers, &radii);
        if v > 1e-15 && self.rest_volume > 0.0 {
            let k = (self.rest_volume / v).sqrt();
            for r in &mut radii {
                r.0 *= k;
                r.1 *= k;
            }
        }
        MuscleShape {
            centers,
            frames,
            radii,
        }
    }

    /// Centre-line length in a pose.
    pub fn length(&self, world: &[DAffine3]) -> f64 {
        self.shape(world).length()
    }
}

impl MuscleShape {
    /// The closed octagonal surface of this shape.
    pub fn mesh(&self) -> TriMesh {
        let sections: Vec<shapes::Section> = self
            .centers
            .iter()
            .zip(&self.radii)
            .map(|(c, r)| shapes::Section {
                center: *c,
                ru: r.0,
                rv: r.1,
            })
            .collect();
        shapes::sweep_with_frames(&sections, &self.frames, 8)
    }

    /// Centre-line length.
    pub fn length(&self) -> f64 {
        self.centers.windows(2).map(|w| w[0].distance(w[1])).sum()
    }

    /// Volume of the elliptical frusta between slices.
    pub fn volume(&self) -> f64 {
        chain_volume(&self.centers, &self.radii)
    }

    /// Interpolated (centre, t, u, v, ru, rv) at fractional slice coordinate `s`.
    pub fn frame_at(&self, s: f64) -> (DVec3, DVec3, DVec3, DVec3, f64, f64) {
        let n = self.centers.len();
        let s = s.clamp(0.0, (n - 1) as f64);
        let i = (s.floor() as usize).min(n.saturating_sub(2));
        let f = s - i as f64;
        let j = (i + 1).min(n - 1);
        let c = self.centers[i].lerp(self.centers[j], f);
        let t = self.frames[i]
            .0
            .lerp(self.frames[j].0, f)
            .normalize_or(DVec3::Z);
        let u0 = self.frames[i].1.lerp(self.frames[j].1, f);
        let u = (u0 - t * u0.dot(t)).normalize_or(t.any_orthonormal_vector());
        let v = t.cross(u);
        let ru = self.radii[i].0 + (self.radii[j].0 - self.radii[i].0) * f;
        let rv = self.radii[i].1 + (self.radii[j].1 - self.radii[i].1) * f;
        (c, t, u, v, ru, rv)
    }

    /// The surface point at slice coordinate `s` and angle `angle` (0 along u), pushed out
    /// by `offset` metres beyond the slice's ellipse.
    pub fn surface_point(&self, s: f64, angle: f64, offset: f64) -> DVec3 {
        let (c, _, u, v, ru, rv) = self.frame_at(s);
        c + u * ((ru + offset) * angle.cos()) + v * ((rv + offset) * angle.sin())
    }

    /// The parameters (s, angle, offset) of the nearest such point to `p`.
    pub fn parametrize(&self, p: DVec3) -> (f64, f64, f64) {
        let mut best = (f64::INFINITY, 0.0);
        for (i, w) in self.centers.windows(2).enumerate() {
            let d = w[1] - w[0];
            let t = if d.length_squared() > 0.0 {
                ((p - w[0]).dot(d) / d.length_squared()).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let dist = (w[0] + d * t).distance_squared(p);
            if dist < best.0 {
                best = (dist, i as f64 + t);
            }
        }
        let s = best.1;
        let (c, _, u, v, ru, rv) = self.frame_at(s);
        let q = p - c;
        let (x, y) = (q.dot(u), q.dot(v));
        let angle = (y / rv.max(1e-9)).atan2(x / ru.max(1e-9));
        let offset =
            x * angle.cos() + y * angle.sin() - ru * angle.cos().powi(2) - rv * angle.sin().powi(2);
        (s, angle, offset)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn two_segment_muscle() -> (Muscle, Vec<DAffine3>) {
        let world = vec![
            DAffine3::IDENTITY,
            DAffine3::from_translation(DVec3::new(0.0, 0.0, 1.0)),
        ];
        let slices = vec![
            MuscleSlice {
                half_thickness: 0.02,
                half_width: 0.04,
            },
            MuscleSlice {
                half_thickness: 0.05,
                half_width: 0.08,
            },
            MuscleSlice {
                half_thickness: 0.06,
                half_width: 0.09,
            },
            MuscleSlice {
                half_thickness: 0.05,
                half_width: 0.07,
            },
            MuscleSlice {
                half_thickness: 0.02,
                half_width: 0.03,
            },
        ];
        let mut m = Muscle {
            name: "test".into(),
            attachments: vec![
                Attachment {
                    segment: 0,
                    local: DVec3::new(0.0, 0.0, 0.1),
                },
                Attachment {
                    segment: 1,
                    local: DVec3::new(0.0, 0.0, -0.1),
                },
            ],
            attached_slices: vec![0, 4],
            slices,
            origin_outward: DVec3::X,
            insertion_outward: DVec3::X,
            rest_volume: 0.0,
        };
        m.rest_volume = m.shape(&world).volume();
        (m, world)
    }

    #[test]
    fn stretching_keeps_volume_and_thins_the_muscle() {
        let (m, mut world) = two_segment_muscle();
        let rest = m.shape(&world);
        world[1] = DAffine3::from_translation(DVec3::new(0.0, 0.0, 1.5));
        let long = m.shape(&world);
        assert!((long.volume() - m.rest_volume).abs() / m.rest_volume < 1e-9);
        assert!(long.length() > rest.length() * 1.5);
        assert!(
            long.radii[2].0 < rest.radii[2].0 * 0.9,
            "thinner when stretched"
        );
        let mesh = long.mesh();
        let t = mesh.topology();
        assert!(t.watertight && t.manifold);
        assert_eq!(mesh.positions.len(), 5 * 8 + 2, "octagonal slices");
    }

    #[test]
    fn intermediate_slices_interpolate_the_end_orientations() {
        let (mut m, mut world) = two_segment_muscle();
        m.insertion_outward = DVec3::Y;
        world[1] = DAffine3::from_translation(DVec3::new(0.0, 0.0, 1.0));
        let s = m.shape(&world);
        let mid = s.frames[2].1;
        assert!(
            (mid.dot(DVec3::X) - mid.dot(DVec3::Y)).abs() < 1e-9,
            "{mid}"
        );
        assert!(s.frames[0].1.distance(DVec3::X) < 1e-9);
        assert!(s.frames[4].1.distance(DVec3::Y) < 1e-9);
    }

    #[test]
    fn surface_parameters_round_trip() {
        let (m, world) = two_segment_muscle();
        let s = m.shape(&world);
        for &(sp, a, off) in &[(0.5, 0.3, 0.01), (2.0, -2.0, 0.0), (3.3, 1.6, 0.02)] {
            let p = s.surface_point(sp, a, off);
            let (s2, a2, o2) = s.parametrize(p);
            let q = s.surface_point(s2, a2, o2);
            assert!(p.distance(q) < 2e-3, "{sp} {a} {off}: {p} vs {q}");
        }
    }
}
