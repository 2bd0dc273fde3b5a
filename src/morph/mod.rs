//! Morphing the internal components (§3): from a target's 89 markers (or its tape
//! measurements, through markers estimated from them) to a morphed segment hierarchy,
//! bones, muscles and tissue, inside out.

pub mod fit;
pub mod posture;
pub mod rules;

pub use rules::{MorphRules, ScaleRule};
pub mod align;
pub mod components;
pub mod hierarchy;
pub mod limbs;
pub mod rest;
pub mod set_shape;
pub mod sheet_fit;
pub mod skin;
pub mod skin_quality;
pub mod skin_relax;
pub mod tape;
pub mod unpose;

pub use components::AppliedScale;

use crate::model::Canonical;
use glam::DVec3;

/// Why a morph cannot run.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum MorphError {
    /// Not enough markers to place the animal: take at least these.
    #[error(
        "too few markers to morph: {taken} taken; the morph needs at least {need}, and these: {missing:?}"
    )]
    TooFewMarkers {
        /// How many were taken.
        taken: usize,
        /// How many it needs.
        need: usize,
        /// Ids it cannot do without.
        missing: Vec<String>,
    },
    /// Not enough measurements to size the animal.
    #[error("too few measurements to morph: give at least one of {missing:?}")]
    TooFewMeasurements {
        /// What is needed.
        missing: Vec<String>,
    },
    /// The markers are degenerate (all at one point, or on a line).
    #[error("the markers are degenerate (coincident or collinear); check the unit and the data")]
    Degenerate,
    /// The markers lie on a line or a plane, or are a mirror image of a horse.
    #[error(transparent)]
    Shape(#[from] set_shape::SetShape),
}

/// The result of the component morph.
#[derive(Clone, Debug)]
pub struct ComponentMorph {
    /// The morphed model (no skin yet: that is the skin morph's job).
    pub model: Canonical,
    /// Digitizer frame to world frame (rigid).
    pub world_from_input: fit::Similarity,
    /// The target's markers in the world frame, protocol order (estimated ones included).
    pub markers: Vec<DVec3>,
    /// Ids of markers that were estimated.
    pub estimated: Vec<String>,
    /// Overall scale of the target relative to the canonical.
    pub scale: f64,
    /// The conformational scale values applied.
    pub scales: Vec<AppliedScale>,
}

impl ComponentMorph {
    /// Root mean square distance, metres, of the model's marker vertices from the target's
    /// markers (after [`morph_skin`], how well the skin passes through them).
    pub fn marker_rms(&self) -> f64 {
        let n = self.model.markers.len().min(self.markers.len()).max(1) as f64;
        let sum: f64 = self
            .model
            .markers
            .iter()
            .zip(&self.markers)
            .map(|(k, p)| k.position.distance_squared(*p))
            .sum();
        (sum / n).sqrt()
    }
}

/// Markers the morph cannot do without, one of each group: a fore and a hind hoof (ground
/// and heading), a tuber coxae and the tail base (root frame, §3.2). A missing twin is
/// estimated from the one taken, so half a horse, one side digitized, already morphs.
pub const REQUIRED: [&[&str]; 4] = [
    &["l_fore_toe", "r_fore_toe"],
    &["l_hind_toe", "r_hind_toe"],
    &["l_tuber_coxae", "r_tuber_coxae"],
    &["tail_base"],
];

