//! Whether the components stay inside the skin: every bone, muscle and tissue vertex
//! against the skin surface (closest point and the side of it, by the skin's interpolated
//! normal). A viewer that shows every layer shows a component that pokes through.

use super::Canonical;
use crate::geometry::cover::{CoverOptions, Covered, cover};
use crate::geometry::side::SurfaceSide;
use glam::DVec3;

/// How far the components reach outside the skin.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ComponentsOutside {
    /// Largest distance of a component vertex outside the skin, millimetres (0 when every
    /// vertex is inside).
    pub max_mm: f64,
    /// The component with that vertex (`bone l_radius`, `muscle l_extensor…`, `tissue …`);
    /// empty when none is outside.
    pub component: String,
    /// Vertices more than [`LIMIT_MM`] through (of the components; of the skin for
    /// [`skin_inside`]).
    pub vertices_beyond_limit: usize,
    /// Every component reaching more than [`LIMIT_MM`] outside, farthest first.
    #[serde(default)]
    pub beyond_limit: Vec<ComponentReach>,
}

/// How far one component reaches outside the skin.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ComponentReach {
    /// The component (`bone …`, `muscle …`, `tissue …`).
    pub component: String,
    /// Its largest distance outside, millimetres.
    pub max_mm: f64,
}

impl ComponentsOutside {
    /// One line for a person: `at most 16.8 mm (bone r_fore_p3; 10 vertices beyond 5 mm)`.
    pub fn describe(&self) -> String {
        format!(
            "at most {:.1} mm ({}; {} vertices beyond {LIMIT_MM} mm)",
            self.max_mm,
            if self.component.is_empty() {
                "none"
            } else {
                &self.component
            },
            self.vertices_beyond_limit
        )
    }
}

/// Points of a component's surface between its vertices are looked at this far apart,
/// metres.
pub const SURFACE_POINT_SPACING_M: f64 = 0.01;

/// Points along `part`'s long edges and inside its large triangles, at most
/// [`SURFACE_POINT_SPACING_M`] apart (`TriMesh::between_samples`), that can come out of
/// the skin `side` is built on or within `margin` of it, its vertices' depths looked for
/// within [`DIP_REACH_M`]: a signed distance changes no faster than the point moves, so
/// a point lies no farther out than a vertex of its edge or triangle plus the way to it. A bone or muscle deep
/// inside gives none, and a long muscle face only the points where it nears the skin,
/// at a fraction of the cost. A rib's long thin triangles cross the skin with every
/// vertex under it, and its flat outer faces span the skin's groove behind the elbow
/// (three.js showed the demo pony's 6th to 9th ribs 2-6 mm through its rest skin with
/// every rib vertex and edge 1 mm under it); a muscle's octagonal faces, a slice apart,
/// do the same where the skin is concave over it.
pub fn surface_points_near(
    side: &SurfaceSide,
    part: &crate::geometry::TriMesh,
    margin: f64,
) -> Vec<DVec3> {
    use rayon::prelude::*;
    let depth: Vec<f64> = part
        .positions
        .par_iter()
        .map(|p| side.signed(*p, DIP_REACH_M).unwrap_or(-DIP_REACH_M))
        .collect();
    let near: Vec<[u32; 3]> = (0..part.triangles.len())
        .filter(|&t| part.can_reach(t, &depth, margin))
        .map(|t| part.triangles[t])
        .collect();
    crate::geometry::TriMesh::new(part.positions.clone(), near)
        .between_samples(SURFACE_POINT_SPACING_M)
        .into_iter()
        .filter(|(p, corners)| part.reach_at(*p, corners, &depth) + margin > 0.0)
        .map(|(p, _)| p)
        .collect()
}

/// A component vertex this far outside the skin shows through it, millimetres.
pub const LIMIT_MM: f64 = 5.0;

/// Deeper inside than this a vertex is not looked at closely: no skin within it.
const SEARCH_M: f64 = 0.3;

/// The names the measures give a model's components (`bone …`, `muscle …`, `tissue …`),
/// each layer in the model's order.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ComponentNames {
    /// `bone <name>` of each bone.
    pub bones: Vec<String>,
    /// `muscle <name>` of each muscle.
    pub muscles: Vec<String>,
    /// `tissue <name>` of each tissue.
    pub tissues: Vec<String>,
}

