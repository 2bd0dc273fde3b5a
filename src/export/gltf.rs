//! glTF 2.0 / GLB for stock viewers (Blender, three.js, game engines): the model with
//! every layer ([`crate::glb`]'s layout: the skin with normals, bones on the segment
//! nodes, muscles and tissue as their own meshes, markers as named nodes) and, for an
//! animation, the walk as one glTF animation.
//!
//! How the walk is stored, and why: the segments are nodes, so their motion is node
//! rotation and translation keys, which every viewer plays and which carry the rigid
//! bones, tissue and the muscles that ride one segment. The skin deforms by the zone
//! interpolation (§4, §5.2), which no viewer implements; linear blend skinning alone would
//! bring back the rigid-attachment artefacts the interpolation avoids. So the skin is
//! skinned to the segments with weights fitted to the stride ([`crate::geometry::skinning`])
//! and every frame of one stride is a morph target of what the blend misses, stored
//! sparse (vertices within [`crate::glb::POSITION_TOLERANCE`] left out) and quantized; the
//! morph weights are keyed one-hot and further cycles reuse the targets. A viewer thus
//! plays canter's walk within that tolerance, in about a quarter of the file that one
//! dense target per frame needs. The body's forward travel is a translation key on the
//! model's top node.

use crate::anim::SkinWeights;
use crate::anim::rest::RestChange;
use crate::anim::walk::{FootSlip, Walk, WalkError, foot_slip};
use crate::geometry::cover::{CoverOptions, cover_from};
use crate::glb::Clip;
use crate::model::Canonical;
use crate::morph::skin::{SkinError, SkinOptions, SkinRbf};
use glam::{DAffine3, DVec3};
use rayon::prelude::*;
use std::time::Instant;

/// Why a model cannot be animated.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum AnimateError {
    /// The model has no skin (a component morph only).
    #[error("the model has no skin to animate")]
    NoSkin,
    /// The skin interpolants cannot be built.
    #[error(transparent)]
    Skin(#[from] SkinError),
    /// The model lacks a segment the walk needs.
    #[error(transparent)]
    Walk(#[from] WalkError),
    /// The GLB cannot be encoded.
    #[error(transparent)]
    Glb(#[from] crate::glb::GlbError),
}

/// What an animation run measured, printed by `canter animate --json`.
#[derive(Clone, Debug, serde::Serialize)]
pub struct AnimationSummary {
    /// Gait name.
    pub gait: String,
    /// Frames written (keys), the closing frame of the loop included.
    pub frames: usize,
    /// Frames in one stride (= morph targets).
    pub frames_per_stride: usize,
    /// Stride cycles.
    pub cycles: u32,
    /// Frames per second.
    pub fps: f64,
    /// Stride time, seconds.
    pub stride_s: f64,
    /// Distance covered per stride, metres.
    pub stride_m: f64,
    /// Median time to pose the skin for one frame (weights × feature motion, the mend
    /// where a bend squashes it, the push over the components and the mend around it), ms.
    pub ms_per_frame: f64,
    /// Time to factorise the zones and compute the weight rows, once per model, seconds.
    pub weights_s: f64,
    /// Memory of the weight rows, megabytes.
    pub weights_mb: f64,
    /// Largest slide of a stance hoof from where it landed, mm (`foot_slip.max_mm`, the
    /// headline figure).
    pub foot_slip_mm: f64,
    /// The slip in full.
    pub foot_slip: FootSlip,
    /// Rise and fall of the withers marker over a stride (highest minus lowest), mm, and
    /// how many times it rises (reference §5.2: twice, by about 2–4 cm).
    pub withers_range_mm: f64,
    /// Rises of the withers per stride.
    pub withers_rises: usize,
    /// Rise and fall of the poll marker over a stride, mm (the nods: 5–10 cm).
    pub poll_range_mm: f64,
    /// Rest-state normalisation before the walk (none when skipped).
    pub rest: Option<RestChange>,
    /// The worst frame of the stride for the skin: torn edges and new folds against the
    /// model's own rest skin (`morph::skin_quality`), and which frame.
    pub skin_quality: WorstFrame,
    /// The frame of the stride where a component reaches farthest outside the skin
    /// ([`crate::model::containment`]).
    pub components_outside_mm: OutsideFrame,
    /// The same from the skin's side: how deep a skin vertex on the outer envelope dips
    /// into a component, where the skin creases across one between its vertices (the inner
    /// thigh sweeping through the belly tissue as a hind leg swings).
    pub skin_into_components_mm: OutsideFrame,
}

/// The frame of a stride whose components reach farthest through the skin.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct OutsideFrame {
    /// Largest distance of a bone, muscle or tissue vertex outside the posed skin, mm.
    pub max: f64,
    /// Frame of the stride.
    pub frame: usize,
    /// The component (`bone …`, `muscle …`, `tissue …`).
    pub component: String,
    /// Component vertices beyond the 5 mm limit, summed over the stride's frames.
    pub vertices_beyond_limit: usize,
    /// Every component that reaches beyond the limit in some frame: how far at most and
    /// in which frame, farthest first.
    pub beyond_limit: Vec<ComponentFrame>,
}

impl OutsideFrame {
    /// Takes in frame `k`'s measure.
    fn add(&mut self, k: usize, o: crate::model::containment::ComponentsOutside) {
        self.vertices_beyond_limit += o.vertices_beyond_limit;
        for r in &o.beyond_limit {
            match self
                .beyond_limit
                .iter_mut()
                .find(|c| c.component == r.component)
            {
                Some(c) if c.max_mm >= r.max_mm => {}
                Some(c) => {
                    c.max_mm = r.max_mm;
                    c.frame = k;
                }
                None => self.beyond_limit.push(ComponentFrame {
                    component: r.component.clone(),
                    max_mm: r.max_mm,
                    frame: k,
                }),
            }
        }
        if o.max_mm > self.max || k == 0 {
            self.max = o.max_mm;
            self.frame = k;
            self.component = o.component;
        }
    }
}

/// How far one component reaches outside the skin over a stride.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct ComponentFrame {
    /// The component (`bone …`, `muscle …`, `tissue …`).
    pub component: String,
    /// Its largest distance outside, millimetres.
    pub max_mm: f64,
    /// The frame of the stride where it reaches that.
    pub frame: usize,
}