/// Morphs `canonical`'s components to a target given by its markers (digitizer frame,
/// metres, protocol order; `None` for markers not taken).
pub fn from_markers(
    canonical: &Canonical,
    target: &[Option<DVec3>],
) -> Result<ComponentMorph, MorphError> {
    let ids = crate::protocol::markers();
    let taken = target.iter().filter(|p| p.is_some()).count();
    let has =
        |id: &&str| align::index(id).is_some_and(|i| target.get(i).copied().flatten().is_some());
    let missing: Vec<String> = REQUIRED
        .iter()
        .filter(|group| !group.iter().any(has))
        .map(|group| group.join(" or "))
        .collect();
    const NEED: usize = 12;
    if taken < NEED || !missing.is_empty() || target.len() != ids.len() {
        return Err(MorphError::TooFewMarkers {
            taken,
            need: NEED,
            missing,
        });
    }
    let canon: Vec<DVec3> = canonical.markers.iter().map(|m| m.position).collect();
    if let Some(shape) = set_shape::check(&canon, target) {
        return Err(shape.into());
    }
    let e = align::estimate(&canon, target).ok_or(MorphError::Degenerate)?;
    let world = align::world_frame(&canon, &e.markers).ok_or(MorphError::Degenerate)?;
    let aligned: Vec<DVec3> = e.markers.iter().map(|p| world.apply(*p)).collect();
    let measured: Vec<bool> = target.iter().map(Option::is_some).collect();
    let mut m = place_components(canonical, &canon, aligned, &measured, &e.rough, &[])?;
    m.world_from_input = world;
    m.estimated = e.estimated;
    Ok(m)
}

/// Morphs to markers already in the world frame (`None` where not taken): missing ones are
/// estimated, and no alignment is done. The leave-one-out report uses it to keep one
/// frame for every morph.
pub fn from_aligned(
    canonical: &Canonical,
    target: &[Option<DVec3>],
) -> Result<ComponentMorph, MorphError> {
    let canon: Vec<DVec3> = canonical.markers.iter().map(|m| m.position).collect();
    if target.len() != canon.len() {
        return Err(MorphError::Degenerate);
    }
    let e = align::estimate(&canon, target).ok_or(MorphError::Degenerate)?;
    let measured: Vec<bool> = target.iter().map(Option::is_some).collect();
    let mut m = place_components(canonical, &canon, e.markers, &measured, &e.rough, &[])?;
    m.estimated = e.estimated;
    Ok(m)
}

/// Morphs the skin of `m` (a component morph of `canonical`) with the zone interpolants
/// `rbf` (§4), mended where it tears ([`skin_relax`]): the model gets the morphed skin, and
/// its marker vertices their places on it. Returns what the mend did and found.
pub fn morph_skin(
    rbf: &skin::SkinRbf,
    m: &mut ComponentMorph,
) -> Result<skin_relax::Mended, skin::SkinError> {
    let mut positions = rbf.morph(&skin::Targets::of(&m.model, &m.markers))?;
    let mended = rbf.mend(&mut positions);
    put_skin(rbf, m, positions);
    Ok(mended)
}

/// [`morph_skin`] without the mend: the skin as the zone interpolants give it (the sheet
/// fit's stations measure a part of it, [`sheet_fit::Stations`]).
pub fn interpolate_skin(
    rbf: &skin::SkinRbf,
    m: &mut ComponentMorph,
) -> Result<(), skin::SkinError> {
    let positions = rbf.morph(&skin::Targets::of(&m.model, &m.markers))?;
    put_skin(rbf, m, positions);
    Ok(())
}

/// Gives `m` the skin at `positions` (the canonical's vertex order) and its marker
/// vertices their places on it.
fn put_skin(rbf: &skin::SkinRbf, m: &mut ComponentMorph, positions: Vec<DVec3>) {
    for k in &mut m.model.markers {
        if let Some(p) = positions.get(k.vertex as usize) {
            k.position = *p;
        }
    }
    m.model.skin = skin::skin_mesh(rbf.canonical_skin(), positions);
}

/// At most this many more passes of the component morph place the rough estimates.
const ROUGH_PASSES: usize = 4;

/// The rough estimates have settled when a pass moves none by more than this (canonical
/// metres, scaled with the animal).
const SETTLED: f64 = 0.003;

