//! Synthetic target horses for tests, demos and the emulated arm: the canonical model
//! warped to the proportions of a breed (horse-anatomy.md §2.6: pony, riding horse, draft;
//! or sampled within plausible ranges), with some asymmetry and a non-square stance, then
//! placed rigidly in a random digitizer frame with marker noise.
//!
//! The target shares the canonical's parameterisation (it is the same layered model,
//! warped), so it tests the inverse problem (recovering a known deformation from markers or
//! tape), not the model's realism. A target in a [`posture::Posture`] (head turned, a leg
//! resting, a frame of the walk) gets its skin anew from its posed components
//! ([`posed::posed_truth`]), so it no longer shares the canonical's posture or skin.

pub mod posed;
pub mod posture;

use crate::canonical::segment_frame;
use crate::geometry::{TriMesh, smoothstep};
use crate::model::{Anchor, Canonical};
use crate::morph::fit::Similarity;
use glam::{DAffine3, DMat3, DQuat, DVec3};

/// A breed preset.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Preset {
    /// Shetland-type pony, about 1.02 m at the withers: short legs, broad, big head.
    Pony,
    /// Riding horse, close to the canonical but not equal to it.
    Riding,
    /// Percheron-type draft horse, about 1.65 m: broad, deep, short cannons.
    Draft,
    /// Proportions sampled within the range spanned by the three.
    Random,
}

impl std::str::FromStr for Preset {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "pony" => Ok(Preset::Pony),
            "riding" => Ok(Preset::Riding),
            "draft" => Ok(Preset::Draft),
            "random" => Ok(Preset::Random),
            _ => Err(format!(
                "unknown preset `{s}`; expected pony, riding, draft or random"
            )),
        }
    }
}

/// The warp parameters: factors relative to the canonical.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Proportions {
    /// Overall size (withers height ratio, before the leg factor).
    pub size: f64,
    /// Leg length below the elbow and stifle.
    pub legs: f64,
    /// Cannon and pastern length, on top of `legs`.
    pub cannon: f64,
    /// Trunk length.
    pub body: f64,
    /// Width of everything.
    pub width: f64,
    /// Head size.
    pub head: f64,
    /// Right legs' extra length (asymmetry), fraction.
    pub asymmetry: f64,
    /// How far the left fore hoof stands ahead of square, metres (canonical scale).
    pub stance: f64,
}

impl Proportions {
    /// The proportions of a preset; `Random` draws from `rng`.
    pub fn of(preset: Preset, rng: &mut Rng) -> Proportions {
        // Ratios to the 1.63 m riding horse of §2.6 (b): (a) pony 102 cm, legs and cannons
        // short, 1.08 x WH body length, wide; (c) draft 165 cm, wide and deep, cannon short.
        match preset {
            Preset::Pony => Proportions {
                size: 0.68,
                legs: 0.9,
                cannon: 0.9,
                body: 1.06,
                width: 1.14,
                head: 1.08,
                asymmetry: 0.01,
                stance: 0.05,
            },
            Preset::Riding => Proportions {
                size: 1.02,
                legs: 1.02,
                cannon: 1.0,
                body: 0.98,
                width: 0.97,
                head: 1.0,
                asymmetry: 0.008,
                stance: 0.04,
            },
            Preset::Draft => Proportions {
                size: 1.06,
                legs: 0.94,
                cannon: 0.92,
                body: 1.03,
                width: 1.25,
                head: 1.06,
                asymmetry: 0.012,
                stance: 0.06,
            },
            Preset::Random => Proportions {
                size: rng.uniform(0.65, 1.1),
                legs: rng.uniform(0.88, 1.05),
                cannon: rng.uniform(0.88, 1.04),
                body: rng.uniform(0.96, 1.08),
                width: rng.uniform(0.95, 1.28),
                head: rng.uniform(0.95, 1.1),
                asymmetry: rng.uniform(-0.015, 0.015),
                stance: rng.uniform(-0.06, 0.06),
            },
        }
    }

