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
    girth_over(position, skin, None, id)
}

/// The bones and muscles a tape passes over where they reach through the skin, with the
/// skin's side queries built once for every girth taken on it.
pub struct Under<'a> {
    /// The side queries of the skin the girths are taken on (a band of it will do).
    pub side: &'a crate::geometry::side::SurfaceSide,
    /// The parts, world frame.
    pub parts: &'a [TriMesh],
}

/// [`girth_at`] with the tape over the sections of `under` too
/// ([`section_perimeter_over`]): the girth of the skin once it is pushed over them.
pub fn girth_over(
    position: &dyn Fn(&str) -> Option<DVec3>,
    skin: &TriMesh,
    under: Option<&Under>,
    id: &str,
) -> Option<f64> {
    if skin.triangles.is_empty() {
        return None;
    }
    let (point, normal, radius) = girth_station_at(position, id)?;
    section_perimeter_over(skin, under, point, normal, radius)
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
    section_perimeter_over(mesh, None, point, normal, radius)
}

/// [`section_perimeter`] of `mesh` with a tape that also passes over the bones and
/// muscles `under` where they reach through it, as it passes over the skin pushed over
/// them ([`crate::geometry::cover`] with its default options): a part's vertex `h`
/// outside the skin (by the skin's normal at its closest point, so `mesh` may be a band
/// of the skin about the section), `d` off the plane, raises the skin in the plane by
/// `h + margin - slope × d`.
pub fn section_perimeter_over(
    mesh: &TriMesh,
    under: Option<&Under>,
    point: DVec3,
    normal: DVec3,
    radius: f64,
) -> Option<f64> {
    let n = normal.normalize_or(DVec3::Z);
    let u = n.any_orthonormal_vector();
    let v = n.cross(u);
    let mut pts = section_points(mesh, point, n, radius);
    if pts.len() < 3 {
        return None;
    }
    if let Some(Under { side, parts }) = under {
        let push = crate::geometry::cover::CoverOptions::default();
        // Farther off the plane than this a part cannot raise the skin in it.
        let slab = push.reach / push.slope.max(1e-3);
        let near = parts
            .iter()
            .flat_map(|m| m.positions.iter().copied())
            .filter(|p| (*p - point).dot(n).abs() < slab && p.distance(point) < radius);
        for p in near {
            let Some(c) = side.closest_unsigned(p, push.reach) else {
                continue;
            };
            let (q, out) = (side.point(&c), side.normal_at(&c));
            let d = (q - point).dot(n).abs();
            let rise = (p - q).dot(out) + push.margin - push.slope * d;
            if rise > 0.0 {
                let x = q - point;
                let along = DVec2::new(out.dot(u), out.dot(v)).normalize_or_zero();
                pts.push(DVec2::new(x.dot(u), x.dot(v)) + along * rise);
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

/// Where `mesh`'s edges cross the plane through `point` with unit `n`, within `radius`
/// of `point`, in a frame of the plane fixed by `n`.
fn section_points(mesh: &TriMesh, point: DVec3, n: DVec3, radius: f64) -> Vec<DVec2> {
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
    pts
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

    #[test]
    fn a_tape_passes_over_a_part_through_the_section_and_not_over_one_beside_it() {
        use crate::geometry::shapes::ellipsoid;
        use std::f64::consts::PI;
        // A body of radius 0.5 m cut across its long axis: 2π·0.5 m around.
        let body = ellipsoid(DVec3::ZERO, DVec3::new(0.5, 0.5, 2.0), 256, 64);
        let alone = section_perimeter(&body, DVec3::ZERO, DVec3::Z, 1.0).expect("section");
        assert!((alone - PI).abs() < 0.002, "{alone}");
        // A rib 0.1 m out of the side, in the plane, lengthens the tape by its detour.
        let rib = ellipsoid(DVec3::new(0.55, 0.0, 0.0), DVec3::splat(0.05), 24, 12);
        let side = crate::geometry::side::SurfaceSide::new(&body);
        let over = |part: TriMesh| {
            let parts = [part];
            let under = Under {
                side: &side,
                parts: &parts,
            };
            section_perimeter_over(&body, Some(&under), DVec3::ZERO, DVec3::Z, 1.0)
                .expect("section")
        };
        let over_rib = over(rib);
        assert!(over_rib > alone + 0.01, "{over_rib} against {alone}");
        // The same part 0.3 m along the body, out of the plane, is not under the tape.
        let beside = ellipsoid(DVec3::new(0.55, 0.0, 0.3), DVec3::splat(0.05), 24, 12);
        assert_eq!(over(beside), alone);
    }
}
