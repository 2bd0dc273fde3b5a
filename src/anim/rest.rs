//! Rest-state normalisation (§5.2): a captured horse stands however it stood; before it is
//! animated its limb joints are brought to the canonical's standing angles, keeping its
//! conformation (segment lengths, bone, muscle and tissue shapes), and it is set back on
//! the ground. The paper did this semi-automatically; here every limb joint of the walk
//! (and the scapula on the thorax) is matched in the sagittal plane, which is where a
//! standing posture differs; the spine, neck and head keep the animal's own carriage.

use super::gait::{JOINTS, Limb};
use super::pose::{Pose, baked};
use super::weights::SkinWeights;
use crate::model::Canonical;
use glam::{DAffine3, DVec3};

/// One joint brought to the canonical's standing angle.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct JointChange {
    /// The distal segment turned.
    pub segment: String,
    /// How far it was turned, degrees (positive: forward).
    pub degrees: f64,
}

/// What normalisation did.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct RestChange {
    /// Every joint turned, proximal to distal.
    pub joints: Vec<JointChange>,
    /// The largest turn, degrees.
    pub max_degrees: f64,
    /// How far the body was lowered (negative: raised) to stand on the ground, metres.
    pub lowered_m: f64,
}

/// Sagittal angle of a segment's axis (its frame's z), radians: 0 straight down, positive
/// pointing forward (+Z).
fn sagittal(frame: &DAffine3) -> f64 {
    let d = frame.matrix3.z_axis;
    d.z.atan2(-d.y)
}

/// The segments normalisation turns: the scapulae, then each walk joint's segments.
fn limb_segments(model: &Canonical) -> Vec<usize> {
    let mut out = Vec::new();
    for side in ["l_", "r_"] {
        out.extend(model.segment(&format!("{side}scapula")));
        for j in &JOINTS {
            for (name, _) in j.segments {
                out.extend(model.segment(&format!("{side}{name}")));
            }
        }
    }
    out
}

/// Lowest point of each hoof bone at `world` (the hooves' ground contact). Unlike the
/// walk's fixed ground point it does not depend on the pose the model was captured in.
fn lowest_hoof(model: &Canonical, world: &[DAffine3]) -> f64 {
    Limb::ALL
        .iter()
        .filter_map(|l| model.segment(&l.hoof_segment()))
        .flat_map(|s| {
            model
                .bones
                .iter()
                .filter(move |b| b.segment == s)
                .flat_map(move |b| {
                    b.mesh
                        .positions
                        .iter()
                        .map(move |p| world[s].transform_point3(*p).y)
                })
        })
        .fold(f64::INFINITY, f64::min)
}

/// `model` (a morph of `canonical`, with `weights` built for it) with its limb joints at
/// the canonical's standing angles and its hooves on the ground; the skin follows by the
/// same interpolation as any pose.
pub fn normalise(
    model: &Canonical,
    canonical: &Canonical,
    weights: &SkinWeights,
) -> (Canonical, RestChange) {
    let mut pose = Pose::rest(model);
    let mut joints = Vec::new();
    for s in limb_segments(model) {
        let seg = &model.segments[s];
        let (Some(p), Some(c)) = (seg.parent, canonical.segment(&seg.name)) else {
            continue;
        };
        let Some(cp) = canonical.segments[c].parent else {
            continue;
        };
        let relative = |m: &Canonical, i: usize, parent: usize| {
            sagittal(&m.segments[i].world_from_segment)
                - sagittal(&m.segments[parent].world_from_segment)
        };
        let delta = relative(canonical, c, cp) - relative(model, s, p);
        if delta.abs() < 1e-9 {
            continue;
        }
        // Turning about world +X by φ changes the sagittal angle by −φ.
        pose.turn(model, s, DVec3::X, -delta);
        joints.push(JointChange {
            segment: seg.name.clone(),
            degrees: delta.to_degrees(),
        });
    }
    // On the ground as the canonical stands on it (its hoof bones' lowest points).
    let lowered = lowest_hoof(model, &pose.world(model))
        - lowest_hoof(canonical, &canonical.rest_transforms());
    if lowered.is_finite() {
        pose.body = DAffine3::from_translation(DVec3::new(0.0, -lowered, 0.0));
    }
    let world = pose.world(model);
    let shapes = model.muscle_shapes(&world);
    let skin = weights.deform(model, &world, &shapes);
    let max_degrees = joints.iter().map(|j| j.degrees.abs()).fold(0.0, f64::max);
    (
        baked(model, &world, skin),
        RestChange {
            joints,
            max_degrees,
            lowered_m: if lowered.is_finite() { lowered } else { 0.0 },
        },
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::morph::skin::SkinOptions;

    #[test]
    fn a_horse_standing_otherwise_is_brought_back_to_the_canonical_stance() {
        let canonical = crate::glb::test_canonical();
        let options = SkinOptions::paper(canonical);
        let weights = crate::anim::weights::test_weights();
        // The canonical standing camped under in front and with a flexed hind fetlock.
        let mut pose = Pose::rest(canonical);
        pose.flex(canonical, canonical.segment("l_humerus").unwrap(), 0.15);
        pose.flex(canonical, canonical.segment("r_hind_p1").unwrap(), -0.2);
        pose.body = DAffine3::from_translation(DVec3::new(0.0, 0.05, 0.0));
        let world = pose.world(canonical);
        let shapes = canonical.muscle_shapes(&world);
        let skin = weights.deform(canonical, &world, &shapes);
        let captured = baked(canonical, &world, skin);

        let captured_weights = SkinWeights::new(&captured, options).unwrap();
        let (rested, change) = normalise(&captured, canonical, &captured_weights);
        assert!(change.max_degrees > 5.0, "{change:?}");
        for (a, b) in rested.segments.iter().zip(&canonical.segments) {
            let d = a
                .world_from_segment
                .translation
                .distance(b.world_from_segment.translation);
            assert!(d < 2e-3, "{} is {d} m from the canonical's", a.name);
        }
        let rms = (rested
            .skin
            .mesh
            .positions
            .iter()
            .zip(&canonical.skin.mesh.positions)
            .map(|(a, b)| a.distance_squared(*b))
            .sum::<f64>()
            / canonical.skin.mesh.positions.len() as f64)
            .sqrt();
        assert!(rms < 2e-3, "skin r.m.s. {rms} m from the canonical's");
        let ground = lowest_hoof(canonical, &canonical.rest_transforms());
        assert!((lowest_hoof(&rested, &rested.rest_transforms()) - ground).abs() < 1e-9);
    }
}
