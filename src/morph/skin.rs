//! The skin morph (§4): the feature vertices follow their anchors on the morphed
//! components; one radial basis interpolant per geodesic zone, fitted on the feature
//! points of the zone and its neighbours, carries every other vertex of the zone.
//!
//! The interpolants work in the canonical's rest space: f(v) is the displacement of the
//! skin point that rests at v. Their systems depend only on the canonical (the centres are
//! rest positions), so [`SkinRbf`] factorises each zone once and every morph after that,
//! the leave-one-out report's included, costs a back-substitution and an evaluation.

use crate::model::{Canonical, SkinMesh};
use crate::rbf::{Kernel, Precision, RbfError, RbfSystem};
use glam::DVec3;
use rayon::prelude::*;

/// How the skin is interpolated.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SkinOptions {
    /// The radial function and its shape (metres, in the canonical's space).
    pub kernel: Kernel,
    /// Whether each interpolant has the affine part L of §4 equation 1.
    pub affine: bool,
    /// Whether the marker vertices join the feature points, pinned to the measured
    /// markers (§5.1: better when the markers are accurate, worse when one is off).
    pub include_markers: bool,
    /// How far each feature point on a muscle or tissue may let the skin pass beside it,
    /// as a fraction of the kernel's value at 0 ([`RbfSystem::smoothing`]); 0 (the paper's
    /// choice) interpolates exactly (§4). Feature points on bone and markers pinned by
    /// `include_markers` are always met exactly: the skin over bone that passes beside it
    /// lets the bone show through. At rest every displacement is 0, whatever the smoothing.
    pub smoothing: f64,
}

/// Half-width of the band over which two zones' interpolants are blended across their
/// seam, as a fraction of body length: one interpolant per zone (§4) agrees with its
/// neighbour's only at the shared feature points, and a turned head or a swung leg pulls
/// them apart into a torn seam; blended over a band, the skin is continuous.
pub const SEAM_BAND: f64 = 0.04;

/// Each vertex's zone shares: its own zone, and within `band` (metres, along the skin) of
/// a seam the zone across it, weighted by a smoothstep of the distance (½ each on the
/// seam). Distances are along mesh edges from the seam's midpoints.
pub fn seam_shares(skin: &SkinMesh, band: f64) -> Vec<Vec<(usize, f64)>> {
    use crate::geometry::Keyed;
    use std::cmp::Reverse;
    use std::collections::BinaryHeap;
    let p = &skin.mesh.positions;
    let n = p.len();
    let zone = |v: usize| skin.zone.get(v).map_or(0, |z| *z as usize);
    let nb = skin.mesh.vertex_neighbours();
    // Distance to the nearest seam and the zone across it.
    let mut best: Vec<(f64, usize)> = vec![(f64::INFINITY, usize::MAX); n];
    let mut heap = BinaryHeap::new();
    for v in 0..n {
        for &u in &nb[v] {
            let u = u as usize;
            if zone(u) != zone(v) {
                let d = 0.5 * p[v].distance(p[u]);
                if d < best[v].0 {
                    best[v] = (d, zone(u));
                    heap.push(Reverse(Keyed(d, (v, zone(u)))));
                }
            }
        }
    }
    while let Some(Reverse(Keyed(d, (v, other)))) = heap.pop() {
        if d > best[v].0 || d > band {
            continue;
        }
        for &u in &nb[v] {
            let u = u as usize;
            if zone(u) != zone(v) {
                continue;
            }
            let du = d + p[v].distance(p[u]);
            if du < best[u].0 && du <= band {
                best[u] = (du, other);
                heap.push(Reverse(Keyed(du, (u, other))));
            }
        }
    }
    (0..n)
        .map(|v| {
            let (d, other) = best[v];
            if d > band || other == usize::MAX || band <= 0.0 {
                return vec![(zone(v), 1.0)];
            }
            let own = 0.5 + 0.5 * crate::geometry::smoothstep(0.0, band, d);
            vec![(zone(v), own), (other, 1.0 - own)]
        })
        .collect()
}

