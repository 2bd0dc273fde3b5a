//! Tape measurements taken on a model, as a vet would take them on the animal
//! (protocols/tape.csv): heights to the ground, straight lengths and widths between
//! landmarks, and girths as the perimeter of the skin's cross-section (the convex hull of
//! the section, since a tape bridges hollows).

use crate::geometry::TriMesh;
use crate::model::Canonical;
use crate::protocol;
use glam::{DVec2, DVec3};

/// Every tape measurement of `model`, metres, in protocol order; `None` where it cannot be
/// taken (a girth on a model without skin).
pub fn tape(model: &Canonical) -> Vec<Option<f64>> {
    measure(model, true)
}

/// The heights, lengths and widths of [`tape`], without the girths (which cut the skin and
/// cost milliseconds): `None` for girths.
pub fn linear(model: &Canonical) -> Vec<Option<f64>> {
    measure(model, false)
}

/// Every tape measurement between the landmarks at `position` (by marker id; world frame,
/// ground at y = 0), girths on `skin` (`None` for girths without one): what [`tape`]
/// measures, for a skin and markers not (or not yet) put together in a model.
pub fn tape_at(
    position: &dyn Fn(&str) -> Option<DVec3>,
    skin: Option<&TriMesh>,
) -> Vec<Option<f64>> {
    let girth = |id: &str| girth_at(position, skin?, id);
    protocol::tape()
        .iter()
        .map(|t| {
            let l: Vec<DVec3> = t.landmarks.iter().filter_map(|id| position(id)).collect();
            match (t.kind.as_str(), l.as_slice()) {
                ("height", [a]) => Some(a.y),
                ("height", [a, b]) => Some(a.y - b.y),
                ("length" | "width", [a, b]) => Some(a.distance(*b)),
                ("girth", _) => girth(&t.id),
                _ => None,
            }
        })
        .collect()
}

fn measure(model: &Canonical, girths: bool) -> Vec<Option<f64>> {
    let pos = |id: &str| model.marker(id).map(|m| m.position);
    tape_at(&pos, Some(&model.skin.mesh).filter(|_| girths))
}

/// A girth of the protocol measured on the skin.
pub fn girth(model: &Canonical, id: &str) -> Option<f64> {
    girth_at(
        &|id: &str| model.marker(id).map(|m| m.position),
        &model.skin.mesh,
        id,
    )
}

/// Girth `id` on `skin`, at the landmarks at `position`.
pub fn girth_at(position: &dyn Fn(&str) -> Option<DVec3>, skin: &TriMesh, id: &str) -> Option<f64> {
    if skin.triangles.is_empty() {
        return None;
    }
    let (point, normal, radius) = girth_station_at(position, id)?;
    section_perimeter(skin, point, normal, radius)
}

/// Where girth `id` is taken on `model`: a point of the section's plane, its normal, and
/// how far from the point the section may reach. `None` for an id that is not a girth or
/// a model without its landmarks.
pub fn girth_station(model: &Canonical, id: &str) -> Option<(DVec3, DVec3, f64)> {
    girth_station_at(&|id: &str| model.marker(id).map(|m| m.position), id)
}

/// [`girth_station`] with the landmarks at `position`.
fn girth_station_at(
    position: &dyn Fn(&str) -> Option<DVec3>,
    id: &str,
) -> Option<(DVec3, DVec3, f64)> {
    let pos = position;
    let size = pos("withers").map_or(0.05, |w| w.y.abs().max(0.05));
    let (point, normal, radius) = match id {
        "heart_girth" => (pos("xiphoid")?, DVec3::Z, 0.6 * size),
        "neck_circumference" => {
            let c = (pos("l_c3")? + pos("r_c3")?) * 0.5;
            let up = (pos("l_atlas_wing")? + pos("r_atlas_wing")?) * 0.5
                - (pos("l_c6")? + pos("r_c6")?) * 0.5;
            (c, up.normalize_or(DVec3::Z), 0.25 * size)
        }
        "fore_cannon_circumference" => {
            let c = (pos("l_fore_splint_head")? + pos("l_fore_fetlock")?) * 0.5
                - DVec3::new(0.02 * size, 0.0, 0.0);
            (c, DVec3::Y, 0.06 * size)
        }
        "hind_cannon_circumference" => {
            let c = (pos("l_hind_splint_head")? + pos("l_hind_fetlock")?) * 0.5
                - DVec3::new(0.02 * size, 0.0, 0.0);
            (c, DVec3::Y, 0.06 * size)
        }
        _ => return None,
    };
    Some((point, normal, radius))
}

/// Perimeter of the convex hull of the skin's section by the plane through `point` with
/// `normal`, keeping section points within `radius` of `point`.
pub fn section_perimeter(mesh: &TriMesh, point: DVec3, normal: DVec3, radius: f64) -> Option<f64> {
    let n = normal.normalize_or(DVec3::Z);
    let u = n.any_orthonormal_vector();
    let v = n.cross(u);
    let mut pts: Vec<DVec2> = Vec::new();
    for t in 0..mesh.triangles.len() {
        let c = mesh.corners(t);
        let d: Vec<f64> = c.iter().map(|p| (*p - point).dot(n)).collect();
        for k in 0..3 {
            let (a, b) = (k, (k + 1) % 3);
            if (d[a] < 0.0) != (d[b] < 0.0) {
                let x = c[a] + (c[b] - c[a]) * (d[a] / (d[a] - d[b]));
                if x.distance(point) <= radius {
                    let q = x - point;
                    pts.push(DVec2::new(q.dot(u), q.dot(v)));
                }
            }
        }
    }
    let hull = convex_hull(pts);
    if hull.len() < 3 {
        return None;
    }
    Some(
        (0..hull.len())
            .map(|i| hull[i].distance(hull[(i + 1) % hull.len()]))
            .sum(),
    )
}

/// Andrew's monotone chain.
fn convex_hull(mut p: Vec<DVec2>) -> Vec<DVec2> {
    p.sort_by(|a, b| a.x.total_cmp(&b.x).then(a.y.total_cmp(&b.y)));
    p.dedup();
    if p.len() < 3 {
        return p;
    }
    let cross = |o: DVec2, a: DVec2, b: DVec2| (a - o).perp_dot(b - o);
    let mut lower: Vec<DVec2> = Vec::new();
    for q in &p {
        while lower.len() >= 2 && cross(lower[lower.len() - 2], lower[lower.len() - 1], *q) <= 0.0 {
            lower.pop();
        }
        lower.push(*q);
    }
    let mut upper: Vec<DVec2> = Vec::new();
    for q in p.iter().rev() {
        while upper.len() >= 2 && cross(upper[upper.len() - 2], upper[upper.len() - 1], *q) <= 0.0 {
            upper.pop();
        }
        upper.push(*q);
    }
    lower.pop();
    upper.pop();
    lower.extend(upper);
    lower
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hull_of_a_square_with_inner_points() {
        let pts = vec![
            DVec2::new(0.0, 0.0),
            DVec2::new(1.0, 0.0),
            DVec2::new(1.0, 1.0),
            DVec2::new(0.0, 1.0),
            DVec2::new(0.5, 0.5),
            DVec2::new(0.2, 0.7),
        ];
        let h = convex_hull(pts);
        assert_eq!(h.len(), 4);
    }
}
