//! The rest state (§7, "State Extraction"): a morphed horse stood as the canonical stands,
//! keeping its own conformation. State is what a horse changes as it stands and moves: the
//! head, neck, tail and legs take the canonical's orientation in the world (so the legs
//! stand square and plumb, the head is carried straight ahead). Conformation is what it
//! keeps: the topline (lumbar, thoracic and sacral vertebrae, ribs, sternum) and the
//! pelvis keep their own turns, levelled as the canonical's root is; every joint offset,
//! bone, muscle and tissue shape is kept. The hooves are set on the ground and the midline
//! on x = 0; the skin is then morphed from the feature points on those components like
//! any morph (§4). A horse captured with its head turned and a hind leg resting comes out
//! standing square, and symmetric where its conformation is.

use super::ComponentMorph;
use super::skin::{SkinError, SkinRbf};
use crate::model::Canonical;
use glam::{DAffine3, DQuat, DVec3};

/// Whether segment `name` is part of the trunk whose shape is conformation (a vertebra of
/// the back, loins or sacrum, a rib, the sternum, the pelvis): its turn on its parent is
/// kept in the rest state.
pub fn is_conformation(name: &str) -> bool {
    let vertebra = |prefix: char| {
        name.strip_prefix(prefix)
            .is_some_and(|n| !n.is_empty() && n.bytes().all(|b| b.is_ascii_digit()))
    };
    let unsided = name
        .strip_prefix("l_")
        .or_else(|| name.strip_prefix("r_"))
        .unwrap_or(name);
    matches!(name, "sternum" | "pelvis")
        || unsided.starts_with("rib")
        || vertebra('l')
        || vertebra('t')
        || vertebra('s')
}

/// The components of `m` (a morph of `canonical`) in the rest state: the root levelled as
/// the canonical's, the trunk ([`is_conformation`]) with its own turns, every other
/// segment turned as the canonical's in the world; on the ground, the root on the
/// midline. The skin is left as it is (see [`rest_state`]). Segments are matched by index;
/// a model with other segments is returned unchanged.
pub fn rest_components(m: &Canonical, canonical: &Canonical) -> Canonical {
    let n = m.segments.len();
    if canonical.segments.len() != n
        || m.segments
            .iter()
            .zip(&canonical.segments)
            .any(|(a, b)| a.name != b.name)
    {
        return m.clone();
    }
    let rot = |a: &DAffine3| DQuat::from_mat3(&a.matrix3).normalize();
    let mut world: Vec<DAffine3> = Vec::with_capacity(n);
    for (s, c) in m.segments.iter().zip(&canonical.segments) {
        let w = match s.parent {
            Some(p) => {
                let turn = if is_conformation(&s.name) {
                    rot(&s.parent_from_segment)
                } else {
                    rot(&world[p]).inverse() * rot(&c.world_from_segment)
                };
                world[p]
                    * DAffine3::from_rotation_translation(
                        turn.normalize(),
                        s.parent_from_segment.translation,
                    )
            }
            None => DAffine3::from_rotation_translation(
                rot(&c.world_from_segment),
                s.world_from_segment.translation,
            ),
        };
        world.push(w);
    }
    // On the ground where the canonical stands, the root on the midline.
    let lift = m.lowest_hoof(&world) - canonical.lowest_hoof(&canonical.rest_transforms());
    let root_x = world.first().map_or(0.0, |w| w.translation.x);
    let shift = DVec3::new(-root_x, if lift.is_finite() { -lift } else { 0.0 }, 0.0);
    for w in &mut world {
        w.translation += shift;
    }
    let mut out = m.clone();
    out.set_frames(&world);
    out
}

/// The rest state of the morph `m` of `canonical`, skin included, morphed with `rbf`
/// (the interpolants of `canonical`). Markers pinned in the skin morph (`include_markers`)
/// are pinned to their anchors here: the measured points belong to the captured posture.
/// Its components are settled inside its skin as the morph's are
/// ([`crate::model::containment::settle`]).
pub fn rest_state(
    canonical: &Canonical,
    rbf: &SkinRbf,
    m: &ComponentMorph,
) -> Result<Canonical, SkinError> {
    let mut rest = rest_model(canonical, rbf, &m.model)?;
    crate::model::containment::settle(&mut rest);
    Ok(rest)
}

/// [`rest_state`] of a model already morphed (a `morphed.glb` read back): its components
/// stood as the canonical stands, its skin morphed anew from their feature points (its
/// components not yet settled inside it: [`crate::model::containment::settle`]).
pub fn rest_model(
    canonical: &Canonical,
    rbf: &SkinRbf,
    model: &Canonical,
) -> Result<Canonical, SkinError> {
    let model = rest_components(model, canonical);
    let markers = model.markers.iter().map(|k| k.position).collect();
    let mut rest = ComponentMorph {
        model,
        world_from_input: super::fit::Similarity::IDENTITY,
        markers,
        estimated: Vec::new(),
        scale: 1.0,
        scales: Vec::new(),
    };
    super::morph_skin(rbf, &mut rest)?;
    Ok(rest.model)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::anim::pose::{Pose, baked};

    #[test]
    fn the_trunk_is_conformation_the_rest_is_state() {
        for name in ["l6", "t18", "s5", "l_rib12", "r_rib1", "sternum", "pelvis"] {
            assert!(is_conformation(name), "{name}");
        }
        for name in [
            "c1",
            "cd3",
            "skull",
            "mandible",
            "l_scapula",
            "r_hind_p1",
            "s",
            "t",
        ] {
            assert!(!is_conformation(name), "{name}");
        }
    }

    #[test]
    fn a_turned_canonical_comes_back_to_its_own_stance() {
        let c = crate::glb::test_canonical();
        let mut pose = Pose::rest(c);
        pose.turn(c, c.segment("skull").unwrap(), DVec3::Y, 0.6);
        pose.flex(c, c.segment("r_tarsus").unwrap(), -0.4);
        pose.flex(c, c.segment("l_humerus").unwrap(), 0.3);
        let turned = baked(c, &pose.world(c), c.skin.mesh.positions.clone());
        let back = rest_components(&turned, c);
        for (a, b) in back.segments.iter().zip(&c.segments) {
            let d = a
                .world_from_segment
                .translation
                .distance(b.world_from_segment.translation);
            assert!(d < 1e-6, "{} is {d} m off", a.name);
        }
        for (a, b) in back.markers.iter().zip(&c.markers) {
            assert!(a.position.distance(b.position) < 1e-4, "{}", a.id);
        }
    }
}