/// The paper's shape: s = 50 for a horse 300 units long (§4), as a fraction of body length.
pub const PAPER_SHAPE: f64 = 50.0 / 300.0;

/// How much a morph smooths the soft tissue's and muscles' feature points
/// ([`SkinOptions::smoothing`]): against the paper's exact interpolation it lowers the
/// posture table's marker r.m.s. in 34 of 37 postures (the others keep theirs) and its
/// torn edges and new folds from 7 and 60 to 4 and 37 (docs/morph.md, "A smoothed skin by
/// default").
pub const MORPH_SMOOTHING: f64 = 0.2;

impl SkinOptions {
    /// The paper's choice for `canonical`: soliton kernel, s = body length / 6, affine
    /// part, markers not in the feature set, every feature point met exactly.
    pub fn paper(canonical: &Canonical) -> SkinOptions {
        SkinOptions {
            kernel: Kernel::Soliton(PAPER_SHAPE * canonical.body_length()),
            affine: true,
            include_markers: false,
            smoothing: 0.0,
        }
    }

    /// canter's choice for a morph of `canonical`: the paper's, with the soft tissue's and
    /// muscles' feature points smoothed by [`MORPH_SMOOTHING`].
    pub fn morph(canonical: &Canonical) -> SkinOptions {
        SkinOptions {
            smoothing: MORPH_SMOOTHING,
            ..SkinOptions::paper(canonical)
        }
    }
}

/// The largest error single-precision kernel values may add to a skin displacement,
/// relative to the body's largest extent: 20 micrometres on a horse, a tenth of a
/// digitizer's accuracy (the bound is loose: measured errors are about 75 times smaller).
pub const SINGLE_TOLERANCE: f64 = 1e-5;

/// Why the skin cannot be morphed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SkinError {
    /// The canonical has no skin to morph.
    #[error("the canonical model has no skin")]
    NoSkin,
    /// A zone's interpolant cannot be built.
    #[error("zone {zone}: {source}")]
    Zone {
        /// The zone's name.
        zone: String,
        /// What went wrong.
        source: RbfError,
    },
    /// The morphed model does not match the canonical (other features or markers).
    #[error("the morphed model does not match the canonical ({0})")]
    Mismatch(&'static str),
}

/// A point that drives the interpolation.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Centre {
    /// Feature vertex `i` of the canonical (follows its anchor).
    Feature(usize),
    /// Marker `i` of the protocol (pinned to the measured point).
    Marker(usize),
}

/// One geodesic zone's interpolant (§4): its centres, their factorised system, and the
/// skin vertices it evaluates.
#[derive(Debug)]
pub struct ZoneRbf {
    /// Zone index.
    pub zone: usize,
    /// The centres: this zone's and its neighbours' feature points (and markers).
    pub centres: Vec<Centre>,
    /// The skin vertices this zone's interpolant moves: its own, and those of its
    /// neighbours within [`SEAM_BAND`] of their seam with it.
    pub vertices: Vec<u32>,
    /// Each of those vertices' share of this interpolant (the shares of a vertex add up to
    /// one): 1 inside the zone away from its seams, ½ on a seam.
    pub shares: Vec<f64>,
    system: RbfSystem,
    /// How many of `centres` (the first ones) are this zone's own.
    own: usize,
    /// The zones whose own centres are the rest of `centres`.
    neighbours: Vec<usize>,
    /// With [`SkinOptions::smoothing`], the smoothing system on the same centres: it gives
    /// the zone's own centres the displacement every zone then interpolates exactly.
    smoother: Option<RbfSystem>,
}

impl ZoneRbf {
    /// The factorised system on the centres' rest positions.
    pub fn system(&self) -> &RbfSystem {
        &self.system
    }

    /// This zone's own centres (the first of `centres`), the ones its smoother moves.
    pub fn own(&self) -> &[Centre] {
        &self.centres[..self.own]
    }

