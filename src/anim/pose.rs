//! Poses on the segment hierarchy (§2, §5.2): each segment turned about its joint relative
//! to its rest orientation, and the root placed in the world.

use crate::model::Canonical;
use glam::{DAffine3, DQuat, DVec3};

/// A pose of a model: one rotation per segment about its joint, in the segment's rest
/// frame (identity = standing), and the placement of the whole body.
#[derive(Clone, Debug, PartialEq)]
pub struct Pose {
    /// Rotation of each segment relative to its rest orientation, in its own frame.
    pub rotations: Vec<DQuat>,
    /// World placement applied above the root (identity = where the model stands).
    pub body: DAffine3,
}

impl Pose {
    /// The standing (rest) pose of `model`.
    pub fn rest(model: &Canonical) -> Pose {
        Pose {
            rotations: vec![DQuat::IDENTITY; model.segments.len()],
            body: DAffine3::IDENTITY,
        }
    }

    /// Turns segment `segment` by `angle` radians about its joint's flexion axis (the
    /// segment's local `axis`), on top of what it already has.
    pub fn flex(&mut self, model: &Canonical, segment: usize, angle: f64) {
        if let (Some(r), Some(s)) = (self.rotations.get_mut(segment), model.segments.get(segment)) {
            let axis = s.axis.normalize_or(DVec3::X);
            *r = (*r * DQuat::from_axis_angle(axis, angle)).normalize();
        }
    }

    /// Turns segment `segment` by `angle` radians about `axis`, a world direction taken in
    /// the segment's rest frame (through its joint), composed after the turns it already
    /// has: so the order of several turns on one segment matters.
    pub fn turn(&mut self, model: &Canonical, segment: usize, axis: DVec3, angle: f64) {
        if let (Some(r), Some(s)) = (self.rotations.get_mut(segment), model.segments.get(segment)) {
            let local = s.world_from_segment.matrix3.transpose() * axis;
            *r = (*r * DQuat::from_axis_angle(local.normalize_or(DVec3::X), angle)).normalize();
        }
    }

    /// World transform of every segment in this pose (parents before children, as the
    /// model stores them): world = parent world · rest parent-from-segment · rotation.
    pub fn world(&self, model: &Canonical) -> Vec<DAffine3> {
        let mut out: Vec<DAffine3> = Vec::with_capacity(model.segments.len());
        for (i, s) in model.segments.iter().enumerate() {
            let turn = DAffine3::from_quat(self.rotations.get(i).copied().unwrap_or_default());
            let parent = match s.parent.and_then(|p| out.get(p)) {
                Some(p) => *p,
                None => self.body,
            };
            out.push(parent * s.parent_from_segment * turn);
        }
        out
    }
}

/// `model` re-posed: its segments at `world` (from [`Pose::world`]) and its skin at
/// `skin`, everything anchored following. The result stands in that pose as its rest pose
/// (rest-state normalisation bakes a pose this way; a frame baked renders like a model).
pub fn baked(model: &Canonical, world: &[DAffine3], skin: Vec<DVec3>) -> Canonical {
    let mut out = model.clone();
    out.set_segment_frames(world);
    for m in &mut out.markers {
        if let Some(p) = skin.get(m.vertex as usize) {
            m.position = *p;
        }
    }
    out.skin.mesh = crate::geometry::TriMesh::new(skin, model.skin.mesh.triangles.clone());
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn model() -> &'static Canonical {
        crate::glb::test_canonical()
    }

    #[test]
    fn the_rest_pose_gives_the_rest_frames() {
        let m = model();
        let w = Pose::rest(m).world(m);
        for (a, s) in w.iter().zip(&m.segments) {
            assert!(a.translation.distance(s.world_from_segment.translation) < 1e-9);
            assert!(
                (a.matrix3 - s.world_from_segment.matrix3).abs_diff_eq(glam::DMat3::ZERO, 1e-9)
            );
        }
    }

    #[test]
    fn flexing_a_joint_moves_only_its_subtree_and_keeps_lengths() {
        let m = model();
        let knee = m.segment("l_carpus").unwrap();
        let mut p = Pose::rest(m);
        p.flex(m, knee, 1.0);
        let w = p.world(m);
        let rest = m.rest_transforms();
        let toe = m.segment("l_fore_p3").unwrap();
        let other = m.segment("r_fore_p3").unwrap();
        assert!(w[toe].translation.distance(rest[toe].translation) > 0.1);
        assert!(w[other].translation.distance(rest[other].translation) < 1e-12);
        // The joint itself stays; the cannon keeps its length.
        let cannon = m.segment("l_fore_cannon").unwrap();
        let p1 = m.segment("l_fore_p1").unwrap();
        assert!(w[knee].translation.distance(rest[knee].translation) < 1e-12);
        let len = |f: &[DAffine3]| f[cannon].translation.distance(f[p1].translation);
        assert!((len(&w) - len(&rest)).abs() < 1e-12);
    }
}