    /// The warp from the canonical's world to the target's world.
    pub fn warp(&self, p: DVec3) -> DVec3 {
        // Limbs: a piecewise-linear map of height (cannon below 0.47 m, leg below 0.95 m).
        // The right legs' extra length fades in across the midline (|x| < 5 cm), so the
        // warp stays continuous under the belly and along the tail.
        let c = self.cannon * (1.0 + self.asymmetry * smoothstep(0.05, -0.05, p.x));
        let (y1, y2) = (0.47, 0.95);
        let (f1, f2) = (y1 * c * self.legs, y2 * self.legs);
        let y = if p.y < y1 {
            p.y * f1 / y1
        } else if p.y < y2 {
            f1 + (p.y - y1) * (f2 - f1) / (y2 - y1)
        } else {
            f2 + (p.y - y2)
        };
        // The left fore leg stands ahead of square (a shear of the lower limb, faded in
        // between the midline and the leg and between the barrel and the fore legs).
        let mut z = p.z;
        if p.y < 1.0 {
            let reach = smoothstep(0.02, 0.07, p.x) * smoothstep(0.2, 0.4, p.z);
            z += self.stance * (1.0 - p.y / 1.0) * reach;
        }
        let mut q = DVec3::new(p.x * self.width, y, 0.2 + (z - 0.2) * self.body);
        // The head grows about the atlanto-occipital joint.
        let ao = DVec3::new(0.0, f2 + (1.64 - y2), 0.2 + (1.28 - 0.2) * self.body);
        let w = ((p.z - 1.15) / 0.15).clamp(0.0, 1.0);
        q += (q - ao) * (w * (self.head - 1.0));
        q * self.size
    }

    /// Numerical Jacobian of the warp at `p`.
    pub fn jacobian(&self, p: DVec3) -> DMat3 {
        let h = 1e-4;
        let d = |e: DVec3| (self.warp(p + e * h) - self.warp(p - e * h)) / (2.0 * h);
        DMat3::from_cols(d(DVec3::X), d(DVec3::Y), d(DVec3::Z))
    }
}

/// SplitMix64: a small, seedable, reproducible generator (no global state).
#[derive(Clone, Debug)]
pub struct Rng(u64);

impl Rng {
    /// A generator from a seed.
    pub fn new(seed: u64) -> Self {
        Rng(seed ^ 0x9E37_79B9_7F4A_7C15)
    }
    /// Next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [a, b).
    pub fn uniform(&mut self, a: f64, b: f64) -> f64 {
        a + (b - a) * ((self.next_u64() >> 11) as f64 / (1u64 << 53) as f64)
    }
    /// Standard normal (Box-Muller).
    pub fn normal(&mut self) -> f64 {
        let u = self.uniform(1e-12, 1.0);
        let v = self.uniform(0.0, 1.0);
        (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
    }
    /// A uniformly random rotation.
    pub fn rotation(&mut self) -> DQuat {
        let q = DQuat::from_xyzw(self.normal(), self.normal(), self.normal(), self.normal());
        q.normalize()
    }
}

/// A synthetic target.
#[derive(Clone, Debug)]
pub struct Synth {
    /// The target model (world frame, skin included).
    pub truth: Canonical,
    /// The proportions used.
    pub proportions: Proportions,
    /// Its markers in the digitizer frame, with noise.
    pub markers: Vec<DVec3>,
    /// World to digitizer frame.
    pub digitizer_from_world: Similarity,
}

/// Options of [`synth`].
#[derive(Clone, Copy, Debug)]
pub struct SynthOptions {
    /// The breed.
    pub preset: Preset,
    /// Seed of the random frame, noise and (for `Random`) proportions.
    pub seed: u64,
    /// Marker noise, standard deviation per coordinate, metres.
    pub noise: f64,
    /// Model scale (1 for a live animal, 1/9 for the paper's scale Percheron).
    pub scale: f64,
}

/// Makes a synthetic target from `canonical`.
pub fn synth(canonical: &Canonical, o: &SynthOptions) -> Synth {
    synth_with(canonical, o, &|truth, _| truth)
}

/// The spec a posed target's skin is built from: the canonical's resolved spec and its
/// skin parameters.
#[derive(Clone, Copy, Debug)]
pub struct SkinSource<'a> {
    /// The canonical's spec, resolved.
    pub resolved: &'a crate::spec::Resolved,
    /// Its skin parameters.
    pub params: &'a crate::spec::SkinParams,
    /// Grid spacing of the posed skin at the canonical's size, metres (the spec's `cell`
    /// gives the canonical's vertex count; twice that, a quarter of it, for quick tests).
    pub cell: f64,
}