    /// With [`SkinOptions::smoothing`], the smoothing system on `centres`: where it passes
    /// at [`ZoneRbf::own`] is what every zone interpolates there.
    pub fn smoother(&self) -> Option<&RbfSystem> {
        self.smoother.as_ref()
    }
}

/// Every zone's factorised interpolant for one canonical and one set of options.
#[derive(Debug)]
pub struct SkinRbf {
    /// The options the systems were built with.
    pub options: SkinOptions,
    /// One per zone, in zone order.
    pub zones: Vec<ZoneRbf>,
    /// The canonical's skin (rest positions, topology, zones).
    skin: SkinMesh,
    /// Rest positions of the canonical's skin.
    rest: Vec<DVec3>,
    /// Rest position of each feature vertex and each marker vertex.
    feature_rest: Vec<DVec3>,
    marker_rest: Vec<DVec3>,
    /// Zone shares of each marker vertex.
    marker_zone: Vec<Vec<(usize, f64)>>,
    /// The canonical skin's edges for [`SkinRbf::mend`] (and its quality check), measured
    /// on first use.
    check: std::sync::OnceLock<crate::morph::skin_quality::SkinCheck>,
    /// The canonical skin's neighbourhoods for [`SkinRbf::mend`], built on first use.
    relax: std::sync::OnceLock<crate::morph::skin_relax::SkinRelax>,
    /// Skin vertices the mend never moves: the markers, when the interpolants pin them to
    /// the measured points ([`SkinOptions::include_markers`]).
    pinned: Vec<bool>,
    /// Skin vertices that are markers: the mend of a fold keeps them where the
    /// interpolants put them.
    markers: Vec<bool>,
    /// The rest skin's largest extent, metres: the body's size for [`SINGLE_TOLERANCE`].
    extent: f64,
}

/// Where each centre goes in a morph: feature points to their anchors on the morphed
/// components, markers (when included) to the measured points.
#[derive(Clone, Debug)]
pub struct Targets {
    /// One per canonical feature vertex.
    pub features: Vec<DVec3>,
    /// One per protocol marker (world frame).
    pub markers: Vec<DVec3>,
}

impl Targets {
    /// The targets of `morphed` (a component morph of the canonical) with `markers` the
    /// measured markers in the world frame.
    pub fn of(morphed: &Canonical, markers: &[DVec3]) -> Targets {
        let frames = morphed.rest_transforms();
        let shapes = morphed.muscle_shapes(&frames);
        Targets {
            features: morphed
                .features
                .par_iter()
                .map(|f| f.anchor.position(&frames, &shapes, &morphed.tissues))
                .collect(),
            markers: markers.to_vec(),
        }
    }
}