/// The frame of a stride whose skin is least whole.
#[derive(Clone, Copy, Debug, Default, serde::Serialize)]
pub struct WorstFrame {
    /// Frame of the stride (0 = left hind contact).
    pub frame: usize,
    /// Its torn edges.
    pub torn_edges: usize,
    /// Its new folds.
    pub new_folds: usize,
    /// Its largest edge ratio.
    pub max_edge_ratio: f64,
}

/// An animated model ready to encode.
#[derive(Clone, Debug)]
pub struct Animation {
    /// The clip (keys, targets).
    pub clip: Clip,
    /// What was measured.
    pub summary: AnimationSummary,
    /// The walk's frames (poses and hooves), one per key.
    pub frames: Vec<crate::anim::walk::WalkFrame>,
}

impl Animation {
    /// `model` as it stands in key `k`, in the world (for rendering a frame).
    pub fn frame_model(&self, model: &Canonical, k: usize) -> Option<Canonical> {
        let f = self.frames.get(k)?;
        let t = self.clip.target_of_key.get(k)?;
        let shift = *self.clip.travel.get(k)?;
        let skin = self.clip.skin.get(*t)?.iter().map(|p| *p + shift).collect();
        Some(crate::anim::baked(model, &f.pose.world(model), skin))
    }
}

/// Skin dipping deeper than this into a component is not pushed out, metres: where the
/// inner thigh sweeps through the belly tissue a push along its normal only tears it.
const DIP_PUSH_M: f64 = 0.01;

/// How far under the skin soft tissue gives way where the skin comes into it, metres.
const TISSUE_UNDER_M: f64 = 0.001;

/// Skin vertices this near a component in a frame keep their exact place in the file,
/// metres: the file's leave-out tolerance and then some.
const CLOSE_M: f64 = 3e-3;

/// Segments a skin vertex's joint weights are chosen from: those with the largest shares
/// of its motion.
const CANDIDATES: usize = 6;

/// Median of `v` (empty: 0).
fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied().unwrap_or(0.0)
}