impl<'a> SkinSource<'a> {
    /// The skin of `resolved` with `params`, at the spec's own grid spacing.
    pub fn new(resolved: &'a crate::spec::Resolved, params: &'a crate::spec::SkinParams) -> Self {
        SkinSource {
            resolved,
            params,
            cell: params.cell,
        }
    }
}

/// Makes a synthetic target from `canonical` standing in `posture`, its skin built anew
/// from the posed components by the builder's implicit surface (`skin` must be the spec
/// `canonical` was built from). Returns an error when the spec does not match the model.
pub fn synth_posed(
    canonical: &Canonical,
    skin: SkinSource,
    o: &SynthOptions,
    posture: &posture::Posture,
) -> Result<Synth, String> {
    let same_segments = canonical.segments.iter().map(|s| &s.name).eq(skin
        .resolved
        .segments
        .iter()
        .map(|s| &s.name));
    if !same_segments || canonical.tissues.len() != skin.resolved.tissues.len() {
        return Err(
            "the spec does not match the canonical model (other segments or tissue): \
             rebuild the model or give its spec"
                .into(),
        );
    }
    // A skin over the build budget (a spec's `cell` too fine) leaves the truth unposed
    // and is returned as the error.
    let failed = std::cell::RefCell::new(None);
    let made = synth_with(canonical, o, &|truth, prop| match posed::posed_truth(
        &truth,
        skin.resolved,
        skin.params,
        prop,
        posture,
        skin.cell,
    ) {
        Ok(posed) => posed,
        Err(e) => {
            *failed.borrow_mut() = Some(e.to_string());
            truth
        }
    });
    failed.into_inner().map_or(Ok(made), Err)
}

/// [`synth`] with the warped truth passed through `finish` (a posture) before the
/// markers are taken from it.
fn synth_with(
    canonical: &Canonical,
    o: &SynthOptions,
    finish: &dyn Fn(Canonical, &Proportions) -> Canonical,
) -> Synth {
    let mut rng = Rng::new(o.seed);
    let mut prop = Proportions::of(o.preset, &mut rng);
    prop.size *= o.scale;
    let truth = finish(warp_model(canonical, &prop), &prop);
    let frame = Similarity {
        rotation: rng.rotation(),
        scale: 1.0,
        translation: DVec3::new(
            rng.uniform(-1.0, 1.0),
            rng.uniform(-1.0, 1.0),
            rng.uniform(-1.0, 1.0),
        ) * o.scale,
    };
    let markers = truth
        .markers
        .iter()
        .map(|m| {
            frame.apply(m.position) + DVec3::new(rng.normal(), rng.normal(), rng.normal()) * o.noise
        })
        .collect();
    Synth {
        truth,
        proportions: prop,
        markers,
        digitizer_from_world: frame,
    }
}