impl SkinRbf {
    /// Builds and factorises every zone's interpolant of `canonical` (zones in parallel).
    pub fn new(canonical: &Canonical, options: SkinOptions) -> Result<SkinRbf, SkinError> {
        let skin = &canonical.skin;
        if skin.mesh.positions.is_empty() {
            return Err(SkinError::NoSkin);
        }
        let nz = canonical.zones.len();
        let zone_of = |v: u32| skin.zone.get(v as usize).map_or(0, |z| *z as usize);
        let mut by_zone: Vec<Vec<Centre>> = vec![Vec::new(); nz];
        let mut taken = vec![false; skin.mesh.positions.len()];
        for (i, f) in canonical.features.iter().enumerate() {
            if let Some(b) = by_zone.get_mut(zone_of(f.vertex)) {
                b.push(Centre::Feature(i));
                taken[f.vertex as usize] = true;
            }
        }
        if options.include_markers {
            for (i, m) in canonical.markers.iter().enumerate() {
                // A marker on a feature vertex replaces it: one vertex, one target.
                if taken[m.vertex as usize] {
                    for b in by_zone.iter_mut() {
                        b.retain(|c| match c {
                            Centre::Feature(f) => canonical.features[*f].vertex != m.vertex,
                            Centre::Marker(_) => true,
                        });
                    }
                }
                if let Some(b) = by_zone.get_mut(zone_of(m.vertex)) {
                    b.push(Centre::Marker(i));
                }
            }
        }
        let shares = seam_shares(skin, SEAM_BAND * canonical.body_length().abs());
        let mut vertices: Vec<Vec<(u32, f64)>> = vec![Vec::new(); nz];
        for (v, list) in shares.iter().enumerate() {
            for &(z, w) in list {
                if let Some(z) = vertices.get_mut(z) {
                    z.push((v as u32, w));
                }
            }
        }
        let rest = skin.mesh.positions.clone();
        let feature_rest: Vec<DVec3> = canonical
            .features
            .iter()
            .map(|f| rest[f.vertex as usize])
            .collect();
        let marker_rest: Vec<DVec3> = canonical
            .markers
            .iter()
            .map(|m| rest[m.vertex as usize])
            .collect();
        let position = |c: &Centre| match *c {
            Centre::Feature(i) => feature_rest[i],
            Centre::Marker(i) => marker_rest[i],
        };
        let zones: Vec<ZoneRbf> = (0..nz)
            .into_par_iter()
            .map(|z| {
                let mut centres = by_zone[z].clone();
                for &n in &canonical.zones[z].neighbours {
                    if n != z {
                        centres.extend(by_zone.get(n).into_iter().flatten().copied());
                    }
                }
                let own = by_zone[z].len();
                let pts: Vec<DVec3> = centres.iter().map(position).collect();
                let smoothing: Vec<f64> = centres
                    .iter()
                    .map(|c| match c {
                        // Bone is firm: the skin over it is met exactly, or it shows
                        // through (the canonical's walk put the radius 7.3 mm out).
                        Centre::Feature(f) => match canonical.features[*f].anchor {
                            crate::model::Anchor::Bone { .. } => 0.0,
                            _ => options.smoothing,
                        },
                        Centre::Marker(_) => 0.0,
                    })
                    .collect();
                let failed = |source| SkinError::Zone {
                    zone: canonical.zones[z].name.clone(),
                    source,
                };
                let system =
                    RbfSystem::new(&pts, options.kernel, options.affine).map_err(failed)?;
                let smoother = if smoothing.iter().any(|l| *l > 0.0) {
                    Some(
                        RbfSystem::smoothing(&pts, options.kernel, options.affine, &smoothing)
                            .map_err(failed)?,
                    )
                } else {
                    None
                };
                Ok(ZoneRbf {
                    zone: z,
                    centres,
                    vertices: vertices[z].iter().map(|(v, _)| *v).collect(),
                    shares: vertices[z].iter().map(|(_, w)| *w).collect(),
                    system,
                    own,
                    neighbours: canonical.zones[z]
                        .neighbours
                        .iter()
                        .copied()
                        .filter(|&n| n != z)
                        .collect(),
                    smoother,
                })
            })
            .collect::<Result<_, SkinError>>()?;
        let mut markers = vec![false; skin.mesh.positions.len()];
        for m in &canonical.markers {
            if let Some(p) = markers.get_mut(m.vertex as usize) {
                *p = true;
            }
        }
        let pinned = if options.include_markers {
            markers.clone()
        } else {
            vec![false; skin.mesh.positions.len()]
        };
        let extent = skin
            .mesh
            .bounds()
            .map_or(0.0, |(lo, hi)| (hi - lo).max_element());
        Ok(SkinRbf {
            options,
            zones,
            skin: skin.clone(),
            rest,
            feature_rest,
            marker_rest,
            marker_zone: canonical
                .markers
                .iter()
                .map(|m| {
                    shares
                        .get(m.vertex as usize)
                        .cloned()
                        .unwrap_or_else(|| vec![(zone_of(m.vertex), 1.0)])
                })
                .collect(),
            check: std::sync::OnceLock::new(),
            relax: std::sync::OnceLock::new(),
            pinned,
            markers,
            extent,
        })
    }

