//! Rest-state normalisation (§5.2, §7): a captured horse stands however it stood; before
//! it is animated it is brought to its rest state ([`crate::morph::rest`], the same as a
//! morph's `rest.glb`): every joint at the canonical's angle, its conformation kept
//! (segment lengths, bone, muscle and tissue shapes), on the ground, the skin morphed anew
//! from the components. A head turned or a hind leg resting when the horse was measured
//! does not walk with it.

use crate::model::Canonical;
use crate::morph::skin::{SkinError, SkinRbf};
use glam::DQuat;

/// One joint brought to the canonical's standing angle.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct JointChange {
    /// The distal segment turned.
    pub segment: String,
    /// How far it was turned, degrees (the angle of the turn, about whatever axis).
    pub degrees: f64,
}

/// What normalisation did.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct RestChange {
    /// Every joint turned by more than [`TURNED_DEG`], proximal to distal.
    pub joints: Vec<JointChange>,
    /// The largest turn, degrees.
    pub max_degrees: f64,
    /// How far the body was lowered (negative: raised) to stand on the ground, metres.
    pub lowered_m: f64,
    /// How far the skin was pushed out over the components, at most, millimetres (a
    /// morph's rest skin need not cover them: a tape sheet's fit swells the tissue).
    pub skin_pushed_mm: f64,
}

/// A joint turned by less than this, degrees, is not listed in [`RestChange::joints`].
pub const TURNED_DEG: f64 = 0.1;

/// `model` (a morph of `canonical`, `rbf` the canonical's skin interpolants) in its rest
/// state, ready to animate, and what changed.
pub fn normalise(
    model: &Canonical,
    canonical: &Canonical,
    rbf: &SkinRbf,
) -> Result<(Canonical, RestChange), SkinError> {
    let rested = crate::morph::rest::rest_model(canonical, rbf, model)?;
    let local = |m: &Canonical, i: usize| {
        let s = &m.segments[i];
        let frame = match s.parent {
            Some(_) => &s.parent_from_segment,
            None => &s.world_from_segment,
        };
        DQuat::from_mat3(&frame.matrix3).normalize()
    };
    let joints: Vec<JointChange> = (0..model.segments.len().min(rested.segments.len()))
        .filter_map(|i| {
            let degrees = local(model, i)
                .angle_between(local(&rested, i))
                .to_degrees();
            (degrees > TURNED_DEG).then(|| JointChange {
                segment: model.segments[i].name.clone(),
                degrees,
            })
        })
        .collect();
    let ground = |m: &Canonical| m.lowest_hoof(&m.rest_transforms());
    let lowered = ground(model) - ground(&rested);
    let max_degrees = joints.iter().map(|j| j.degrees).fold(0.0, f64::max);
    Ok((
        rested,
        RestChange {
            joints,
            max_degrees,
            lowered_m: if lowered.is_finite() { lowered } else { 0.0 },
            skin_pushed_mm: 0.0,
        },
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::anim::pose::{Pose, baked};
    use crate::morph::skin::SkinOptions;
    use glam::{DAffine3, DVec3};

    #[test]
    fn a_horse_standing_otherwise_is_brought_back_to_the_canonical_stance() {
        let canonical = crate::glb::test_canonical();
        let rbf = SkinRbf::new(canonical, SkinOptions::paper(canonical)).unwrap();
        let weights = crate::anim::weights::test_weights();
        // The canonical camped under in front, a hind fetlock flexed, the head turned
        // (which the walk would otherwise carry along), lifted off the ground.
        let mut pose = Pose::rest(canonical);
        pose.flex(canonical, canonical.segment("l_humerus").unwrap(), 0.15);
        pose.flex(canonical, canonical.segment("r_hind_p1").unwrap(), -0.2);
        pose.turn(
            canonical,
            canonical.segment("skull").unwrap(),
            DVec3::Y,
            0.5,
        );
        pose.body = DAffine3::from_translation(DVec3::new(0.0, 0.05, 0.0));
        let world = pose.world(canonical);
        let shapes = canonical.muscle_shapes(&world);
        let skin = weights.deform(canonical, &world, &shapes);
        let captured = baked(canonical, &world, skin);

        let (rested, change) = normalise(&captured, canonical, &rbf).unwrap();
        let turned: Vec<&str> = change.joints.iter().map(|j| j.segment.as_str()).collect();
        for s in ["l_humerus", "r_hind_p1", "skull"] {
            assert!(turned.contains(&s), "{s} not turned back: {turned:?}");
        }
        let skull = change.joints.iter().find(|j| j.segment == "skull").unwrap();
        assert!(
            (skull.degrees - 0.5f64.to_degrees()).abs() < 0.5,
            "{skull:?}"
        );
        assert!((change.lowered_m - 0.05).abs() < 1e-3, "{change:?}");
        for (a, b) in rested.segments.iter().zip(&canonical.segments) {
            let d = a
                .world_from_segment
                .translation
                .distance(b.world_from_segment.translation);
            assert!(d < 1e-6, "{} is {d} m from the canonical's", a.name);
        }
        // The canonical's own components give back its own skin.
        let worst = rested
            .skin
            .mesh
            .positions
            .iter()
            .zip(&canonical.skin.mesh.positions)
            .map(|(a, b)| a.distance(*b))
            .fold(0.0, f64::max);
        assert!(worst < 1e-4, "skin up to {worst} m from the canonical's");
    }
}