/// The canonical warped by `prop`: every layer moved, frames rebuilt, anchors re-attached.
pub fn warp_model(c: &Canonical, prop: &Proportions) -> Canonical {
    let rest = c.rest_transforms();
    let mut out = c.clone();
    let frames: Vec<DAffine3> = c
        .segments
        .iter()
        .map(|s| {
            let j = prop.warp(s.world_from_segment.translation);
            let t = prop.warp(s.world_from_segment.transform_point3(s.tip));
            let axis = s.world_from_segment.transform_vector3(s.axis);
            segment_frame(j, t, axis)
        })
        .collect();
    for (i, s) in out.segments.iter_mut().enumerate() {
        s.world_from_segment = frames[i];
        s.parent_from_segment = match s.parent {
            Some(p) => frames[p].inverse() * frames[i],
            None => frames[i],
        };
        s.tip = frames[i]
            .inverse()
            .transform_point3(prop.warp(rest[i].transform_point3(c.segments[i].tip)));
    }
    let warp_local = |m: &TriMesh, from: &DAffine3, to: &DAffine3| {
        let inv = to.inverse();
        TriMesh::new(
            m.positions
                .iter()
                .map(|p| inv.transform_point3(prop.warp(from.transform_point3(*p))))
                .collect(),
            m.triangles.clone(),
        )
    };
    for (b, ob) in out.bones.iter_mut().zip(&c.bones) {
        b.mesh = warp_local(&ob.mesh, &rest[ob.segment], &frames[ob.segment]);
    }
    for (m, om) in out.muscles.iter_mut().zip(&c.muscles) {
        for (a, oa) in m.attachments.iter_mut().zip(&om.attachments) {
            a.local = frames[oa.segment]
                .inverse()
                .transform_point3(prop.warp(rest[oa.segment].transform_point3(oa.local)));
        }
        let (f, l) = (
            om.attachments[0].segment,
            om.attachments[om.attachments.len() - 1].segment,
        );
        m.origin_outward = frames[f].matrix3.transpose() * (rest[f].matrix3 * om.origin_outward);
        m.insertion_outward =
            frames[l].matrix3.transpose() * (rest[l].matrix3 * om.insertion_outward);
        let mid = om.shape(&rest).centers[om.slices.len() / 2];
        let g = prop.jacobian(mid).determinant().abs().cbrt();
        for s in &mut m.slices {
            s.half_thickness *= g;
            s.half_width *= g;
        }
        m.rest_volume = 0.0;
        m.rest_volume = m.shape(&frames).volume();
    }
    for (t, ot) in out.tissues.iter_mut().zip(&c.tissues) {
        let w = rest[ot.segment];
        let center = w.transform_point3(ot.center);
        let axes = w.matrix3 * DMat3::from_quat(ot.rotation);
        let jac = prop.jacobian(center);
        t.center = frames[ot.segment]
            .inverse()
            .transform_point3(prop.warp(center));
        t.rotation = DQuat::from_mat3(&(frames[ot.segment].matrix3.transpose() * axes));
        t.radii = DVec3::new(
            ot.radii.x * (jac * axes.x_axis).length(),
            ot.radii.y * (jac * axes.y_axis).length(),
            ot.radii.z * (jac * axes.z_axis).length(),
        );
    }
    for p in &mut out.skin.mesh.positions {
        *p = prop.warp(*p);
    }
    let shapes = out.muscle_shapes(&frames);
    let tissues = out.tissues.clone();
    let reattach = |a: &Anchor, p: DVec3| a.reattached(p, &frames, &shapes, &tissues);
    for f in &mut out.features {
        f.anchor = reattach(&f.anchor, out.skin.mesh.positions[f.vertex as usize]);
    }
    for m in &mut out.markers {
        m.position = out.skin.mesh.positions[m.vertex as usize];
        m.anchor = reattach(&m.anchor, m.position);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The warp is a smooth map: no point moves more than a few times as far as a tiny
    /// step of it, anywhere in the body's box, the midline and the fore legs' edge
    /// included. A jump there stretched the tail's tissue eightfold on a draft horse.
    #[test]
    fn the_warp_has_no_jumps() {
        let mut rng = Rng::new(7);
        for preset in [Preset::Pony, Preset::Riding, Preset::Draft, Preset::Random] {
            let mut prop = Proportions::of(preset, &mut rng);
            prop.asymmetry = 0.015;
            prop.stance = 0.06;
            let mut worst = 0.0f64;
            for ix in -40..=40 {
                for iy in 0..=40 {
                    for iz in -30..=30 {
                        let p = DVec3::new(ix as f64 * 0.01, iy as f64 * 0.05, iz as f64 * 0.05);
                        let j = prop.jacobian(p);
                        let stretch = [DVec3::X, DVec3::Y, DVec3::Z]
                            .iter()
                            .map(|e| (j * *e).length())
                            .fold(0.0, f64::max);
                        worst = worst.max(stretch / prop.size);
                    }
                }
            }
            assert!(worst < 2.5, "{preset:?}: stretch {worst:.2}");
        }
    }

    /// Every tissue of a warped draft horse grows by about its proportions, not more.
    #[test]
    fn a_draft_horses_tissue_grows_with_its_proportions() {
        let c = crate::glb::test_canonical();
        let prop = Proportions::of(Preset::Draft, &mut Rng::new(1));
        let w = warp_model(c, &prop);
        for (t, o) in w.tissues.iter().zip(&c.tissues) {
            for k in 0..3 {
                let r = t.radii[k] / o.radii[k] / prop.size;
                assert!((0.85..1.35).contains(&r), "{}: radius {k} ×{r:.2}", t.name);
            }
        }
    }
}