    /// Mends a morphed or posed skin (`positions`, the canonical's vertex order) where it
    /// is torn or nearly so or folded ([`crate::morph::skin_relax`]); markers pinned by
    /// [`SkinOptions::include_markers`] stay put, and the folds' mend keeps every marker.
    pub fn mend(&self, positions: &mut [DVec3]) -> crate::morph::skin_relax::Mended {
        let check = self
            .check
            .get_or_init(|| crate::morph::skin_quality::SkinCheck::new(&self.skin.mesh));
        let relax = self
            .relax
            .get_or_init(|| crate::morph::skin_relax::SkinRelax::new(&self.skin.mesh));
        relax.mend_and_unfold(check, positions, &self.pinned, &self.markers)
    }

    /// The canonical skin the interpolants were built on.
    pub fn canonical_skin(&self) -> &SkinMesh {
        &self.skin
    }

    fn displacement(&self, c: &Centre, t: &Targets) -> DVec3 {
        match *c {
            Centre::Feature(i) => t.features[i] - self.feature_rest[i],
            Centre::Marker(i) => t.markers[i] - self.marker_rest[i],
        }
    }

    fn check(&self, t: &Targets) -> Result<(), SkinError> {
        if t.features.len() != self.feature_rest.len() {
            return Err(SkinError::Mismatch("feature vertices"));
        }
        if t.markers.len() != self.marker_rest.len() {
            return Err(SkinError::Mismatch("markers"));
        }
        Ok(())
    }

