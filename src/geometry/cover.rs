//! The skin pushed out over what lies under it. Where a bone, muscle or tissue vertex
//! reaches through the skin (or comes within a margin of it), the skin moves out along its
//! normal until it covers it, and the push fades over the surface around, no steeper than a
//! set slope, so the skin rises over the component as a real one stretched over it would
//! instead of tenting at a point.
//!
//! Soft components go the other way (`model::containment::tissue_under`): fat and viscera
//! give way to the skin, so where a pose drags the skin into them they are cut under it.

use super::side::SurfaceSide;
use super::{Keyed, TriMesh};
use glam::DVec3;
use rayon::prelude::*;
use std::collections::BinaryHeap;

/// How the skin is pushed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CoverOptions {
    /// Depth below the skin each covered vertex ends at, metres.
    pub margin: f64,
    /// Fall-off of the push across the surface: metres of push lost per metre of skin.
    pub slope: f64,
    /// Components farther inside than this are not looked at, metres.
    pub reach: f64,
    /// At most this many rounds of find and push (each round's push can uncover little).
    pub passes: usize,
}

impl Default for CoverOptions {
    fn default() -> Self {
        CoverOptions {
            margin: 0.001,
            slope: 0.35,
            reach: 0.05,
            passes: 2,
        }
    }
}

/// What [`cover`] did.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct Covered {
    /// Skin vertices moved.
    pub vertices_moved: usize,
    /// Largest push of a skin vertex, millimetres.
    pub max_push_mm: f64,
    /// Rounds run.
    pub passes: usize,
    /// The vertices a component pushed directly (corners of the triangles it reached
    /// through), sorted: the ones a later relaxation must hold.
    #[serde(skip)]
    pub seeds: Vec<u32>,
}

/// Pushes the skin (`positions` over the closed surface's `triangles`, vertex
/// `neighbours` as [`TriMesh::vertex_neighbours`] gives them) out over every point of
/// `parts` (the components' vertices, same frame).
pub fn cover(
    triangles: &[[u32; 3]],
    neighbours: &[Vec<u32>],
    positions: &mut [DVec3],
    parts: &[&[DVec3]],
    options: CoverOptions,
) -> Covered {
    if triangles.is_empty() {
        return Covered::default();
    }
    let side = SurfaceSide::new(&TriMesh::new(positions.to_vec(), triangles.to_vec()));
    cover_from(&side, neighbours, positions, parts, options)
}

/// [`cover`] of the surface `side` is built on (`positions` as they stand, over its
/// triangles): a caller that has asked it where things lie already spares a build.
pub fn cover_from(
    side: &SurfaceSide,
    neighbours: &[Vec<u32>],
    positions: &mut [DVec3],
    parts: &[&[DVec3]],
    options: CoverOptions,
) -> Covered {
    let mut done = Covered::default();
    let mut moved = vec![false; positions.len()];
    let triangles = side.triangles();
    if triangles.is_empty() || side.positions().len() != positions.len() {
        return done;
    }
    // Only points that came within reach of the skin are looked at again.
    let mut near: Vec<DVec3> = parts.iter().flat_map(|p| p.iter().copied()).collect();
    let mut rebuilt = None;
    for pass in 0..options.passes {
        if pass > 0 {
            rebuilt = Some(SurfaceSide::new(&TriMesh::new(
                positions.to_vec(),
                triangles.to_vec(),
            )));
        }
        let side = rebuilt.as_ref().unwrap_or(side);
        let found: Vec<Option<(usize, f64)>> = near
            .par_iter()
            .map(|p| {
                side.nearest(*p, options.reach)
                    .map(|n| (n.triangle, n.distance + options.margin))
            })
            .collect();
        near = near
            .iter()
            .zip(&found)
            .filter(|(_, f)| f.is_some())
            .map(|(p, _)| *p)
            .collect();
        let needs: Vec<(usize, f64)> = found
            .into_iter()
            .flatten()
            .filter(|(_, need)| *need > 1e-5)
            .collect();
        if needs.is_empty() {
            break;
        }
        done.passes += 1;
        let mut push = vec![0.0; positions.len()];
        for (t, need) in needs {
            for c in triangles[t] {
                done.seeds.push(c);
                let c = c as usize;
                push[c] = f64::max(push[c], need);
            }
        }
        spread(&mut push, positions, neighbours, options.slope);
        let along = directions(side.normals(), &push, neighbours);
        for (i, d) in push.iter().enumerate() {
            if *d > 0.0 {
                positions[i] += along[i] * *d;
                moved[i] = true;
                done.max_push_mm = done.max_push_mm.max(*d * 1e3);
            }
        }
    }
    done.vertices_moved = moved.iter().filter(|m| **m).count();
    done.seeds.sort_unstable();
    done.seeds.dedup();
    done
}

