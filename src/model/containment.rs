//! Whether the components stay inside the skin: every bone, muscle and tissue vertex
//! against the skin surface (closest point and the side of it, by the skin's interpolated
//! normal). A viewer that shows every layer shows a component that pokes through.

use super::Canonical;
use crate::geometry::bvh::Bvh;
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
    /// Component vertices more than [`LIMIT_MM`] outside.
    pub vertices_beyond_limit: usize,
}

/// A component vertex this far outside the skin shows through it, millimetres.
pub const LIMIT_MM: f64 = 5.0;

/// Deeper inside than this a vertex is not looked at closely: no skin within it.
const SEARCH_M: f64 = 0.3;

/// The components of `model` (in the pose its segments stand in) against its skin.
pub fn components_outside(model: &Canonical) -> ComponentsOutside {
    let mut parts: Vec<(String, Vec<DVec3>)> = Vec::new();
    for (b, m) in model.bones.iter().zip(model.bone_meshes_world()) {
        parts.push((format!("bone {}", b.name), m.positions));
    }
    for (k, m) in model.muscles.iter().zip(model.muscle_meshes_world()) {
        parts.push((format!("muscle {}", k.name), m.positions));
    }
    for (t, m) in model.tissues.iter().zip(model.tissue_meshes_world()) {
        parts.push((format!("tissue {}", t.name), m.positions));
    }
    let named: Vec<(&str, &[DVec3])> = parts.iter().map(|(n, p)| (n.as_str(), &p[..])).collect();
    outside_of(&model.skin.mesh, &named)
}

/// Named components' vertices (world frame) against `skin`.
pub fn outside_of(
    skin: &crate::geometry::TriMesh,
    parts: &[(&str, &[DVec3])],
) -> ComponentsOutside {
    let mut out = ComponentsOutside::default();
    if skin.triangles.is_empty() {
        return out;
    }
    let bvh = Bvh::new(skin);
    let normals = skin.vertex_normals();
    for (name, positions) in parts {
        for p in *positions {
            let Some(s) = signed(&bvh, skin, &normals, *p, SEARCH_M) else {
                continue;
            };
            let d = s.distance.max(0.0) * 1e3;
            if d > LIMIT_MM {
                out.vertices_beyond_limit += 1;
            }
            if d > out.max_mm {
                out.max_mm = d;
                out.component = (*name).to_string();
            }
        }
    }
    out
}

/// How far inside the skin [`tuck`] leaves every component, metres: a skin is not thinner.
pub const MARGIN_M: f64 = 0.002;

/// What [`tuck`] moved, and the components against the skin after it.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Tucked {
    /// Skin vertices pushed out over a bone or tissue.
    pub skin_moved: usize,
    /// The largest push, metres.
    pub skin_max_m: f64,
    /// Muscle vertices pulled in under the skin.
    pub muscle_moved: usize,
    /// Every given component against the skin as tucked.
    pub outside: ComponentsOutside,
}

/// Push rounds of [`tuck`] at most: each pushes the skin out by what is still missing,
/// and a bend's skin takes a few (a flexed hind cannon: 12 mm, 8, 4, then none); three
/// keep the walk's cost within its budget.
const ROUNDS: usize = 3;

/// A component's vertices for [`tuck`]: its name and positions (world frame).
pub type Part<'a> = (&'a str, &'a [DVec3]);

/// The vertices of each bone, then each tissue, of `model` at rest that lie within
/// `depth` metres of its skin (or outside it): the only ones a pose can bring through the
/// skin, since the skin follows the bones it is anchored to (§2) everywhere but at the
/// joints, and there by less than the depth chosen.
pub fn near_skin(model: &Canonical, depth: f64) -> Vec<Vec<usize>> {
    let skin = &model.skin.mesh;
    if skin.triangles.is_empty() {
        return Vec::new();
    }
    let bvh = Bvh::new(skin);
    let normals = skin.vertex_normals();
    model
        .bone_meshes_world()
        .iter()
        .chain(&model.tissue_meshes_world())
        .map(|m| {
            (0..m.positions.len())
                .filter(|&i| {
                    signed(&bvh, skin, &normals, m.positions[i], depth)
                        .is_some_and(|s| s.distance > -depth)
                })
                .collect()
        })
        .collect()
}