    /// `t` as the zones interpolate it: with [`SkinOptions::smoothing`], each centre's
    /// target moved to where its own zone's smoothing interpolant passes. Every zone then
    /// interpolates these exactly, so two zones still agree at the centres they share (each
    /// smoothing its own system differently, they tore the seams between them).
    /// Only the zones `needed` marks (all when `None`) move their centres.
    fn smoothed<'a>(
        &self,
        t: &'a Targets,
        needed: Option<&[bool]>,
    ) -> Result<std::borrow::Cow<'a, Targets>, SkinError> {
        if self.zones.iter().all(|z| z.smoother.is_none()) {
            return Ok(std::borrow::Cow::Borrowed(t));
        }
        let parts: Vec<Vec<(Centre, DVec3)>> = self
            .zones
            .par_iter()
            .filter(|z| needed.is_none_or(|n| n.get(z.zone).copied().unwrap_or(false)))
            .filter_map(|z| z.smoother.as_ref().map(|s| (z, s)))
            .map(|(z, smoother)| {
                let values: Vec<DVec3> =
                    z.centres.iter().map(|c| self.displacement(c, t)).collect();
                let at = smoother
                    .at_centres(&values)
                    .map_err(|source| SkinError::Zone {
                        zone: format!("{}", z.zone),
                        source,
                    })?;
                Ok(z.centres[..z.own].iter().copied().zip(at).collect())
            })
            .collect::<Result<_, SkinError>>()?;
        let mut out = t.clone();
        for (c, d) in parts.into_iter().flatten() {
            match c {
                Centre::Feature(i) => out.features[i] = self.feature_rest[i] + d,
                Centre::Marker(i) => out.markers[i] = self.marker_rest[i] + d,
            }
        }
        Ok(std::borrow::Cow::Owned(out))
    }

    /// Where centre `c` rests on the canonical's skin.
    pub fn centre_rest(&self, c: &Centre) -> DVec3 {
        match *c {
            Centre::Feature(i) => self.feature_rest[i],
            Centre::Marker(i) => self.marker_rest[i],
        }
    }

    fn solve(&self, z: &ZoneRbf, t: &Targets) -> Result<crate::rbf::Rbf, SkinError> {
        let values: Vec<DVec3> = z.centres.iter().map(|c| self.displacement(c, t)).collect();
        z.system.solve(&values).map_err(|source| SkinError::Zone {
            zone: format!("{}", z.zone),
            source,
        })
    }

    /// The morphed skin's vertex positions, in the canonical's vertex order. The kernel
    /// values are taken in single precision wherever the bound on its error keeps each
    /// displacement within [`SINGLE_TOLERANCE`] of the body's size of the exact one (a
    /// horse's zones, with Σ|c_i| up to about 25 m, are within 8 micrometres), at half the
    /// cost; in double precision otherwise (the multiquadric).
    pub fn morph(&self, t: &Targets) -> Result<Vec<DVec3>, SkinError> {
        self.check(t)?;
        let t = &*self.smoothed(t, None)?;
        let precision = |rbf: &crate::rbf::Rbf| self.precision(rbf);
        let mut out = self.rest.clone();
        let parts: Vec<(usize, Vec<DVec3>)> = self
            .zones
            .iter()
            .map(|z| {
                let rbf = self.solve(z, t)?;
                let pts: Vec<DVec3> = z.vertices.iter().map(|&v| self.rest[v as usize]).collect();
                Ok((z.zone, rbf.evaluate_with(&pts, precision(&rbf))))
            })
            .collect::<Result<_, SkinError>>()?;
        for (z, d) in parts {
            let zone = &self.zones[z];
            for ((&v, w), d) in zone.vertices.iter().zip(&zone.shares).zip(d) {
                out[v as usize] += d * *w;
            }
        }
        Ok(out)
    }

    /// [`SkinRbf::morph`] at the vertices `keep` marks only (the others stay at rest): what
    /// a measurement of a few places needs, at the cost of the zone solves alone.
    pub fn morph_only(&self, t: &Targets, keep: &[bool]) -> Result<Vec<DVec3>, SkinError> {
        self.check(t)?;
        let t = &*self.smoothed(t, None)?;
        let mut out = self.rest.clone();
        let parts: Vec<(Vec<u32>, Vec<f64>, Vec<DVec3>)> = self
            .zones
            .par_iter()
            .map(|z| {
                let (vertices, shares): (Vec<u32>, Vec<f64>) = z
                    .vertices
                    .iter()
                    .zip(&z.shares)
                    .filter(|(v, _)| keep.get(**v as usize).copied().unwrap_or(false))
                    .map(|(v, w)| (*v, *w))
                    .unzip();
                if vertices.is_empty() {
                    return Ok((vertices, shares, Vec::new()));
                }
                let rbf = self.solve(z, t)?;
                let pts: Vec<DVec3> = vertices.iter().map(|&v| self.rest[v as usize]).collect();
                let d = rbf.evaluate_with(&pts, self.precision(&rbf));
                Ok((vertices, shares, d))
            })
            .collect::<Result<_, SkinError>>()?;
        for (vertices, shares, d) in parts {
            for ((&v, w), d) in vertices.iter().zip(&shares).zip(d) {
                out[v as usize] += d * *w;
            }
        }
        Ok(out)
    }

    /// Single precision where its error bound keeps within [`SINGLE_TOLERANCE`].
    fn precision(&self, rbf: &crate::rbf::Rbf) -> Precision {
        match rbf.single_precision_error() {
            Some(e) if e <= SINGLE_TOLERANCE * self.extent => Precision::Single,
            _ => Precision::Double,
        }
    }

    /// Where marker vertex `i` goes (its zones' interpolants at that one vertex).
    pub fn marker(&self, i: usize, t: &Targets) -> Result<DVec3, SkinError> {
        self.check(t)?;
        let shares = self
            .marker_zone
            .get(i)
            .ok_or(SkinError::Mismatch("markers"))?;
        // The smoothed targets of the centres its zones interpolate: those zones' own and
        // their neighbours'.
        let mut needed = vec![false; self.zones.len()];
        for &(z, _) in shares {
            if let Some(zone) = self.zones.get(z) {
                for &n in std::iter::once(&z).chain(&zone.neighbours) {
                    if let Some(k) = needed.get_mut(n) {
                        *k = true;
                    }
                }
            }
        }
        let t = &*self.smoothed(t, Some(&needed))?;
        let p = self.marker_rest[i];
        let mut q = p;
        for &(z, w) in shares {
            let z = self.zones.get(z).ok_or(SkinError::Mismatch("markers"))?;
            q += self.solve(z, t)?.at(p) * w;
        }
        Ok(q)
    }
}

