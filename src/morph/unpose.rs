//! The markers of a posed animal as it would stand (§7): each marker on a segment that
//! posture moves (a leg, the neck, the head, the tail) is carried back with its segment to
//! the canonical's joint angles, the trunk staying as it is. A joint rule of the hierarchy
//! takes markers on both sides of its joint (the hock's the malleolus, the point of hock
//! and the splint head); on a joint flexed 70° their similarity fit averages two turns and
//! misplaces the joint, so the bone lengths come out wrong. On the unposed markers the
//! rules see the limb as they were written for, and the lengths come out right; the limb
//! fit then turns the limb back to its markers.

use super::limbs::carrier;
use super::posture::{angle_deg, joint_turns};
use super::rest::is_conformation;
use crate::model::Canonical;
use glam::{DAffine3, DQuat, DVec3};

/// A joint turned further than this from the canonical's angle (degrees) makes a posed
/// animal, whose markers are worth unposing. A horse standing square turns none so far
/// (its worst joint is a pastern or hoof 5-7° off the truth), and there the unposed
/// joint rules see its conformation's digit angles taken away, which costs the hooves
/// half a degree.
pub const POSED_DEG: f64 = 15.0;

/// Whether a state joint of `model` (not [`is_conformation`]) turns more than
/// [`POSED_DEG`] from `canonical`'s angle.
pub fn is_posed(model: &Canonical, canonical: &Canonical) -> bool {
    joint_turns(model, canonical)
        .into_iter()
        .zip(&model.segments)
        .skip(1)
        .any(|(q, s)| !is_conformation(&s.name) && angle_deg(q) > POSED_DEG)
}

/// A segment frame's rotation.
fn rot(a: &DAffine3) -> DQuat {
    DQuat::from_mat3(&a.matrix3).normalize()
}

/// Whether `a` and `b` have the same segments (names and parents, in order), so their
/// joints can be matched by index.
fn same_skeleton(a: &Canonical, b: &Canonical) -> bool {
    a.segments.len() == b.segments.len()
        && a.segments
            .iter()
            .zip(&b.segments)
            .all(|(x, y)| x.name == y.name && x.parent == y.parent)
}

/// The world frames of `m`'s segments, parents first, with the root at `root` and each
/// other segment turned on its parent by `turn(index)`, at `m`'s joint offsets.
fn chained(m: &Canonical, root: DAffine3, turn: impl Fn(usize) -> DQuat) -> Vec<DAffine3> {
    let mut world: Vec<DAffine3> = Vec::with_capacity(m.segments.len());
    for (i, s) in m.segments.iter().enumerate() {
        let w = match s.parent {
            Some(p) => {
                world[p]
                    * DAffine3::from_rotation_translation(
                        turn(i),
                        s.parent_from_segment.translation,
                    )
            }
            None => root,
        };
        world.push(w);
    }
    world
}

/// Each segment's world frame with every joint that is state (not [`is_conformation`])
/// at the canonical's angle, the root and the trunk's turns as `posed` has them; joint
/// offsets are `posed`'s. `None` when the two models' segments differ.
pub fn standing_frames(posed: &Canonical, canonical: &Canonical) -> Option<Vec<DAffine3>> {
    if !same_skeleton(posed, canonical) {
        return None;
    }
    let (s, c) = (&posed.segments, &canonical.segments);
    let root = s.first()?.world_from_segment;
    Some(chained(posed, root, |i| {
        if is_conformation(&s[i].name) {
            rot(&s[i].parent_from_segment)
        } else {
            rot(&c[i].parent_from_segment)
        }
    }))
}

/// The `target` markers (world frame, protocol order) carried from `posed`'s posture to
/// its [`standing_frames`]: a marker moves with the segment that carries it in `posed`.
/// Returns the markers as they are where the models' segments differ.
pub fn unposed_markers(posed: &Canonical, canonical: &Canonical, target: &[DVec3]) -> Vec<DVec3> {
    let Some(standing) = standing_frames(posed, canonical) else {
        return target.to_vec();
    };
    target
        .iter()
        .enumerate()
        .map(|(i, &p)| {
            let carried = posed
                .markers
                .get(i)
                .and_then(|m| carrier(posed, &m.anchor, m.position));
            match carried {
                Some(s) => (standing[s] * posed.segments[s].world_from_segment.inverse())
                    .transform_point3(p),
                None => p,
            }
        })
        .collect()
}

/// `shaped` (a model placed on unposed markers) turned into `posed`'s posture: every
/// joint that is state takes `posed`'s angle; the trunk, the root and every joint offset,
/// bone, muscle and tissue stay `shaped`'s. Returns `shaped` as it is where the models'
/// segments differ.
pub fn posed_like(shaped: &Canonical, posed: &Canonical) -> Canonical {
    let mut out = shaped.clone();
    let (s, p) = (&shaped.segments, &posed.segments);
    let Some(first) = s.first().filter(|_| same_skeleton(shaped, posed)) else {
        return out;
    };
    let world = chained(shaped, first.world_from_segment, |i| {
        if is_conformation(&s[i].name) {
            rot(&s[i].parent_from_segment)
        } else {
            rot(&p[i].parent_from_segment)
        }
    });
    out.set_frames(&world);
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::anim::pose::Pose;
    use crate::model::Anchor;

    #[test]
    fn a_flexed_hock_and_a_turned_head_unpose_to_the_canonical_markers() {
        let c = crate::glb::test_canonical();
        let mut pose = Pose::rest(c);
        pose.flex(c, c.segment("r_tarsus").unwrap(), -1.2);
        pose.turn(c, c.segment("skull").unwrap(), DVec3::Y, 0.6);
        pose.flex(c, c.segment("l_humerus").unwrap(), 0.4);
        let mut turned = c.clone();
        turned.set_frames(&pose.world(c));
        let target: Vec<DVec3> = turned.markers.iter().map(|m| m.position).collect();
        let moved = c
            .markers
            .iter()
            .zip(&target)
            .map(|(a, b)| a.position.distance(*b))
            .fold(0.0, f64::max);
        assert!(moved > 0.1, "the pose moves a marker {moved} m");
        let back = unposed_markers(&turned, c, &target);
        for (m, p) in c.markers.iter().zip(&back) {
            // A marker on a muscle that spans a turned joint (C6's, on the neck) moves
            // with the muscle's shape, not rigidly with one segment.
            let within = match m.anchor {
                Anchor::Muscle { .. } => 0.02,
                _ => 1e-6,
            };
            let off = m.position.distance(*p);
            assert!(off < within, "{} is {off} m off", m.id);
        }
        let again = posed_like(c, &turned);
        for (a, b) in again.markers.iter().zip(&turned.markers) {
            assert!(a.position.distance(b.position) < 1e-6, "{}", a.id);
        }
    }
}