/// The skin at `skin` (vertex positions over `triangles`, with `neighbours` from
/// [`crate::geometry::TriMesh::vertex_neighbours`]) made to hold the components: where a
/// rigid component's vertex (`rigid`: bones and tissue, which ride their segments) comes
/// within [`MARGIN_M`] of the skin or passes it, the skin is pushed out over it, the push
/// fading over three rings of neighbours; then every muscle vertex (`muscles`, reshaped
/// per pose, named by `muscle_names`) that is outside or nearer than the margin is pulled
/// in to the margin, where a tendon lies under the skin. A walk frame's strands of
/// lower-leg muscle that stand out of a flexed cannon (a muscle reshaped from its
/// attachments spans a bent joint as a chord) end under the skin.
pub fn tuck(
    skin: &mut [DVec3],
    triangles: &[[u32; 3]],
    neighbours: &[Vec<u32>],
    muscles: &mut [Vec<DVec3>],
    muscle_names: &[&str],
    rigid: &[Part],
) -> Tucked {
    let mut out = Tucked::default();
    if triangles.is_empty() {
        return out;
    }
    let mut mesh = crate::geometry::TriMesh::new(skin.to_vec(), triangles.to_vec());
    let mut bvh = Bvh::new(&mesh);
    let mut normals = mesh.vertex_normals();
    for _ in 0..ROUNDS {
        // Each skin vertex's push: toward and past the component vertex that reaches
        // farthest beyond it (along the skin's normal where the vertex is still inside but
        // too near; along the way out where it is through, which holds where a bend has
        // turned the skin's normals).
        let mut push = vec![DVec3::ZERO; skin.len()];
        for (_, part) in rigid {
            for p in *part {
                let Some(d) = signed(&bvh, &mesh, &normals, *p, SEARCH_M) else {
                    continue;
                };
                let need = d.depth_short();
                if need > 0.0 {
                    let dir = if d.distance > 0.0 {
                        (*p - d.point).normalize_or(d.normal)
                    } else {
                        d.normal
                    };
                    for v in triangles[d.triangle] {
                        let k = v as usize;
                        if need > push[k].length() {
                            push[k] = dir * need;
                        }
                    }
                }
            }
        }
        if push.iter().all(|p| *p == DVec3::ZERO) {
            break;
        }
        // Spread over three rings, fading, so the skin bulges smoothly over the bone.
        for _ in 0..3 {
            let was = push.clone();
            for (k, ns) in neighbours.iter().enumerate() {
                for n in ns {
                    let q = was[*n as usize] * 0.6;
                    if q.length_squared() > push[k].length_squared() {
                        push[k] = q;
                    }
                }
            }
        }
        for (k, p) in push.iter().enumerate() {
            if *p != DVec3::ZERO {
                skin[k] += *p;
                out.skin_moved += 1;
                out.skin_max_m = out.skin_max_m.max(p.length());
            }
        }
        mesh = crate::geometry::TriMesh::new(skin.to_vec(), triangles.to_vec());
        bvh = Bvh::new(&mesh);
        normals = mesh.vertex_normals();
    }
    let mut look = |name: &str, d: f64| {
        let mm = d.max(0.0) * 1e3;
        if mm > LIMIT_MM {
            out.outside.vertices_beyond_limit += 1;
        }
        if mm > out.outside.max_mm {
            out.outside.max_mm = mm;
            out.outside.component = name.to_string();
        }
    };
    for (m, name) in muscles.iter_mut().zip(muscle_names) {
        for p in m.iter_mut() {
            let Some(d) = signed(&bvh, &mesh, &normals, *p, SEARCH_M) else {
                continue;
            };
            if d.depth_short() > 0.0 {
                *p = d.point - d.normal * MARGIN_M;
                out.muscle_moved += 1;
            } else {
                look(name, d.distance);
            }
        }
    }
    for (name, part) in rigid {
        for p in *part {
            if let Some(d) = signed(&bvh, &mesh, &normals, *p, SEARCH_M) {
                look(name, d.distance);
            }
        }
    }
    out
}

