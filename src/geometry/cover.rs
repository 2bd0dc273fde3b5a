//! The skin pushed out over what lies under it. Where a bone, muscle or tissue vertex
//! reaches through the skin (or comes within a margin of it), the skin moves out along its
//! normal until it covers it, and the push fades over the surface around, no steeper than a
//! set slope, so the skin rises over the component as a real one stretched over it would
//! instead of tenting at a point.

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
    let mut done = Covered::default();
    let mut moved = vec![false; positions.len()];
    if triangles.is_empty() {
        return done;
    }
    // Only points that came within reach of the skin are looked at again.
    let mut near: Vec<DVec3> = parts.iter().flat_map(|p| p.iter().copied()).collect();
    for _ in 0..options.passes {
        let side = SurfaceSide::new(&TriMesh::new(positions.to_vec(), triangles.to_vec()));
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