impl ComponentNames {
    /// The names of `model`'s components.
    pub fn of(model: &Canonical) -> Self {
        ComponentNames {
            bones: model
                .bones
                .iter()
                .map(|b| format!("bone {}", b.name))
                .collect(),
            muscles: (model.muscles.iter())
                .map(|m| format!("muscle {}", m.name))
                .collect(),
            tissues: (model.tissues.iter())
                .map(|t| format!("tissue {}", t.name))
                .collect(),
        }
    }
}

/// The components of `model` (in the pose its segments stand in) against its skin.
pub fn components_outside(model: &Canonical) -> ComponentsOutside {
    if model.skin.mesh.triangles.is_empty() {
        return ComponentsOutside::default();
    }
    let side = SurfaceSide::new(&model.skin.mesh);
    let mut parts: Vec<(String, crate::geometry::TriMesh)> = Vec::new();
    // Each part's surface between its vertices too, where near the skin, under its name
    // ([`surface_points_near`]).
    let names = ComponentNames::of(model);
    let every = (names.bones.into_iter().zip(model.bone_meshes_world()))
        .chain(names.muscles.into_iter().zip(model.muscle_meshes_world()))
        .chain(names.tissues.into_iter().zip(model.tissue_meshes_world()));
    for (name, m) in every {
        let near = surface_points_near(&side, &m, CoverOptions::default().margin);
        parts.push((name.clone(), m));
        parts.push((name, crate::geometry::TriMesh::points(near)));
    }
    let named: Vec<(&str, &crate::geometry::TriMesh)> =
        parts.iter().map(|(n, m)| (n.as_str(), m)).collect();
    outside_of(&side, &named)
}

/// Named components (world frame) against the skin `side` is built on: how far their
/// vertices reach outside it.
pub fn outside_of(
    side: &SurfaceSide,
    parts: &[(&str, &crate::geometry::TriMesh)],
) -> ComponentsOutside {
    use rayon::prelude::*;
    let mut out = Reaches::new(parts);
    // A part of points alone (a surface between its vertices, [`surface_points_near`]) is
    // looked at near the skin only: its vertices tell where it reaches farther out.
    let found: Vec<Vec<f64>> = parts
        .par_iter()
        .map(|(_, mesh)| {
            // Only a point the rays find outside can be (a search around each point
            // inside costs more than its ray); one with no skin within the dips' reach
            // is searched for farther.
            let far = !mesh.triangles.is_empty();
            mesh.positions
                .iter()
                .filter(|p| side.outside(**p))
                .filter_map(|p| {
                    side.signed(*p, DIP_REACH_M)
                        .or_else(|| far.then(|| side.signed(*p, SEARCH_M)).flatten())
                })
                .map(|s| s.max(0.0) * 1e3)
                .collect()
        })
        .collect();
    for (c, mm) in found.iter().enumerate() {
        for m in mm {
            out.note(c, *m);
        }
    }
    out.done()
}

/// The same from the skin's side: how deep its vertices on the outer envelope dip into
/// the named components ([`skin_dips`]), which shows where the skin creases across a
/// component between its vertices.
pub fn skin_inside(
    side: &SurfaceSide,
    parts: &[(&str, &crate::geometry::TriMesh)],
) -> ComponentsOutside {
    let mut out = Reaches::new(parts);
    let meshes: Vec<&crate::geometry::TriMesh> = parts.iter().map(|(_, m)| *m).collect();
    let dips = skin_dips(side.positions(), &meshes, 0.0, DIP_REACH_M);
    for dip in dips.iter().filter(|d| side.exposed(d.vertex as usize)) {
        out.note(dip.component, dip.depth.max(0.0) * 1e3);
    }
    out.done()
}

/// How far each named component shows through the skin, gathered point by point.
struct Reaches<'a> {
    names: Vec<&'a str>,
    reach: Vec<f64>,
    out: ComponentsOutside,
}