/// A point's place against the skin.
struct Signed {
    /// Closest skin point.
    point: DVec3,
    /// Skin normal there (unit).
    normal: DVec3,
    /// Distance, positive outside.
    distance: f64,
    triangle: usize,
}

impl Signed {
    /// How much deeper the point must be to lie [`MARGIN_M`] inside (0 when it does).
    fn depth_short(&self) -> f64 {
        (MARGIN_M + self.distance).max(0.0)
    }
}

/// `p` against the skin `mesh` (its `bvh` and vertex `normals`), searching `reach`; `None`
/// when no skin is that near (then it is deep inside). Outside is confirmed by the ray
/// crossings, as in [`components_outside`].
fn signed(
    bvh: &Bvh,
    mesh: &crate::geometry::TriMesh,
    normals: &[DVec3],
    p: DVec3,
    reach: f64,
) -> Option<Signed> {
    let c = bvh.closest_point(p, reach)?;
    let [a, b, d] = mesh.triangles[c.triangle as usize].map(|i| i as usize);
    let w = barycentric(
        c.point,
        mesh.positions[a],
        mesh.positions[b],
        mesh.positions[d],
    );
    let normal = (normals[a] * w.x + normals[b] * w.y + normals[d] * w.z).normalize_or_zero();
    let out = (p - c.point).dot(normal) > 0.0 && crossings(bvh, p).is_multiple_of(2);
    Some(Signed {
        point: c.point,
        normal,
        distance: if out { c.distance } else { -c.distance },
        triangle: c.triangle as usize,
    })
}

/// How many times a ray from `p` (in a fixed direction, oblique to the body's axes)
/// crosses the skin.
fn crossings(bvh: &Bvh, p: DVec3) -> usize {
    let dir = DVec3::new(0.31, 0.87, 0.38).normalize();
    let mut t = 0.0;
    let mut n = 0;
    while let Some(hit) = bvh.cast_ray(p, dir, t, 100.0) {
        n += 1;
        t = hit.t + 1e-7;
        if n > 1000 {
            break;
        }
    }
    n
}

/// Barycentric weights of `p` (on the triangle's plane) for corners `a`, `b`, `c`.
fn barycentric(p: DVec3, a: DVec3, b: DVec3, c: DVec3) -> DVec3 {
    let (v0, v1, v2) = (b - a, c - a, p - a);
    let (d00, d01, d11) = (v0.dot(v0), v0.dot(v1), v1.dot(v1));
    let (d20, d21) = (v2.dot(v0), v2.dot(v1));
    let den = d00 * d11 - d01 * d01;
    if den.abs() < 1e-30 {
        return DVec3::new(1.0, 0.0, 0.0);
    }
    let v = (d11 * d20 - d01 * d21) / den;
    let w = (d00 * d21 - d01 * d20) / den;
    DVec3::new(1.0 - v - w, v, w)
}

#[cfg(test)]
mod tests {
    use super::*;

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
    }

    #[test]
    fn the_rest_skin_tucked_over_its_bones_holds_every_one() {
        let m = crate::glb::test_canonical();
        let meshes: Vec<crate::geometry::TriMesh> = m
            .bone_meshes_world()
            .into_iter()
            .chain(m.tissue_meshes_world())
            .collect();
        let names: Vec<String> = (0..meshes.len()).map(|k| format!("part {k}")).collect();
        let rigid: Vec<Part> = names
            .iter()
            .zip(&meshes)
            .map(|(n, p)| (n.as_str(), &p.positions[..]))
            .collect();
        let before = components_outside(m);
        assert!(before.max_mm > LIMIT_MM, "{before:?}");
        let mut skin = m.skin.mesh.positions.clone();
        let t = tuck(
            &mut skin,
            &m.skin.mesh.triangles,
            &m.skin.mesh.vertex_neighbours(),
            &mut [],
            &[],
            &rigid,
        );
        assert!(t.outside.max_mm <= LIMIT_MM, "{t:?}");
        assert!(t.skin_max_m < 0.03, "{t:?}");
    }
}
