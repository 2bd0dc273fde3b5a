//! How a skin vertex is attached to the component under it (§2): parametrically, in the
//! component's local space, so that it follows the component when it moves or, for a
//! muscle, deforms.

use super::{MuscleShape, Tissue};
use glam::{DAffine3, DVec3};
use serde::{Deserialize, Serialize};

/// An attachment of a skin point to a bone (its segment) or a muscle.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase")]
pub enum Anchor {
    /// Fixed in a segment's frame.
    Bone {
        /// Index of the segment (whose bone it is).
        segment: usize,
        /// Position in the segment's frame.
        local: DVec3,
    },
    /// On a muscle's surface: slice coordinate, angle around the slice, distance beyond
    /// the slice's ellipse, plus the rest residual in the slice frame (t, u, v) that makes
    /// the rest position exact.
    Muscle {
        /// Index of the muscle.
        muscle: usize,
        /// Fractional slice coordinate, 0 at the origin.
        s: f64,
        /// Angle around the slice, radians, 0 along the outward axis.
        angle: f64,
        /// Distance beyond the slice's ellipse, metres.
        offset: f64,
        /// Rest residual in the slice frame (tangent, u, v), metres.
        residual: DVec3,
    },
    /// In a tissue ellipsoid's normalised frame (its radii are 1), so the point follows
    /// the ellipsoid when a conformational scale changes its radii (§3.4).
    Tissue {
        /// Index of the tissue.
        tissue: usize,
        /// Position in the ellipsoid's axes divided by its radii.
        unit: DVec3,
    },
}

impl Anchor {
    /// Where the anchored point is, given each segment's world transform, each muscle's
    /// shape in the same pose, and the tissues.
    pub fn position(
        &self,
        world: &[DAffine3],
        muscles: &[MuscleShape],
        tissues: &[Tissue],
    ) -> DVec3 {
        match *self {
            Anchor::Tissue { tissue, unit } => {
                let t = &tissues[tissue];
                world[t.segment].transform_point3(t.center + t.rotation * (unit * t.radii))
            }
            Anchor::Bone { segment, local } => world[segment].transform_point3(local),
            Anchor::Muscle {
                muscle,
                s,
                angle,
                offset,
                residual,
            } => {
                let shape = &muscles[muscle];
                let (_, t, u, v, _, _) = shape.frame_at(s);
                shape.surface_point(s, angle, offset)
                    + t * residual.x
                    + u * residual.y
                    + v * residual.z
            }
        }
    }

    /// Anchors `p` to a muscle shape so that it evaluates exactly to `p` in that pose.
    pub fn on_muscle(muscle: usize, shape: &MuscleShape, p: DVec3) -> Anchor {
        let (s, angle, offset) = shape.parametrize(p);
        let (_, t, u, v, _, _) = shape.frame_at(s);
        let d = p - shape.surface_point(s, angle, offset);
        Anchor::Muscle {
            muscle,
            s,
            angle,
            offset,
            residual: DVec3::new(d.dot(t), d.dot(u), d.dot(v)),
        }
    }

    /// Anchors `p` to tissue `index` (`tissue`, its segment at `world_from_segment`).
    pub fn on_tissue(
        index: usize,
        tissue: &Tissue,
        world_from_segment: &DAffine3,
        p: DVec3,
    ) -> Anchor {
        let local = world_from_segment.inverse().transform_point3(p);
        Anchor::Tissue {
            tissue: index,
            unit: (tissue.rotation.inverse() * (local - tissue.center)) / tissue.radii,
        }
    }

    /// `p` anchored to the same component as `self` (same bone, muscle or tissue), with
    /// the segments at `frames`, the muscles' `shapes` and `tissues`: how a warped or posed
    /// model re-attaches its skin vertices.
    pub fn reattached(
        &self,
        p: DVec3,
        frames: &[DAffine3],
        shapes: &[MuscleShape],
        tissues: &[Tissue],
    ) -> Anchor {
        match *self {
            Anchor::Bone { segment, .. } => Anchor::on_bone(segment, &frames[segment], p),
            Anchor::Muscle { muscle, .. } => Anchor::on_muscle(muscle, &shapes[muscle], p),
            Anchor::Tissue { tissue, .. } => {
                let t = &tissues[tissue];
                Anchor::on_tissue(tissue, t, &frames[t.segment], p)
            }
        }
    }

    /// Anchors `p` to segment `segment` at `world_from_segment`.
    pub fn on_bone(segment: usize, world_from_segment: &DAffine3, p: DVec3) -> Anchor {
        Anchor::Bone {
            segment,
            local: world_from_segment.inverse().transform_point3(p),
        }
    }
}
