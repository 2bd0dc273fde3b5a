//! Checks that a loaded model is one canter can use: every number finite and within a
//! creature's size, every index in range, the hierarchy a tree with parents first, and the
//! counts consistent. A file edited by hand or by another tool fails here with what and
//! where, before any command walks it.

use super::{Anchor, Canonical};
use glam::{DAffine3, DVec3};

/// The farthest any point of a model may be from its origin, metres: a horse is 3 m long,
/// so this leaves room for any frame and flags a vertex pushed 50 m out.
pub const MODEL_REACH_M: f64 = 20.0;

fn point(what: impl Fn() -> String, p: DVec3) -> Result<(), String> {
    if p.is_finite() && p.abs().max_element() <= MODEL_REACH_M {
        Ok(())
    } else {
        Err(format!(
            "{} is at {p:?}: not a point within {MODEL_REACH_M} m",
            what()
        ))
    }
}

fn affine(what: impl Fn() -> String, a: &DAffine3) -> Result<(), String> {
    if !a.matrix3.is_finite() || a.matrix3.determinant().abs() < 1e-12 {
        return Err(format!("{} has a singular or non-finite frame", what()));
    }
    point(what, a.translation)
}

fn index(what: impl Fn() -> String, i: usize, len: usize, of: &str) -> Result<(), String> {
    if i < len {
        Ok(())
    } else {
        Err(format!("{} names {of} {i} of {len}", what()))
    }
}