/// Rounds of [`draw_in`]: a corner moved in along the normal at its triangle's worst point
/// moves the triangle's other points only part of the way, so one round fixes part of it.
const DRAW_ROUNDS: usize = 12;

/// Two opposed ways in of [`draw_in`] (unit) whose sum is shorter than this face each
/// other across a thin gap rather than open into a fold.
const FOLD_BISECTOR: f64 = 0.5;

/// Draws a muscle (`part`, a closed mesh) in under the closed surface `side` wherever its
/// surface comes out of it or within `margin` of it, at its corners or between them
/// (points `spacing` apart over each face, [`TriMesh::triangle_points`]): the triangle's corners move in along the
/// surface's normal at its worst point by as much as that point lacks, for a few rounds.
/// Parts farther than `reach` inside are not looked at. Returns how many vertices moved.
/// A muscle's octagonal faces span a slice's length, several centimetres on a long one;
/// where the skin is concave over it (the back of the thigh over the semitendinosus as the
/// hip flexes) a face stands out of it with every corner under it, and the muscle, not
/// the skin, gives way: pushing the skin out over it fills the groove and tears it.
pub fn draw_in(
    side: &SurfaceSide,
    part: &mut TriMesh,
    margin: f64,
    reach: f64,
    spacing: f64,
) -> usize {
    if part.positions.is_empty() || !(spacing.is_finite() && spacing > 0.0) {
        return 0;
    }
    let bulk = part.positions.iter().copied().sum::<DVec3>() / part.positions.len() as f64;
    // How far under the surface a point lacks, and the way in at its closest point.
    let lacks = |p: DVec3| -> Option<(f64, DVec3)> {
        if !side.may_reach(p, margin) {
            return None;
        }
        let near = side.nearest(p, reach)?;
        let need = near.distance + margin;
        (need > 0.0).then(|| (need, -side.normal_at(&near)))
    };
    let mut moved = vec![false; part.positions.len()];
    let mut last = vec![DVec3::ZERO; part.positions.len()];
    // After the first round only triangles with a corner that just moved can lack.
    let mut stirred = vec![true; part.positions.len()];
    // How deep each corner lies (`TriMesh::can_reach`); a round changes it only where it
    // moved.
    let depth_of = |p: DVec3| side.signed(p, reach).unwrap_or(-reach);
    let mut depth: Vec<f64> = part.positions.par_iter().map(|p| depth_of(*p)).collect();
    for round in 0..DRAW_ROUNDS {
        if round > 0 {
            let fresh: Vec<(usize, f64)> = (0..part.positions.len())
                .into_par_iter()
                .filter(|&i| stirred[i])
                .map(|i| (i, depth_of(part.positions[i])))
                .collect();
            for (i, d) in fresh {
                depth[i] = d;
            }
        }
        let need: Vec<([u32; 3], f64, DVec3)> = (0..part.triangles.len())
            .into_par_iter()
            .filter(|&t| part.triangles[t].iter().any(|&v| stirred[v as usize]))
            .filter(|&t| part.can_reach(t, &depth, margin))
            .filter_map(|t| {
                part.triangle_points(t, spacing)
                    .into_iter()
                    .filter_map(lacks)
                    .max_by(|x, y| x.0.total_cmp(&y.0))
                    .map(|(d, dir)| (part.triangles[t], d, dir))
            })
            .collect();
        if need.is_empty() {
            break;
        }
        stirred.fill(false);
        let mut by = vec![(0.0f64, DVec3::ZERO); part.positions.len()];
        for (corners, d, dir) in need {
            for v in corners {
                let b = &mut by[v as usize];
                if d > b.0 {
                    *b = (d, dir);
                }
            }
        }
        for (i, (d, dir)) in by.into_iter().enumerate() {
            if d > 0.0 {
                // In the fold of a flexed joint the nearest skin swaps between the fold's
                // two sides, whose ways in oppose: into the fold (between them), or where
                // they face each other across a thin gap, into the side the muscle's bulk
                // lies in.
                let p = part.positions[i];
                let dir = if dir.dot(last[i]) >= 0.0 {
                    dir
                } else if (dir + last[i]).length() > FOLD_BISECTOR {
                    (dir + last[i]).normalize()
                } else if dir.dot(bulk - p) >= last[i].dot(bulk - p) {
                    dir
                } else {
                    last[i]
                };
                part.positions[i] = p + dir * d;
                last[i] = dir;
                moved[i] = true;
                stirred[i] = true;
            }
        }
    }
    moved.iter().filter(|m| **m).count()
}