/// The morphed skin: `canonical`'s topology and zones with `positions`.
pub fn skin_mesh(canonical: &SkinMesh, positions: Vec<DVec3>) -> SkinMesh {
    SkinMesh {
        mesh: crate::geometry::TriMesh::new(positions, canonical.mesh.triangles.clone()),
        zone: canonical.zone.clone(),
    }
}

/// How smooth a morphed skin is across zone boundaries (§4: "one does not see
/// discontinuities"): for every edge, how much the angle between its two faces' normals
/// changed from the rest skin, in degrees, split into edges between two zones and edges
/// inside one.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct SeamStats {
    /// Edges whose two vertices are in different zones.
    pub boundary_edges: usize,
    /// Median change of the dihedral angle there, degrees.
    pub boundary_median_deg: f64,
    /// 99th percentile there, degrees.
    pub boundary_p99_deg: f64,
    /// Edges inside a zone.
    pub interior_edges: usize,
    /// Median change inside zones, degrees.
    pub interior_median_deg: f64,
    /// 99th percentile inside zones, degrees.
    pub interior_p99_deg: f64,
}

/// [`SeamStats`] of `morphed` positions on the canonical `rest` skin.
pub fn seam_stats(rest: &SkinMesh, morphed: &[DVec3]) -> SeamStats {
    let tris = &rest.mesh.triangles;
    let normal = |p: &[DVec3], t: &[u32; 3]| {
        let [a, b, c] = t.map(|i| p[i as usize]);
        (b - a).cross(c - a).normalize_or_zero()
    };
    let (mut inside, mut across) = (Vec::new(), Vec::new());
    for ([a, b], [f0, f1]) in rest.mesh.interior_edges() {
        let (f0, f1) = (f0 as usize, f1 as usize);
        let angle = |p: &[DVec3]| {
            normal(p, &tris[f0])
                .dot(normal(p, &tris[f1]))
                .clamp(-1.0, 1.0)
                .acos()
        };
        let d = (angle(morphed) - angle(&rest.mesh.positions))
            .abs()
            .to_degrees();
        if rest.zone.get(a as usize) == rest.zone.get(b as usize) {
            inside.push(d);
        } else {
            across.push(d);
        }
    }
    let pct = |v: &mut Vec<f64>, q: f64| {
        v.sort_by(f64::total_cmp);
        v.get(((v.len() as f64 - 1.0) * q).round() as usize)
            .copied()
            .unwrap_or(0.0)
    };
    SeamStats {
        boundary_edges: across.len(),
        boundary_median_deg: pct(&mut across, 0.5),
        boundary_p99_deg: pct(&mut across, 0.99),
        interior_edges: inside.len(),
        interior_median_deg: pct(&mut inside, 0.5),
        interior_p99_deg: pct(&mut inside, 0.99),
    }
}

#[cfg(test)]
mod seam_tests {
    use super::*;