/// The component morph on a complete marker set already in the world frame; the limbs
/// are then turned to fit the `measured` markers ([`limbs::fit_limbs`]). The `rough`
/// estimates know nothing of the posture, while the components posed from the measured
/// markers do: they are placed where those components carry them, and the morph runs
/// again, until they settle ([`SETTLED`], at most [`ROUGH_PASSES`] more passes). The
/// conformational scales measured on the markers are multiplied by `factors`.
fn place_components(
    canonical: &Canonical,
    canon: &[DVec3],
    mut aligned: Vec<DVec3>,
    measured: &[bool],
    rough: &[usize],
    factors: &[RuleFactor],
) -> Result<ComponentMorph, MorphError> {
    let mut placed = place_once(canonical, canon, &aligned, measured, factors);
    let passes = if rough.is_empty() { 0 } else { ROUGH_PASSES };
    for _ in 0..passes {
        // The placed model's markers ride on its posed components already.
        let mut moved = 0.0f64;
        for &i in rough {
            if let (Some(p), Some(k)) = (aligned.get_mut(i), placed.0.markers.get(i)) {
                moved = moved.max(k.position.distance(*p));
                *p = k.position;
            }
        }
        placed = place_once(canonical, canon, &aligned, measured, factors);
        if moved < SETTLED * placed.1 {
            break;
        }
    }
    let (model, overall, scales) = placed;
    Ok(ComponentMorph {
        model,
        world_from_input: fit::Similarity::IDENTITY,
        markers: aligned,
        estimated: Vec::new(),
        scale: overall,
        scales,
    })
}

/// One pass of the component morph: the hierarchy placed, the components scaled, the
/// limbs fitted; where that finds the animal posed ([`unpose::is_posed`]), the same again
/// on the markers unposed by the posture found ([`unpose`]), posed back and fitted, up to
/// [`UNPOSE_PASSES`] times while the measured markers fit better. Returns the model, the
/// overall scale and the applied scales.
fn place_once(
    canonical: &Canonical,
    canon: &[DVec3],
    aligned: &[DVec3],
    measured: &[bool],
    factors: &[RuleFactor],
) -> (Canonical, f64, Vec<AppliedScale>) {
    let first = shape_and_fit(canonical, canon, aligned, measured, None, factors);
    // Nothing measured (a tape sheet): the limbs are not fitted, so no posture was found.
    if !measured.iter().any(|&m| m) || !unpose::is_posed(&first.0, canonical) {
        return first;
    }
    // Where the first fit's posture is off (a conformation read as a turn), unposing by
    // it can place the joints worse: a pass that fits the measured markers worse is
    // dropped, and ends the passes.
    let cost = |m: &Canonical| limbs::marker_cost(m, canonical, aligned, measured);
    let mut best = first;
    let mut was = cost(&best.0);
    for _ in 0..UNPOSE_PASSES {
        let standing = unpose::unposed_markers(&best.0, canonical, aligned);
        let again = shape_and_fit(
            canonical,
            canon,
            &standing,
            measured,
            Some((&best.0, aligned)),
            factors,
        );
        let now = cost(&again.0);
        if now > was {
            break;
        }
        (best, was) = (again, now);
    }
    best
}

/// At most this many passes of the component morph on markers unposed by the posture the
/// pass before found.
const UNPOSE_PASSES: usize = 3;

/// A limb segment's length is rebuilt when the limb fit asks for a stretch off 1 by more
/// than this.
const RESTRETCH: f64 = 0.01;

/// The limbs rebuilt at the lengths their markers ask for are kept when they cut the
/// measured markers' cost to this share or less: a smaller gain is a length read from
/// the noise and the conformation's misfit (kept at any gain, the rest state of a posed
/// horse tore 5 edges in a walk frame where it tore 2).
const RESTRETCH_GAIN: f64 = 0.8;

