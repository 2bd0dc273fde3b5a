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
    /// Component vertices more than [`LIMIT_MM`] outside.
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
    let side = SurfaceSide::new(skin);
    for (name, positions) in parts {
        let mut reach: f64 = 0.0;
        for p in *positions {
            let Some(s) = side.signed(*p, SEARCH_M) else {
                continue;
            };
            let d = s.max(0.0) * 1e3;
            if d > LIMIT_MM {
                out.vertices_beyond_limit += 1;
            }
            reach = reach.max(d);
            if d > out.max_mm {
                out.max_mm = d;
                out.component = (*name).to_string();
            }
        }
        if reach > LIMIT_MM {
            out.beyond_limit.push(ComponentReach {
                component: (*name).to_string(),
                max_mm: reach,
            });
        }
    }
    out.beyond_limit
        .sort_by(|a, b| b.max_mm.total_cmp(&a.max_mm));
    out
}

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
    let mesh = &mut model.skin.mesh;
    let before = mesh.positions.clone();
    let neighbours = mesh.vertex_neighbours();
    let done = cover(
        &mesh.triangles,
        &neighbours,
        &mut mesh.positions,
        &views,
        CoverOptions::default(),
    );
    for k in &mut model.markers {
        let v = k.vertex as usize;
        if let (Some(p), Some(q)) = (model.skin.mesh.positions.get(v), before.get(v)) {
            k.position += *p - *q;
        }
    }
    done
}

/// The vertices of each bone, then each tissue, of `model` at rest that lie within
/// `depth` metres of its skin (or outside it): the only ones a pose can bring through the
/// skin, since the skin follows the bones it is anchored to (§2) everywhere but at the
/// joints, and there by less than the depth chosen.
pub fn near_skin(model: &Canonical, depth: f64) -> Vec<Vec<usize>> {
    let skin = &model.skin.mesh;
    if skin.triangles.is_empty() {
        return Vec::new();
    }
    let side = SurfaceSide::new(skin);
    model
        .bone_meshes_world()
        .iter()
        .chain(&model.tissue_meshes_world())
        .map(|m| {
            (0..m.positions.len())
                .filter(|&i| {
                    side.signed(m.positions[i], depth)
                        .is_some_and(|s| s > -depth)
                })
                .collect()
        })
        .collect()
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
}