/// Whether `m` is fit to use; the first problem found, naming the part, otherwise.
pub fn validate(m: &Canonical) -> Result<(), String> {
    let segments = m.segments.len();
    for (i, s) in m.segments.iter().enumerate() {
        let what = || format!("segment {i} `{}`", crate::clip::line(&s.name));
        if let Some(p) = s.parent
            && p >= i
        {
            return Err(format!(
                "{} has parent {p}: parents come before their children (a cycle or a forward reference)",
                what()
            ));
        }
        index(what, s.zone, m.zones.len().max(1), "zone")?;
        affine(what, &s.world_from_segment)?;
        affine(what, &s.parent_from_segment)?;
        point(what, s.tip)?;
        if !s.axis.is_finite() {
            return Err(format!("{} has a non-finite axis", what()));
        }
    }
    for (i, b) in m.bones.iter().enumerate() {
        let what = || format!("bone {i} `{}`", crate::clip::line(&b.name));
        index(what, b.segment, segments, "segment")?;
        if let Some(p) = b
            .mesh
            .positions
            .iter()
            .find(|p| !p.is_finite() || p.abs().max_element() > MODEL_REACH_M)
        {
            return point(what, *p);
        }
    }
    for (i, mu) in m.muscles.iter().enumerate() {
        let what = || format!("muscle {i} `{}`", crate::clip::line(&mu.name));
        if mu.attachments.is_empty() {
            return Err(format!("{} is attached to nothing", what()));
        }
        for a in &mu.attachments {
            index(what, a.segment, segments, "segment")?;
            point(what, a.local)?;
        }
        if let Some(k) = mu.attached_slices.iter().find(|&&k| k >= mu.slices.len()) {
            return Err(format!(
                "{} attaches slice {k} of {}",
                what(),
                mu.slices.len()
            ));
        }
        let sizes = mu.slices.iter().all(|s| {
            s.half_width.is_finite()
                && s.half_thickness.is_finite()
                && s.half_width >= 0.0
                && s.half_thickness >= 0.0
                && s.half_width.max(s.half_thickness) <= MODEL_REACH_M
        });
        if !sizes || !mu.rest_volume.is_finite() {
            return Err(format!("{} has a slice size that is not a length", what()));
        }
    }
    for (i, t) in m.tissues.iter().enumerate() {
        let what = || format!("tissue {i} `{}`", crate::clip::line(&t.name));
        index(what, t.segment, segments, "segment")?;
        point(what, t.center)?;
        let radii = t.radii.is_finite()
            && t.radii.min_element() > 0.0
            && t.radii.max_element() <= MODEL_REACH_M;
        if !radii || !t.rotation.is_finite() {
            return Err(format!("{} has radii {:?}: not lengths", what(), t.radii));
        }
    }
    let skin = &m.skin.mesh;
    let vertices = skin.positions.len();
    if let Some((k, p)) = skin
        .positions
        .iter()
        .enumerate()
        .find(|(_, p)| !p.is_finite() || p.abs().max_element() > MODEL_REACH_M)
    {
        return point(|| format!("skin vertex {k}"), *p);
    }
    if let Some(t) = skin
        .triangles
        .iter()
        .find(|t| t.iter().any(|&v| v as usize >= vertices))
    {
        return Err(format!(
            "a skin triangle {t:?} names a vertex past the {vertices}"
        ));
    }
    if m.skin.zone.len() != vertices {
        return Err(format!(
            "the skin has {vertices} vertices and {} zone labels",
            m.skin.zone.len()
        ));
    }
    if let Some(z) = m
        .skin
        .zone
        .iter()
        .find(|&&z| usize::from(z) >= m.zones.len().max(1))
    {
        return Err(format!("a skin vertex is in zone {z} of {}", m.zones.len()));
    }
    for (i, z) in m.zones.iter().enumerate() {
        if let Some(n) = z.neighbours.iter().find(|&&n| n >= m.zones.len()) {
            return Err(format!("zone {i} has neighbour {n} of {}", m.zones.len()));
        }
    }
    let anchor = |what: &dyn Fn() -> String, a: &Anchor| match *a {
        Anchor::Bone { segment, local } => {
            index(what, segment, segments, "segment")?;
            point(what, local)
        }
        Anchor::Muscle {
            muscle,
            s,
            angle,
            offset,
            residual,
        } => {
            index(what, muscle, m.muscles.len(), "muscle")?;
            if [s, angle, offset].iter().all(|v| v.is_finite()) {
                point(what, residual)
            } else {
                Err(format!("{} has a non-finite muscle anchor", what()))
            }
        }
        Anchor::Tissue { tissue, unit } => {
            index(what, tissue, m.tissues.len(), "tissue")?;
            point(what, unit)
        }
    };
    for (i, f) in m.features.iter().enumerate() {
        let what = || format!("feature {i}");
        // A model without a skin (components only) keeps the canonical's vertex indices.
        if vertices > 0 {
            index(what, f.vertex as usize, vertices, "skin vertex")?;
        }
        anchor(&what, &f.anchor)?;
    }
    for m_ in &m.markers {
        let what = || format!("marker `{}`", crate::clip::line(&m_.id));
        if vertices > 0 {
            index(what, m_.vertex as usize, vertices, "skin vertex")?;
        }
        point(what, m_.position)?;
        anchor(&what, &m_.anchor)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_bundled_horse_is_valid_and_each_kind_of_damage_is_named() {
        let good = crate::glb::test_canonical().clone();
        assert_eq!(validate(&good), Ok(()));
        type Spoil = fn(&mut Canonical);
        let cases: [(Spoil, &str); 6] = [
            (|m| m.skin.mesh.positions[7].x = f64::NAN, "skin vertex 7"),
            (|m| m.skin.mesh.positions[3].y = 53.0, "within 20 m"),
            (|m| m.segments[0].parent = Some(4), "parents come before"),
            (|m| m.bones[0].segment = 9999, "names segment 9999"),
            (|m| m.tissues[0].radii.x = -1.0, "not lengths"),
            (|m| m.markers[0].vertex = u32::MAX, "skin vertex"),
        ];
        for (spoil, want) in cases {
            let mut m = good.clone();
            spoil(&mut m);
            let e = validate(&m).unwrap_err();
            assert!(e.contains(want), "{want}: {e}");
        }
    }
}