/// The hierarchy placed on `shape_from`, the components scaled; then, given `pose`, turned
/// into that model's posture; then the limbs fitted to the target markers (`shape_from`,
/// or `pose`'s markers where given). Each rule named in `factors` scales by that much more
/// than its markers say.
fn shape_and_fit(
    canonical: &Canonical,
    canon: &[DVec3],
    shape_from: &[DVec3],
    measured: &[bool],
    pose: Option<(&Canonical, &[DVec3])>,
    factors: &[RuleFactor],
) -> (Canonical, f64, Vec<AppliedScale>) {
    let placement = hierarchy::place(canonical, canon, shape_from);
    let dist = |pair: &[String; 2], pts: &[DVec3]| {
        let (a, b) = (align::index(&pair[0])?, align::index(&pair[1])?);
        Some(pts[a].distance(pts[b]))
    };
    let mut scales = components::rule_scales(canonical, placement.overall, &|pair| {
        Some((dist(pair, shape_from)?, dist(pair, canon)?))
    });
    for f in factors {
        for s in scales.iter_mut().filter(|s| s.name == f.rule) {
            s.ratio *= f.factor;
            s.net *= f.factor;
        }
    }
    let build = |placement: &hierarchy::Placement| {
        let model = components::morphed_model(canonical, placement, &scales);
        match pose {
            Some((posed, _)) => unpose::posed_like(&model, posed),
            None => model,
        }
    };
    let target = pose.map_or(shape_from, |(_, target)| target);
    let mut model = build(&placement);
    let stretch = limbs::limb_stretches(&model, canonical, target, measured);
    limbs::fit_limbs(&mut model, canonical, target, measured);
    // The limbs' markers ask for other segment lengths than the hierarchy measured (a
    // flexed joint's rules average two turns): the components are built again at those
    // lengths and the limbs turned again, kept where they fit the measured markers clearly
    // better ([`RESTRETCH_GAIN`]; a length can also buy a fit that gives up a marker: a
    // hock flexed 70° once put its fetlock 9 cm off).
    if stretch.iter().any(|f| (f - 1.0).abs() > RESTRETCH) {
        let mut stretched = build(&placement.stretched(canonical, &stretch));
        limbs::fit_limbs(&mut stretched, canonical, target, measured);
        let cost = |m: &Canonical| limbs::marker_cost(m, canonical, target, measured);
        if cost(&stretched) < RESTRETCH_GAIN * cost(&model) {
            model = stretched;
        }
    }
    (model, placement.overall, scales)
}

/// Morphs `canonical`'s components to a target given by tape measurements (metres, tape
/// protocol order; `None` where not taken): markers are estimated from the measurements,
/// then placed like digitized ones.
pub fn from_tape(
    canonical: &Canonical,
    measurements: &[Option<f64>],
) -> Result<ComponentMorph, MorphError> {
    from_tape_scaled(canonical, measurements, &[])
}

/// A conformational scale rule (morph.toml) taken `factor` times what its markers measure:
/// how the sheet fit ([`sheet_fit`]) meets a girth that no marker distance sets.
#[derive(Clone, Debug, PartialEq)]
pub struct RuleFactor {
    /// The rule's name (morph.toml `[[scale]] name`).
    pub rule: String,
    /// The factor on its measured ratio.
    pub factor: f64,
}

/// [`from_tape`] with the conformational scales of `factors` multiplied in.
pub fn from_tape_scaled(
    canonical: &Canonical,
    measurements: &[Option<f64>],
    factors: &[RuleFactor],
) -> Result<ComponentMorph, MorphError> {
    let markers = tape::estimate_markers(canonical, measurements).ok_or_else(|| {
        MorphError::TooFewMeasurements {
            missing: vec!["withers_height (or croup_height, or body_length)".to_string()],
        }
    })?;
    // The estimated markers are already in the world frame (heights are heights above the
    // ground): no alignment, which would move them by the hooves' fit.
    let canon: Vec<DVec3> = canonical.markers.iter().map(|m| m.position).collect();
    let mut m = place_components(canonical, &canon, markers, &[], &[], factors)?;
    m.estimated = crate::protocol::markers()
        .iter()
        .map(|k| k.id.clone())
        .collect();
    Ok(m)
}