impl<'a> Reaches<'a> {
    fn new(parts: &[(&'a str, &crate::geometry::TriMesh)]) -> Self {
        Reaches {
            names: parts.iter().map(|p| p.0).collect(),
            reach: vec![0.0; parts.len()],
            out: ComponentsOutside::default(),
        }
    }

    /// A point of component `c` through the skin by `mm` (0: not through).
    fn note(&mut self, c: usize, mm: f64) {
        if mm > LIMIT_MM {
            self.out.vertices_beyond_limit += 1;
        }
        self.reach[c] = self.reach[c].max(mm);
        if mm > self.out.max_mm {
            self.out.max_mm = mm;
            self.out.component = self.names[c].to_string();
        }
    }

    fn done(mut self) -> ComponentsOutside {
        for (c, r) in self.reach.iter().enumerate() {
            if *r <= LIMIT_MM {
                continue;
            }
            // A component given as several parts (a bone and its faces) is listed once.
            let name = self.names[c];
            match self
                .out
                .beyond_limit
                .iter_mut()
                .find(|b| b.component == name)
            {
                Some(b) => b.max_mm = b.max_mm.max(*r),
                None => self.out.beyond_limit.push(ComponentReach {
                    component: name.to_string(),
                    max_mm: *r,
                }),
            }
        }
        self.out
            .beyond_limit
            .sort_by(|a, b| b.max_mm.total_cmp(&a.max_mm));
        self.out
    }
}

/// How deep into a component a skin vertex is looked for, metres.
pub const DIP_REACH_M: f64 = 0.05;

/// Pushes `model`'s skin out over its components as they stand ([`cover`]): the
/// canonical builder's implicit surface runs thinner than the coffin bone at the hoof
/// (16.8 mm through before). Marker positions move with their vertices.
pub fn cover_skin(model: &mut Canonical) -> Covered {
    let parts: Vec<Vec<DVec3>> = model
        .bone_meshes_world()
        .into_iter()
        .chain(model.muscle_meshes_world())
        .chain(model.tissue_meshes_world())
        .map(|m| m.positions)
        .collect();
    let views: Vec<&[DVec3]> = parts.iter().map(|p| &p[..]).collect();
    push_over(model, &views, CoverOptions::default())
}

/// Pushes `model`'s skin out where it creases into a bone or muscle between the
/// component's vertices ([`skin_dips`]; [`cover_skin`] sees only the vertices): the
/// sternal ends of the ribs behind the elbow, long thin triangles under the girth's
/// groove, stood up to 22 mm out of the tape pony's rest skin. Marker positions move
/// with their vertices.
pub fn cover_dips(model: &mut Canonical) -> Covered {
    let options = CoverOptions::default();
    let side = SurfaceSide::new(&model.skin.mesh);
    let points = exposed_dips(&side, &firm_meshes(model), options.margin);
    push_over(model, &[&points], options)
}

/// `model`'s bones and muscles as they stand, world frame: what the skin is pushed over.
pub fn firm_meshes(model: &Canonical) -> Vec<crate::geometry::TriMesh> {
    model
        .bone_meshes_world()
        .into_iter()
        .chain(model.muscle_meshes_world())
        .collect()
}

/// The points of `firm` nearest the skin vertices on the outer envelope of `side` that
/// lie inside one of them or less than `margin` outside ([`skin_dips`]).
fn exposed_dips(side: &SurfaceSide, firm: &[crate::geometry::TriMesh], margin: f64) -> Vec<DVec3> {
    let meshes: Vec<&crate::geometry::TriMesh> = firm.iter().collect();
    skin_dips(side.positions(), &meshes, margin, DIP_REACH_M)
        .into_iter()
        .filter(|d| side.exposed(d.vertex as usize))
        .map(|d| d.point)
        .collect()
}

/// How a model's components were settled inside its skin ([`settle`]).
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Settled {
    /// Largest distance a tissue ellipsoid's surface was drawn in, millimetres.
    pub tissue_drawn_in_mm: f64,
    /// The tissues drawn in, by name.
    #[serde(default)]
    pub tissues: Vec<String>,
    /// Largest push of a skin vertex over a bone or muscle, millimetres.
    pub skin_pushed_mm: f64,
}

impl Settled {
    /// One line for a person: `tissue drawn in up to 29.4 mm (barrel, belly); skin pushed
    /// out up to 16.5 mm over bones and muscles`.
    pub fn describe(&self) -> String {
        let tissue = if self.tissues.is_empty() {
            "no tissue drawn in".to_string()
        } else {
            format!(
                "tissue drawn in up to {:.1} mm ({})",
                self.tissue_drawn_in_mm,
                self.tissues.join(", ")
            )
        };
        format!(
            "{tissue}; skin pushed out up to {:.1} mm over bones and muscles",
            self.skin_pushed_mm
        )
    }
}

/// Settles `model`'s components inside its skin as they stand: each tissue ellipsoid
/// gives way to the skin ([`fit_tissues`]: the fat and viscera under a coat take its
/// shape, and their radii are the morph's least certain numbers), then the skin is
/// pushed over the bones and muscles still through it (their vertices, and where it
/// creases into one between them: [`cover_dips`]). A tape fit's skin barely moves: the
/// tissue gives way first.
pub fn settle(model: &mut Canonical) -> Settled {
    use rayon::prelude::*;
    if model.skin.mesh.triangles.is_empty() {
        return Settled::default();
    }
    let options = CoverOptions::default();
    // The tissue gives way without moving the skin: one view of it serves both steps.
    let side = SurfaceSide::new(&model.skin.mesh);
    let (tissue_drawn_in_mm, tissues) = fit_tissues_under(&side, model, options.margin);
    let firm = firm_meshes(model);
    let dips = exposed_dips(&side, &firm, options.margin);
    let between: Vec<DVec3> = firm
        .par_iter()
        .flat_map_iter(|m| surface_points_near(&side, m, options.margin))
        .collect();
    let mut views: Vec<&[DVec3]> = firm.iter().map(|m| &m.positions[..]).collect();
    views.push(&dips);
    views.push(&between);
    let pushed = push_over(model, &views, options).max_push_mm;
    Settled {
        tissue_drawn_in_mm,
        tissues,
        skin_pushed_mm: pushed,
    }
}

/// Rounds of [`fit_tissues`]: an oblique reach shares its correction among the axes, so
/// one round draws it in part of the way.
const TISSUE_ROUNDS: usize = 6;

/// Draws each tissue ellipsoid of `model` in along its own axes until its surface lies
/// `margin` metres inside the skin and no exposed skin vertex is inside it: the largest
/// draw (millimetres) and the names of the tissues drawn in. A reach outside is shared
/// among the axes by how much of the radius to the point each spans, so the ellipsoid
/// keeps its shape where the skin leaves it room; the centre stays.
pub fn fit_tissues(model: &mut Canonical, margin: f64) -> (f64, Vec<String>) {
    if model.skin.mesh.triangles.is_empty() {
        return (0.0, Vec::new());
    }
    fit_tissues_under(&SurfaceSide::new(&model.skin.mesh), model, margin)
}

/// [`fit_tissues`] under the skin `side` is built on (`model`'s, as it stands).
fn fit_tissues_under(side: &SurfaceSide, model: &mut Canonical, margin: f64) -> (f64, Vec<String>) {
    use rayon::prelude::*;
    let world = model.rest_transforms();
    let drawn: Vec<Option<(f64, String)>> = model
        .tissues
        .par_iter_mut()
        .map(|tissue| {
            let w = world.get(tissue.segment)?;
            let start = tissue.radii;
            fit_tissue(side, tissue, w, margin);
            let drawn = (start - tissue.radii).max_element() * 1e3;
            (drawn > 0.0).then(|| (drawn, tissue.name.clone()))
        })
        .collect();
    let drawn: Vec<(f64, String)> = drawn.into_iter().flatten().collect();
    let most = drawn.iter().map(|d| d.0).fold(0.0, f64::max);
    (most, drawn.into_iter().map(|d| d.1).collect())
}

/// Draws one `tissue`, its segment at `w`, in under the skin `side` ([`fit_tissues`]).
fn fit_tissue(side: &SurfaceSide, tissue: &mut super::Tissue, w: &glam::DAffine3, margin: f64) {
    let axes = w.matrix3 * glam::DMat3::from_quat(tissue.rotation);
    if axes.determinant().abs() < 1e-12 {
        return;
    }
    let from_world = axes.inverse();
    let centre = w.transform_point3(tissue.center);
    // The skin vertices on the outer envelope inside the ellipsoid as it starts: it only
    // shrinks, so no other comes inside.
    let inside = |p: &DVec3, radii: DVec3| (from_world * (*p - centre) / radii).length() < 1.0;
    let (lo, hi) = (
        centre - axes.abs() * tissue.radii,
        centre + axes.abs() * tissue.radii,
    );
    let skin: Vec<DVec3> = side
        .positions()
        .iter()
        .enumerate()
        .filter(|(_, p)| p.cmpge(lo).all() && p.cmple(hi).all() && inside(p, tissue.radii))
        .filter(|(v, _)| side.exposed(*v))
        .map(|(_, p)| *p)
        .collect();
    for _ in 0..TISSUE_ROUNDS {
        let radii = tissue.radii;
        // Per axis, the least log factor any point asks for.
        let mut shrink = DVec3::ZERO;
        let mut ask = |q: DVec3, factor: f64| {
            let r2 = q.length_squared();
            if r2 < 1e-18 || factor >= 1.0 {
                return;
            }
            let f = factor.max(0.5).ln();
            shrink = shrink.min(q * q / r2 * f);
        };
        for p in tissue.mesh(w, 24, 12).positions {
            let Some(s) = side.signed(p, SEARCH_M) else {
                continue;
            };
            let r = (p - centre).length();
            if s > -0.5 * margin && r > 1e-9 {
                ask(from_world * (p - centre), (r - s - margin) / r);
            }
        }
        for p in &skin {
            let q = from_world * (*p - centre);
            let e = (q / radii).length();
            let r = (*p - centre).length();
            if e < 1.0 && r > 1e-9 {
                ask(q, e * (1.0 - margin / r));
            }
        }
        if shrink == DVec3::ZERO {
            break;
        }
        tissue.radii = radii * DVec3::new(shrink.x.exp(), shrink.y.exp(), shrink.z.exp());
    }
}

/// Planes at most one tissue of a walk's frame is cut by ([`tissue_under`]).
const TISSUE_PLANES: usize = 24;

/// Cosine of the angle about a plane's line within which the skin points it keeps out
/// set how far out it lies ([`crate::geometry::carve::Carving::keeping_out`]).
const TISSUE_WINDOW: f64 = 0.9;

/// No plane of [`tissue_under`] comes nearer the tissue's centre than this share of its
/// extent along the plane's normal: a tissue the skin runs through near its middle is left
/// as it is there (and measured out of the skin) rather than cut to a sliver.
const TISSUE_LEAST: f64 = 0.25;

/// Rounds of [`tissue_under`]: a point of the cut mesh still out of the skin (a skin face
/// across the tissue with its corners out of it) adds where it enters the skin.
const TISSUE_CUT_ROUNDS: usize = 3;

/// A tissue's mesh given way to the skin in one pose ([`tissue_under`]).
#[derive(Clone, Debug)]
pub struct TissueUnder {
    /// The ellipsoid's mesh of `(around, rings)`, cut.
    pub mesh: crate::geometry::TriMesh,
    /// Planes it was cut by.
    pub planes: usize,
    /// Skin points the planes did not keep out: too deep in the tissue to cut for
    /// ([`TISSUE_LEAST`]), or beyond the planes' number.
    pub uncovered: usize,
    /// Points of the cut mesh (its vertices, and its faces' points near the skin
    /// [`SURFACE_POINT_SPACING_M`] apart) still outside the skin or less than the margin
    /// under it after the last round.
    pub left_out: usize,
    /// The cut mesh's faces' points near the skin ([`surface_points_near`]), which the
    /// last round measured: what a measure of the faces looks at.
    pub near: Vec<DVec3>,
}

/// `tissue`, its segment at `w`, as a mesh of `(around, rings)` that gives way to the
/// closed skin `side` in the same pose: the ellipsoid cut by planes parallel to its
/// tangent planes in the directions of the exposed skin vertices inside it or within
/// `margin` of it, `margin` short of them ([`crate::geometry::carve::Carving`]), and each
/// vertex drawn along its line to the centre onto the cut. The cut ellipsoid is convex, so
/// its mesh's faces lie in it with its vertices: a fat pad or the viscera flatten where
/// the stifle swings into the flank, and no face of theirs spans the crease, as a dent
/// that followed the skin into it would. The skin's own faces can still cross the cut
/// between their vertices, so the cut mesh's vertices and its faces' points near the skin
/// are measured against the skin, and where one is still out the point where its line to
/// the centre enters the skin is kept out too, for a few rounds.
pub fn tissue_under(
    side: &SurfaceSide,
    tissue: &super::Tissue,
    w: &glam::DAffine3,
    margin: f64,
    (around, rings): (usize, usize),
) -> TissueUnder {
    use crate::geometry::carve::Carving;
    let mut mesh = tissue.mesh(w, around, rings);
    let mut under = TissueUnder {
        mesh: mesh.clone(),
        planes: 0,
        uncovered: 0,
        left_out: 0,
        near: Vec::new(),
    };
    let axes = w.matrix3 * glam::DMat3::from_quat(tissue.rotation);
    if axes.determinant().abs() < 1e-12 {
        return under;
    }
    let from_world = axes.inverse();
    let centre = w.transform_point3(tissue.center);
    let shape = glam::DMat3::from_diagonal(tissue.radii.recip()) * from_world;
    // Grown by the margin, so a skin point just outside is kept out too (to within a
    // fraction of the margin where the ellipsoid is oblique to the point).
    let grown = tissue.radii + DVec3::splat(margin);
    let depth = |p: &DVec3| (from_world * (*p - centre) / grown).length();
    let (lo, hi) = (centre - axes.abs() * grown, centre + axes.abs() * grown);
    let mut keep_out: Vec<(f64, DVec3)> = side
        .positions()
        .iter()
        .enumerate()
        .filter(|(_, p)| p.cmpge(lo).all() && p.cmple(hi).all() && depth(p) < 1.0)
        .filter(|(v, _)| side.exposed(*v))
        .map(|(_, p)| (depth(p), *p))
        .collect();
    // Where a point of the mesh outside the skin or less than `margin` under it enters
    // the skin: along its line to the centre (the first surface met from outside is the
    // outer envelope), else at its closest skin point.
    // The rays are cast once: `may_reach` would cast them again for a point far outside.
    let entry = |p: DVec3| -> Option<DVec3> {
        let outside = side.outside(p);
        if !outside && side.closest_unsigned(p, margin).is_none() {
            return None;
        }
        let to = centre - p;
        if outside && let Some(t) = side.first_hit(p, to.normalize_or_zero(), to.length()) {
            return Some(p + to.normalize_or_zero() * t);
        }
        let near = side.nearest(p, SEARCH_M)?;
        (near.distance > -margin).then(|| side.point(&near))
    };
    let ellipsoid = std::mem::take(&mut mesh.positions);
    for round in 0..TISSUE_CUT_ROUNDS {
        // Deepest first: their planes are set first, and the shallower ones they already
        // keep out need none of their own.
        keep_out.sort_by(|a, b| a.0.total_cmp(&b.0));
        let points: Vec<DVec3> = keep_out.iter().map(|k| k.1).collect();
        let carving = Carving::keeping_out(
            centre,
            shape,
            &points,
            margin,
            TISSUE_WINDOW,
            TISSUE_PLANES,
            TISSUE_LEAST,
        );
        under.mesh.positions = ellipsoid.iter().map(|p| carving.pull_in(*p)).collect();
        under.planes = carving.planes();
        under.uncovered = carving.uncovered();
        under.near = surface_points_near(side, &under.mesh, margin);
        let probes = under.mesh.positions.iter().chain(&under.near);
        let entries: Vec<DVec3> = probes.copied().filter_map(entry).collect();
        under.left_out = entries.len();
        if entries.is_empty() || round + 1 == TISSUE_CUT_ROUNDS {
            break;
        }
        keep_out.extend(entries.into_iter().map(|p| (depth(&p), p)));
    }
    under
}

/// [`cover`] of `model`'s skin over `points`, the markers moved with their vertices.
fn push_over(model: &mut Canonical, points: &[&[DVec3]], options: CoverOptions) -> Covered {
    let mesh = &mut model.skin.mesh;
    let before = mesh.positions.clone();
    let neighbours = mesh.vertex_neighbours();
    let done = cover(
        &mesh.triangles,
        &neighbours,
        &mut mesh.positions,
        points,
        options,
    );
    for k in &mut model.markers {
        let v = k.vertex as usize;
        if let (Some(p), Some(q)) = (model.skin.mesh.positions.get(v), before.get(v)) {
            k.position += *p - *q;
        }
    }
    done
}

/// The skin vertices (increasing) within `reach` metres of any of `components`' surfaces:
/// where a skin drawn a little inside its computed place would let them show.
pub fn skin_close_to(
    skin: &[DVec3],
    components: &[crate::geometry::TriMesh],
    reach: f64,
) -> Vec<u32> {
    let mut all = crate::geometry::TriMesh::default();
    for c in components {
        all.append(c);
    }
    if all.triangles.is_empty() {
        return Vec::new();
    }
    use rayon::prelude::*;
    let bvh = crate::geometry::Bvh::new(&all);
    (0..skin.len() as u32)
        .into_par_iter()
        .filter(|&v| bvh.closest_point(skin[v as usize], reach).is_some())
        .collect()
}

/// A skin vertex inside a component or nearer its surface than a margin: the skin's
/// crease across the middle of a large component triangle (the flank over the belly
/// tissue) leaves every component vertex inside the skin, but not the component.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Dip {
    /// The component (index into the list given).
    pub component: usize,
    /// The skin vertex.
    pub vertex: u32,
    /// The closest point on the component's surface.
    pub point: DVec3,
    /// How far the skin vertex is inside the component, metres (negative: outside it by
    /// less than the margin).
    pub depth: f64,
}

/// Every skin vertex (`skin`) inside one of `components` (closed, outward-wound) or less
/// than `margin` metres outside it, searching `reach` metres into each.
pub fn skin_dips(
    skin: &[DVec3],
    components: &[&crate::geometry::TriMesh],
    margin: f64,
    reach: f64,
) -> Vec<Dip> {
    use rayon::prelude::*;
    components
        .par_iter()
        .enumerate()
        .flat_map_iter(|(c, mesh)| {
            let mut found = Vec::new();
            if mesh.triangles.is_empty() {
                return found;
            }
            let (lo, hi) = mesh.positions.iter().fold(
                (DVec3::splat(f64::MAX), DVec3::splat(f64::MIN)),
                |(lo, hi), p| (lo.min(*p), hi.max(*p)),
            );
            let (lo, hi) = (lo - DVec3::splat(margin), hi + DVec3::splat(margin));
            let side = SurfaceSide::new(mesh);
            for (v, p) in skin.iter().enumerate() {
                if p.cmplt(lo).any() || p.cmpgt(hi).any() {
                    continue;
                }
                if let Some(n) = side.within(*p, reach, margin) {
                    found.push(Dip {
                        component: c,
                        vertex: v as u32,
                        point: side.point(&n),
                        depth: -n.distance,
                    });
                }
            }
            found
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A ball of skin, 10 cm, with a crease 3 cm deep pressed in at +x.
    fn creased_skin() -> SurfaceSide {
        let mut skin = crate::geometry::shapes::ellipsoid_oriented(
            DVec3::ZERO,
            glam::DMat3::IDENTITY,
            DVec3::splat(0.1),
            96,
            48,
        );
        for p in &mut skin.positions {
            let angle = p.normalize().dot(DVec3::X).clamp(-1.0, 1.0).acos();
            *p -= p.normalize() * (0.03 * (-(angle / 0.3).powi(2)).exp());
        }
        SurfaceSide::new(&skin)
    }

    #[test]
    fn a_tissue_the_skin_creases_into_is_cut_under_it_between_its_vertices_too() {
        let side = creased_skin();
        let tissue = |name: &str, center: DVec3, radii: DVec3| super::super::Tissue {
            name: name.into(),
            segment: 0,
            center,
            rotation: glam::DQuat::from_rotation_z(0.3),
            radii,
        };
        let w = glam::DAffine3::IDENTITY;
        let margin = 0.001;
        // Reaches 2.5 cm into the crease at +x and lies well inside elsewhere.
        let pressed = tissue(
            "pressed",
            DVec3::new(0.03, 0.0, 0.0),
            DVec3::new(0.066, 0.05, 0.055),
        );
        let under = tissue_under(&side, &pressed, &w, margin, (24, 12));
        assert!(
            under.planes > 0 && under.uncovered == 0 && under.left_out == 0,
            "{under:?}"
        );
        // Every point of every face, 5 mm apart, not only the vertices, is under the skin.
        let worst = (0..under.mesh.triangles.len())
            .flat_map(|t| under.mesh.triangle_points(t, 0.005))
            .filter_map(|p| side.signed(p, 0.2))
            .fold(f64::NEG_INFINITY, f64::max);
        assert!(
            worst < -0.5 * margin,
            "a face comes to {worst} m of the skin"
        );
        // It flattens where the skin presses and keeps its bulk.
        let whole = pressed.mesh(&w, 24, 12);
        let kept = under.mesh.volume() / whole.volume();
        assert!((0.6..0.97).contains(&kept), "kept {kept} of its volume");
        let far = whole.positions.iter().zip(&under.mesh.positions);
        assert!(far.filter(|(p, _)| p.x < 0.0).all(|(p, q)| p == q));
        // One clear of the skin is left as it is.
        let clear = tissue("clear", DVec3::new(-0.02, 0.0, 0.0), DVec3::splat(0.04));
        let left = tissue_under(&side, &clear, &w, margin, (24, 12));
        assert_eq!(
            (left.planes, left.mesh.positions),
            (0, clear.mesh(&w, 24, 12).positions)
        );
    }

    #[test]
    fn a_tissue_swollen_through_the_skin_gives_way_to_it_and_the_others_stay() {
        let mut m = crate::glb::test_canonical().clone();
        let k = m
            .tissues
            .iter()
            .position(|t| t.name == "barrel")
            .expect("a barrel");
        let reach = |m: &Canonical, name: &str| {
            let side = SurfaceSide::new(&m.skin.mesh);
            let k = m.tissues.iter().position(|t| t.name == name).expect(name);
            let mesh = &m.tissue_meshes_world()[k];
            mesh.positions
                .iter()
                .filter_map(|p| side.signed(*p, SEARCH_M))
                .fold(f64::MIN, f64::max)
        };
        m.tissues[k].radii *= DVec3::new(1.25, 1.0, 1.1);
        assert!(reach(&m, "barrel") > 0.03, "{}", reach(&m, "barrel"));
        let before = m.tissues.clone();
        let (drawn_mm, names) = fit_tissues(&mut m, 0.001);
        assert!(names.contains(&"barrel".to_string()), "{names:?}");
        assert!(drawn_mm > 30.0, "{drawn_mm}");
        // Inside now, with the margin asked for (within a vertex's share of it).
        let r = reach(&m, "barrel");
        assert!(r < -0.0004, "the barrel still reaches {r} m");
        // Drawn in along its axes, about its own centre, the short way most.
        let (a, b) = (before[k].radii, m.tissues[k].radii);
        assert_eq!(m.tissues[k].center, before[k].center);
        assert!(b.cmplt(a + DVec3::splat(1e-12)).all(), "{a} -> {b}");
        // Tissues the skin already held are left as they were.
        for (t, was) in m.tissues.iter().zip(&before) {
            if !names.contains(&t.name) {
                assert_eq!(t.radii, was.radii, "{}", t.name);
            }
        }
        // Settling it again finds nothing more to draw in.
        let (again, _) = fit_tissues(&mut m, 0.001);
        assert!(again < 0.5, "{again}");
    }

    #[test]
    fn a_bone_moved_out_of_the_skin_is_found_by_name_and_distance() {
        let mut m = crate::glb::test_canonical().clone();
        let base = components_outside(&m);
        // Move one cannon bone 30 cm forward: it leaves the leg, into the air in front.
        let k = m
            .bones
            .iter()
            .position(|b| b.name.contains("cannon"))
            .expect("a cannon");
        let name = m.bones[k].name.clone();
        for p in &mut m.bones[k].mesh.positions {
            p.z += 0.3;
        }
        let moved = components_outside(&m);
        assert!(moved.max_mm > base.max_mm + 50.0, "{base:?} {moved:?}");
        assert_eq!(moved.component, format!("bone {name}"));
        assert!(moved.vertices_beyond_limit > base.vertices_beyond_limit);
        // Listed first among the components beyond the limit, with the same distance.
        let first = moved
            .beyond_limit
            .first()
            .expect("a component beyond the limit");
        assert_eq!(first.component, format!("bone {name}"));
        assert_eq!(first.max_mm, moved.max_mm);
        assert!(
            moved
                .beyond_limit
                .windows(2)
                .all(|w| w[0].max_mm >= w[1].max_mm)
        );
        assert!(moved.beyond_limit.iter().all(|c| c.max_mm > LIMIT_MM));
    }

    #[test]
    fn only_the_skin_vertices_within_reach_of_a_component_are_close() {
        let component = crate::geometry::TriMesh::new(
            vec![
                DVec3::new(-0.1, 0.0, -0.1),
                DVec3::new(0.1, 0.0, -0.1),
                DVec3::new(0.0, 0.0, 0.1),
            ],
            vec![[0, 1, 2]],
        );
        let skin = [
            DVec3::new(0.0, 0.004, 0.0),
            DVec3::new(0.0, -0.002, 0.0),
            DVec3::new(1.0, 0.0, 0.0),
            DVec3::new(0.05, 0.0029, -0.05),
        ];
        assert_eq!(skin_close_to(&skin, &[component], 0.003), [1, 3]);
        assert!(skin_close_to(&skin, &[], 0.003).is_empty());
    }

    #[test]
    fn skin_vertices_inside_a_component_or_within_the_margin_of_it_dip() {
        // A ball of 1 cm about the origin, finely faceted.
        let ball = crate::geometry::shapes::ellipsoid(DVec3::ZERO, DVec3::splat(0.01), 64, 32);
        let skin = [
            DVec3::new(0.0, 0.0, 0.005),
            DVec3::new(0.0, 0.0, 0.0105),
            DVec3::new(0.0, 0.0, 0.02),
            DVec3::new(0.5, 0.0, 0.0),
        ];
        let dips = skin_dips(&skin, &[&ball], 0.001, 0.05);
        assert_eq!(dips.len(), 2, "{dips:?}");
        assert_eq!((dips[0].vertex, dips[1].vertex), (0, 1));
        assert!((dips[0].depth - 0.005).abs() < 1e-4, "{dips:?}");
        assert!((dips[1].depth + 0.0005).abs() < 1e-4, "{dips:?}");
        assert!((dips[0].point.z - 0.01).abs() < 1e-4, "{dips:?}");
    }
}