/// `model` brought to its rest state (§5.2, §7: `canonical`'s standing pose with the
/// model's own conformation, as a morph's `rest.glb`), ready to animate, and what changed.
pub fn normalised(
    model: &Canonical,
    canonical: &Canonical,
) -> Result<(Canonical, RestChange), AnimateError> {
    if model.skin.mesh.positions.is_empty() {
        return Err(AnimateError::NoSkin);
    }
    let rbf = SkinRbf::new(canonical, SkinOptions::morph(canonical))?;
    let (mut rested, mut change) = crate::anim::rest::normalise(model, canonical, &rbf)?;
    // The walk pushes each frame's skin out only as far as a pose brings the components
    // through; where they stand through at rest (the ribs of a tape pony read from an
    // older morphed.glb, 15 mm), they are settled first.
    change.skin_pushed_mm = crate::model::containment::settle(&mut rested).skin_pushed_mm;
    Ok((rested, change))
}

/// Walks `model` for `cycles` strides at `fps` (§5.2): poses from [`Walk`], the skin from
/// precomputed weights with `options`, the muscles reshaped (volume kept) in every frame.
/// The model walks from the pose it stands in: normalise it first ([`normalised`]).
pub fn walk(
    model: &Canonical,
    options: SkinOptions,
    cycles: u32,
    fps: f64,
) -> Result<Animation, AnimateError> {
    if model.skin.mesh.positions.is_empty() {
        return Err(AnimateError::NoSkin);
    }
    let t0 = Instant::now();
    let weights = SkinWeights::new(model, options)?;
    let weights_s = t0.elapsed().as_secs_f64();
    let gait = Walk::new(model)?;
    let cycles = cycles.max(1);
    let frames = gait.frames(model, cycles, fps);
    let per = gait.frames_per_stride(fps);
    let stride = frames
        .get(per)
        .zip(frames.first())
        .map_or(DVec3::ZERO, |(b, a)| {
            b.pose.body.translation - a.pose.body.translation
        });
    let travel = |k: usize| stride * (k as f64 / per as f64);
    let mut clip = Clip {
        name: "walk".into(),
        ..Clip::default()
    };
    let mut deform_ms = Vec::with_capacity(per);
    // Each posed frame is mended where a bend squashes it (`morph::skin_relax`), against
    // the model's own rest skin, and judged by it.
    let check = crate::morph::skin_quality::SkinCheck::new(&model.skin.mesh);
    let relax = crate::morph::skin_relax::SkinRelax::new(&model.skin.mesh);
    let mut qualities = Vec::with_capacity(per);
    let mut outside = OutsideFrame::default();
    let mut inside = OutsideFrame::default();
    let neighbours = model.skin.mesh.vertex_neighbours();
    let names = crate::model::containment::ComponentNames::of(model);
    // The frame's components in the order they are listed: bones, tissue, muscles.
    let (bones_end, tissues_end) = (model.bones.len(), model.bones.len() + model.tissues.len());
    for (k, f) in frames.iter().enumerate() {
        let world = f.pose.world(model);
        let lift = DAffine3::from_translation(-travel(k));
        clip.times.push(f.time as f32);
        clip.travel.push(travel(k));
        clip.target_of_key.push(k % per);
        clip.segments.push(
            model
                .segments
                .iter()
                .enumerate()
                .map(|(i, s)| {
                    let turn = DAffine3::from_quat(f.pose.rotations[i]);
                    if s.parent.is_none() {
                        lift * f.pose.body * s.parent_from_segment * turn
                    } else {
                        s.parent_from_segment * turn
                    }
                })
                .collect(),
        );
        if k < per {
            let shapes = model.muscle_shapes(&world);
            let start = Instant::now();
            let mut skin = weights.deform(model, &world, &shapes);
            let mended = relax.mend(&check, &mut skin, &[]);
            // Every firm component as posed (bones, the muscles reshaped for the pose). Not
            // only those near the skin at rest: every vertex is looked at.
            let bones = model.bone_meshes_at(&world);
            let options = CoverOptions::default();
            let envelope = crate::geometry::side::SurfaceSide::new(&crate::geometry::TriMesh::new(
                skin.clone(),
                model.skin.mesh.triangles.clone(),
            ));
            // A muscle's face that stands out where the skin is concave over it gives way
            // to the skin (`cover::draw_in`); the bones push the skin out.
            let mut muscles: Vec<crate::geometry::TriMesh> =
                shapes.iter().map(|s| s.mesh()).collect();
            muscles.par_iter_mut().for_each(|m| {
                crate::geometry::cover::draw_in(
                    &envelope,
                    m,
                    options.margin,
                    options.reach,
                    crate::model::containment::SURFACE_POINT_SPACING_M,
                );
            });
            let firm: Vec<&crate::geometry::TriMesh> = bones.iter().chain(&muscles).collect();
            // Where the skin creases into one between its vertices, the points on it
            // nearest the skin vertices in it.
            let dips: Vec<DVec3> = crate::model::containment::skin_dips(
                &skin,
                &firm,
                options.margin,
                crate::model::containment::DIP_REACH_M,
            )
            .into_iter()
            .filter(|d| d.depth < DIP_PUSH_M && envelope.exposed(d.vertex as usize))
            .map(|d| d.point)
            .collect();
            // Where they reach through it (the front of a flexed fetlock, the point of
            // the elbow), the skin is pushed out over them, then mended around what was
            // pushed with the pushed vertices held.
            // Their surfaces between their vertices too, where near enough to the skin
            // to matter (`containment::surface_points_near`), each a part of points.
            let between: Vec<crate::geometry::TriMesh> = firm
                .par_iter()
                .map(|m| {
                    let near = crate::model::containment::surface_points_near(
                        &envelope,
                        m,
                        options.margin,
                    );
                    crate::geometry::TriMesh::points(near)
                })
                .collect();
            let points: Vec<&[DVec3]> = firm
                .iter()
                .copied()
                .chain(&between)
                .map(|m| &m.positions[..])
                .chain([&dips[..]])
                .collect();
            let covered = cover_from(&envelope, &neighbours, &mut skin, &points, options);
            // Judged again only when something moved, and mended again only when the
            // push left it less whole than the mend had.
            let pushed = (covered.vertices_moved > 0).then(|| check.of(&skin));
            let quality = match pushed {
                None => mended.quality,
                Some(q)
                    if q.torn_edges <= mended.quality.torn_edges
                        && q.new_folds <= mended.quality.new_folds =>
                {
                    q
                }
                Some(_) => {
                    let mut held = vec![false; skin.len()];
                    for &v in &covered.seeds {
                        held[v as usize] = true;
                    }
                    relax.mend(&check, &mut skin, &held).quality
                }
            };
            deform_ms.push(start.elapsed().as_secs_f64() * 1e3);
            let written = crate::geometry::side::SurfaceSide::new(&crate::geometry::TriMesh::new(
                skin.clone(),
                model.skin.mesh.triangles.clone(),
            ));
            // The soft tissue gives way to the skin as it is written: where the stifle
            // swings forward the skin over it follows the patella 6-7 cm into the belly's
            // mass, and no push of the skin along its normal gets it out without tearing.
            // Each with its faces' points near the skin, which the cut measured last.
            let (tissues, tissue_between): (Vec<_>, Vec<_>) = model
                .tissues
                .par_iter()
                .map(|t| {
                    let w = world.get(t.segment).copied().unwrap_or(DAffine3::IDENTITY);
                    let under = crate::model::containment::tissue_under(
                        &written,
                        t,
                        &w,
                        TISSUE_UNDER_M,
                        crate::model::SOFT_TISSUE_MESH,
                    );
                    (under.mesh, crate::geometry::TriMesh::points(under.near))
                })
                .unzip();
            let components: Vec<crate::geometry::TriMesh> =
                bones.into_iter().chain(tissues).chain(muscles).collect();
            // The components' surfaces between their vertices too, under their names.
            let between_names = names
                .bones
                .iter()
                .chain(&names.muscles)
                .chain(&names.tissues);
            let parts: Vec<(&str, &crate::geometry::TriMesh)> = (names.bones.iter())
                .chain(&names.tissues)
                .chain(&names.muscles)
                .zip(&components)
                .chain(between_names.zip(between.iter().chain(&tissue_between)))
                .map(|(n, m)| (n.as_str(), m))
                .collect();
            // How far the components reach through the skin as it is written, both ways.
            qualities.push(quality);
            outside.add(k, crate::model::containment::outside_of(&written, &parts));
            inside.add(k, crate::model::containment::skin_inside(&written, &parts));
            // Where the file may leave a little of the skin's motion to the blend, it
            // must not sink it onto what it covers (1 mm under it, `cover`).
            clip.skin_close
                .push(crate::model::containment::skin_close_to(
                    &skin,
                    &components,
                    CLOSE_M,
                ));
            let shift = travel(k);
            clip.skin.push(skin.iter().map(|p| *p - shift).collect());
            clip.tissues.push(
                components[bones_end..tissues_end]
                    .iter()
                    .map(|m| m.positions.iter().map(|p| *p - shift).collect())
                    .collect(),
            );
            clip.muscles.push(
                components[tissues_end..]
                    .iter()
                    .map(|m| m.positions.iter().map(|p| *p - shift).collect())
                    .collect(),
            );
        }
        let target = &clip.skin[k % per];
        clip.markers.push(
            model
                .markers
                .iter()
                .map(|m| target.get(m.vertex as usize).copied().unwrap_or(m.position))
                .collect(),
        );
    }
    // The file carries the skin by joint weights fitted to this stride (each frame's
    // morph target holds only what the blend misses).
    let motions = Clip::motions(model, &clip.target_globals(model));
    let candidates: Vec<Vec<(u16, f64)>> = weights
        .segment_shares(model)
        .into_iter()
        .map(|row| {
            row.into_iter()
                .filter(|s| s.1 > 0.0)
                .take(CANDIDATES)
                .collect()
        })
        .collect();
    clip.skin_binding = crate::geometry::skinning::fit(
        &model.skin.mesh.positions,
        &candidates,
        &motions,
        &clip.skin,
    );
    for o in [&mut outside, &mut inside] {
        o.beyond_limit.sort_by(|a, b| b.max_mm.total_cmp(&a.max_mm));
    }
    let slip = foot_slip(&frames);
    // Heights of a marker over the first stride (morph-target frames).
    let heights = |id: &str| -> Vec<f64> {
        let Some(m) = model.markers.iter().find(|m| m.id == id) else {
            return Vec::new();
        };
        clip.skin
            .iter()
            .filter_map(|t| t.get(m.vertex as usize).map(|p| p.y))
            .collect()
    };
    let range = |v: &[f64]| {
        let hi = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let lo = v.iter().copied().fold(f64::INFINITY, f64::min);
        if v.is_empty() { 0.0 } else { (hi - lo) * 1e3 }
    };
    let withers = heights("withers");
    let n = withers.len();
    let rises = (0..n)
        .filter(|&i| withers[i] > withers[(i + n - 1) % n] && withers[i] >= withers[(i + 1) % n])
        .count();
    let skin_quality = qualities
        .iter()
        .enumerate()
        .map(|(frame, q)| WorstFrame {
            frame,
            torn_edges: q.torn_edges,
            new_folds: q.new_folds,
            max_edge_ratio: q.max_edge_ratio,
        })
        .max_by_key(|w| (w.torn_edges + w.new_folds, std::cmp::Reverse(w.frame)))
        .unwrap_or_default();
    let summary = AnimationSummary {
        gait: "walk".into(),
        frames: frames.len(),
        frames_per_stride: per,
        cycles,
        fps,
        stride_s: per as f64 / fps,
        stride_m: stride.length(),
        ms_per_frame: median(deform_ms),
        weights_s,
        weights_mb: weights.weight_bytes() as f64 / 1e6,
        foot_slip_mm: slip.max_mm,
        foot_slip: slip,
        withers_range_mm: range(&withers),
        withers_rises: rises,
        poll_range_mm: range(&heights("poll")),
        rest: None,
        skin_quality,
        components_outside_mm: outside,
        skin_into_components_mm: inside,
    };
    Ok(Animation {
        clip,
        summary,
        frames,
    })
}

/// The GLB of `model` with `animation` (or at rest without one), carrying `layers`.
pub fn glb(
    model: &Canonical,
    animation: Option<&Animation>,
    layers: crate::glb::Layers,
) -> Result<Vec<u8>, AnimateError> {
    Ok(crate::glb::write_layers(
        model,
        animation.map(|a| &a.clip),
        layers,
    )?)
}