    /// Smoothing lets the skin pass beside the soft tissue's and muscles' feature points,
    /// never beside the bone's: smoothed over bone, the radius stood 7.3 mm out of the
    /// canonical's walking skin.
    #[test]
    fn smoothing_spares_the_feature_points_on_bone() {
        let c = crate::glb::test_canonical();
        let rest = &c.skin.mesh.positions;
        let at_rest: Vec<DVec3> = c.features.iter().map(|f| rest[f.vertex as usize]).collect();
        // Every feature point moved its own way, up to 3 cm.
        let moved: Vec<DVec3> = at_rest
            .iter()
            .map(|p| {
                *p + 0.03 * DVec3::new((p.x * 40.0).sin(), (p.z * 37.0).cos(), (p.y * 31.0).sin())
            })
            .collect();
        let t = Targets {
            features: moved.clone(),
            markers: c.markers.iter().map(|m| m.position).collect(),
        };
        let miss = |smoothing: f64, bone: bool| {
            let rbf = SkinRbf::new(
                c,
                SkinOptions {
                    smoothing,
                    ..SkinOptions::paper(c)
                },
            )
            .expect("rbf");
            let skin = rbf.morph(&t).expect("morph");
            c.features
                .iter()
                .zip(&moved)
                .filter(|(f, _)| matches!(f.anchor, crate::model::Anchor::Bone { .. }) == bone)
                .map(|(f, q)| skin[f.vertex as usize].distance(*q))
                .fold(0.0, f64::max)
        };
        assert!(miss(0.0, false) < 1e-4 && miss(0.0, true) < 1e-4);
        assert!(
            miss(0.1, true) < 1e-4,
            "a bone's feature point missed by {} m",
            miss(0.1, true)
        );
        assert!(
            miss(0.1, false) > 1e-3,
            "the soft feature points were not smoothed"
        );
    }

    /// Two zones that share a feature point move it to one place, smoothed or not: each
    /// zone smoothing its own system, the chest's and the fore's disagreed there by
    /// millimetres and tore the seam between them.
    #[test]
    fn smoothed_zones_agree_at_the_feature_points_they_share() {
        let c = crate::glb::test_canonical();
        let rest = &c.skin.mesh.positions;
        let t = Targets {
            features: c
                .features
                .iter()
                .map(|f| {
                    let p = rest[f.vertex as usize];
                    p + 0.03
                        * DVec3::new((p.x * 40.0).sin(), (p.z * 37.0).cos(), (p.y * 31.0).sin())
                })
                .collect(),
            markers: c.markers.iter().map(|m| m.position).collect(),
        };
        let rbf = SkinRbf::new(
            c,
            SkinOptions {
                smoothing: 0.1,
                ..SkinOptions::paper(c)
            },
        )
        .expect("rbf");
        let smoothed = rbf.smoothed(&t, None).expect("smoothed");
        let mut seen: std::collections::HashMap<usize, DVec3> = Default::default();
        let (mut shared, mut worst) = (0, 0.0f64);
        for z in &rbf.zones {
            let f = rbf.solve(z, &smoothed).expect("solve");
            for centre in &z.centres {
                let Centre::Feature(i) = *centre else {
                    continue;
                };
                let d = f.at(rbf.feature_rest[i]);
                if let Some(was) = seen.insert(i, d) {
                    shared += 1;
                    worst = worst.max(was.distance(d));
                }
            }
        }
        assert!(shared > 1000, "{shared} shared feature points");
        assert!(
            worst < 1e-6,
            "two zones put a shared feature point {worst} m apart"
        );
    }

    #[test]
    fn seam_shares_add_up_to_one_and_meet_halfway() {
        let c = crate::glb::test_canonical();
        let band = SEAM_BAND * c.body_length();
        let shares = seam_shares(&c.skin, band);
        let nb = c.skin.mesh.vertex_neighbours();
        let (mut banded, mut seam) = (0, 0);
        for (v, list) in shares.iter().enumerate() {
            let sum: f64 = list.iter().map(|(_, w)| w).sum();
            assert!((sum - 1.0).abs() < 1e-12, "vertex {v}: {list:?}");
            assert_eq!(list[0].0, c.skin.zone[v] as usize);
            if list.len() > 1 {
                banded += 1;
            }
            let on_seam = nb[v]
                .iter()
                .any(|&u| c.skin.zone[u as usize] != c.skin.zone[v]);
            if on_seam {
                seam += 1;
                // Next to the seam each side keeps a little more than half.
                assert!(list.len() == 2 && list[0].1 < 0.6, "vertex {v}: {list:?}");
            }
        }
        assert!(
            seam > 1000 && banded > 3 * seam,
            "{seam} on seams, {banded} in bands"
        );
    }
}