/// Rounds of averaging that turn the vertex normals of a pushed region into the
/// directions it is pushed along.
const DIRECTION_ROUNDS: usize = 8;

/// The direction each pushed vertex moves along: its normal averaged with its pushed
/// neighbours' over [`DIRECTION_ROUNDS`] rings, so that the two sides of a crease (where
/// the normals converge) move together instead of into each other.
fn directions(normals: &[DVec3], push: &[f64], neighbours: &[Vec<u32>]) -> Vec<DVec3> {
    let pushed: Vec<usize> = (0..push.len()).filter(|&i| push[i] > 0.0).collect();
    let mut along = normals.to_vec();
    for _ in 0..DIRECTION_ROUNDS {
        let next: Vec<DVec3> = pushed
            .iter()
            .map(|&i| {
                let sum = neighbours[i]
                    .iter()
                    .filter(|&&j| push[j as usize] > 0.0)
                    .fold(along[i], |a, &j| a + along[j as usize]);
                sum.normalize_or(normals[i])
            })
            .collect();
        for (&i, n) in pushed.iter().zip(next) {
            along[i] = n;
        }
    }
    along
}

/// Raises `push` so that no vertex's push falls short of a neighbour's by more than
/// `slope` times the edge between them (the largest pushes spread first, as in Dijkstra's
/// shortest paths), then evens the fall-off once without lowering any seed.
fn spread(push: &mut [f64], positions: &[DVec3], neighbours: &[Vec<u32>], slope: f64) {
    let seeds = push.to_vec();
    let mut heap: BinaryHeap<Keyed<usize>> = push
        .iter()
        .enumerate()
        .filter(|(_, d)| **d > 0.0)
        .map(|(i, d)| Keyed(*d, i))
        .collect();
    while let Some(Keyed(d, i)) = heap.pop() {
        if d < push[i] {
            continue;
        }
        for &j in &neighbours[i] {
            let j = j as usize;
            let reach = d - slope * positions[i].distance(positions[j]);
            if reach > push[j] {
                push[j] = reach;
                heap.push(Keyed(reach, j));
            }
        }
    }
    let cone = push.to_vec();
    for (i, d) in push.iter_mut().enumerate() {
        if cone[i] > 0.0 && !neighbours[i].is_empty() {
            let around: f64 = neighbours[i].iter().map(|&j| cone[j as usize]).sum::<f64>()
                / neighbours[i].len() as f64;
            *d = (0.5 * cone[i] + 0.5 * around).max(seeds[i]);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::shapes;

    fn sphere() -> TriMesh {
        shapes::ellipsoid_oriented(
            DVec3::ZERO,
            glam::DMat3::IDENTITY,
            DVec3::splat(0.1),
            64,
            32,
        )
    }

    #[test]
    fn a_point_through_the_skin_ends_covered_and_the_skin_far_away_stays() {
        let m = sphere();
        let mut p = m.positions.clone();
        let nb = m.vertex_neighbours();
        let poking = [DVec3::new(0.12, 0.0, 0.0), DVec3::new(-0.05, 0.0, 0.0)];
        let done = cover(
            &m.triangles,
            &nb,
            &mut p,
            &[&poking],
            CoverOptions::default(),
        );
        let side = SurfaceSide::new(&TriMesh::new(p.clone(), m.triangles.clone()));
        let s = side.signed(poking[0], 0.1).expect("near");
        assert!(s <= -0.0005, "still {s} m outside after {done:?}");
        assert!(
            done.max_push_mm > 20.0 && done.max_push_mm < 25.0,
            "{done:?}"
        );
        // The far side (beyond the 2 cm push's 6 cm fall-off) has not moved.
        for (a, b) in m.positions.iter().zip(&p) {
            if a.x < 0.0 {
                assert_eq!(a, b);
            }
        }
        // The push fades: no edge rises more steeply than the slope allows, within the
        // smoothing's give.
        let mut steepest: f64 = 0.0;
        for (i, n) in nb.iter().enumerate() {
            for &j in n {
                let j = j as usize;
                let rise = (p[i].length() - m.positions[i].length())
                    - (p[j].length() - m.positions[j].length());
                steepest = steepest.max(rise.abs() / m.positions[i].distance(m.positions[j]));
            }
        }
        assert!(steepest < 0.7, "steepest fall-off {steepest}");
    }

    #[test]
    fn a_muscle_across_a_dent_in_the_skin_is_drawn_in_under_it_between_its_corners_too() {
        // A skin with a 3 cm dent at +x, and a long coarse part lying across it whose
        // middle (vertices and faces) stands out of the dent and whose ends are inside.
        let mut skin = sphere();
        for p in &mut skin.positions {
            let angle = p.normalize().dot(DVec3::X).clamp(-1.0, 1.0).acos();
            *p -= p.normalize() * (0.03 * (-(angle / 0.35).powi(2)).exp());
        }
        let side = SurfaceSide::new(&skin);
        let mut part = shapes::ellipsoid_oriented(
            DVec3::new(0.07, 0.0, 0.0),
            glam::DMat3::IDENTITY,
            DVec3::new(0.012, 0.06, 0.012),
            8,
            6,
        );
        let lacking = |m: &TriMesh| {
            (0..m.triangles.len())
                .flat_map(|t| m.triangle_points(t, 0.005))
                .filter(|p| side.signed(*p, 0.1).is_some_and(|d| d > -0.001 + 1e-9))
                .count()
        };
        assert!(
            lacking(&part) > 0,
            "the part does not come out to begin with"
        );
        let before = part.clone();
        let moved = draw_in(&side, &mut part, 0.001, 0.1, 0.005);
        assert!(moved > 0 && moved < part.positions.len(), "{moved}");
        let worst = (0..part.triangles.len())
            .flat_map(|t| part.triangle_points(t, 0.005))
            .filter_map(|p| side.signed(p, 0.1))
            .fold(f64::NEG_INFINITY, f64::max);
        assert_eq!(lacking(&part), 0, "part of it still comes out: {worst}");
        // Its ends, deep under the skin away from the dent, stay.
        for (p, q) in part.positions.iter().zip(&before.positions) {
            if q.y.abs() > 0.055 {
                assert_eq!(p, q);
            }
        }
    }

    #[test]
    fn points_already_inside_move_nothing() {
        let m = sphere();
        let mut p = m.positions.clone();
        let inside = [DVec3::new(0.0, 0.0, 0.05), DVec3::new(0.03, 0.0, 0.0)];
        let done = cover(
            &m.triangles,
            &m.vertex_neighbours(),
            &mut p,
            &[&inside],
            CoverOptions::default(),
        );
        assert_eq!(done, Covered::default());
        assert!(done.seeds.is_empty());
        assert_eq!(p, m.positions);
    }
}
