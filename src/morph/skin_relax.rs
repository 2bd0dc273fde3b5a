//! Mending a skin where it tears: the inside of a bent knee is squashed and its outside
//! stretched, an armpit is pinched between the chest and a swung limb, beyond what skin
//! does. Where [`SkinCheck::inspect`] finds such edges, the skin around them (a few rings
//! of neighbours) is relaxed as rigidly as possible towards the canonical's own edges
//! (Sorkine and Alexa, "As-rigid-as-possible surface modeling", 2007): each vertex takes a
//! rotation that best maps its rest ring to its present one, and moves to where its
//! neighbours' rotated rest edges put it. The compression is spread over the region
//! instead of crushing a few edges; the region's rim stays put, so the shape around is
//! kept (and so do vertices the caller pins, such as markers pinned to measured points).

use super::skin_quality::{Inspection, SkinCheck, SkinQuality, TEAR_RATIO};
use crate::geometry::TriMesh;
use glam::{DMat3, DQuat, DVec3};
use rayon::prelude::*;

/// Edges beyond this spread (ratio to the median, either way) start a region to mend:
/// below the tear limit, so that what is nearly torn is mended with what is torn.
pub const SUSPECT_SPREAD: f64 = 0.6 * TEAR_RATIO;

/// Rings of neighbours around the suspects that are relaxed, on each of the rounds (each
/// round only if the one before left something torn).
const RINGS: [usize; 3] = [6, 12, 24];

/// Passes of the rounds at most: each after the first starts again from the narrowest
/// ring where an edge is still torn, since a region's rim stays put and a tear can sit
/// just outside the last round's region (inside a draft's 90° knee one edge was 7.6x
/// after the first pass, 4.2x after the second, whole after the third). A pass that does
/// not make the skin better is undone, and ends the mend.
const PASSES: usize = 4;

/// How far each global sweep moves a vertex towards where its neighbours put it: damped,
/// since the undamped Jacobi sweep overshoots around a fold.
const STEP: f64 = 0.6;

/// Passes of neighbour averaging over the rotations of each local step.
const ROTATION_SMOOTHING: usize = 1;

/// Global (position) sweeps per local (rotation) step.
const LOCAL_EVERY: usize = 4;

/// Relaxation sweeps per round, at least three per ring (a move travels about a ring a
/// sweep).
const SWEEPS: usize = 40;

/// What [`SkinRelax::mend`] did.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Mended {
    /// Vertices found on suspect edges or folds at the start.
    pub suspects: usize,
    /// Vertices moved (over all rounds).
    pub relaxed: usize,
    /// Rounds run.
    pub rounds: usize,
    /// The skin's quality when it was done (as [`SkinCheck::of`] would measure it).
    pub quality: SkinQuality,
}

/// The rest skin's neighbourhoods, built once per canonical.
#[derive(Clone, Debug)]
pub struct SkinRelax {
    rest: Vec<DVec3>,
    neighbours: Vec<Vec<u32>>,
    faces_of: Vec<Vec<u32>>,
    triangles: Vec<[u32; 3]>,
    rest_normals: Vec<DVec3>,
}

fn vertex_normal(p: &[DVec3], triangles: &[[u32; 3]], faces: &[u32]) -> DVec3 {
    faces
        .iter()
        .map(|&f| {
            let [a, b, c] = triangles[f as usize].map(|i| p[i as usize]);
            (b - a).cross(c - a)
        })
        .sum::<DVec3>()
        .normalize_or_zero()
}

/// The rotation nearest `m` (its polar factor), or `None` when `m` is singular or a
/// reflection.
fn nearest_rotation(m: DMat3) -> Option<DMat3> {
    let norm = m.to_cols_array().iter().map(|x| x * x).sum::<f64>().sqrt();
    if !(norm.is_finite() && norm > 0.0) {
        return None;
    }
    let mut r = m * (1.0 / norm);
    if r.determinant() <= 1e-9 {
        return None;
    }
    for _ in 0..12 {
        let next = (r + r.inverse().transpose()) * 0.5;
        let change = (next - r)
            .to_cols_array()
            .iter()
            .map(|x| x.abs())
            .sum::<f64>();
        r = next;
        if change < 1e-10 {
            break;
        }
    }
    r.is_finite().then_some(r)
}

/// What round `k` of a pass looks for: suspect edges and new folds, the last, widest
/// round only edges still torn (a crease the rigid relaxation keeps folded would only grow
/// the region).
fn inspect_for(check: &SkinCheck, positions: &[DVec3], round: usize) -> Inspection {
    if round + 1 >= RINGS.len() {
        check.inspect(positions, TEAR_RATIO, false)
    } else {
        check.inspect(positions, SUSPECT_SPREAD, true)
    }
}

impl SkinRelax {
    /// The neighbourhoods of `rest`.
    pub fn new(rest: &TriMesh) -> SkinRelax {
        let mut faces_of: Vec<Vec<u32>> = vec![Vec::new(); rest.positions.len()];
        for (f, t) in rest.triangles.iter().enumerate() {
            for &v in t {
                faces_of[v as usize].push(f as u32);
            }
        }
        SkinRelax {
            rest: rest.positions.clone(),
            neighbours: rest.vertex_neighbours(),
            faces_of,
            triangles: rest.triangles.clone(),
            rest_normals: rest.vertex_normals(),
        }
    }

    /// Mends `positions` (the rest skin's vertex order) where `check` finds suspect edges
    /// or new folds; vertices flagged in `pinned` never move.
    pub fn mend(&self, check: &SkinCheck, positions: &mut [DVec3], pinned: &[bool]) -> Mended {
        let mut seen = inspect_for(check, positions, 0);
        let mut done = Mended {
            suspects: seen.suspects.len(),
            ..Mended::default()
        };
        if positions.len() == self.rest.len() {
            seen = self.rounds(check, positions, pinned, seen, &mut done);
            // Where an edge is still torn, another pass, kept while it makes the skin
            // better: fewer torn edges, or as many and the worst less so.
            let worse = |a: &SkinQuality, b: &SkinQuality| {
                (a.torn_edges, a.max_edge_ratio) >= (b.torn_edges, b.max_edge_ratio)
            };
            for _ in 1..PASSES {
                if seen.quality.torn_edges == 0 {
                    break;
                }
                let (kept, was, counts) = (positions.to_vec(), seen.quality, done);
                let start = inspect_for(check, positions, 0);
                seen = self.rounds(check, positions, pinned, start, &mut done);
                if worse(&seen.quality, &was) {
                    positions.copy_from_slice(&kept);
                    seen.quality = was;
                    done = counts;
                    break;
                }
            }
        }
        done.quality = seen.quality;
        done
    }

    /// The rounds of one pass ([`RINGS`]) from what `seen` found; returns what the last
    /// inspection finds.
    fn rounds(
        &self,
        check: &SkinCheck,
        positions: &mut [DVec3],
        pinned: &[bool],
        mut seen: Inspection,
        done: &mut Mended,
    ) -> Inspection {
        for (round, rings) in RINGS.into_iter().enumerate() {
            if seen.suspects.is_empty() || (round > 0 && seen.quality.whole()) {
                break;
            }
            let region = self.grow(&seen.suspects, rings);
            done.relaxed += self.relax(positions, &region, pinned, seen.median_ratio, rings);
            done.rounds += 1;
            seen = inspect_for(check, positions, round + 1);
        }
        seen
    }

    /// The vertices of `region` that may move: not on its rim, not pinned.
    fn free(&self, region: &[bool], pinned: &[bool]) -> Vec<usize> {
        let rim = |v: usize| self.neighbours[v].iter().any(|&u| !region[u as usize]);
        (0..self.rest.len())
            .filter(|&v| region[v] && !pinned.get(v).copied().unwrap_or(false) && !rim(v))
            .collect()
    }

    /// `seeds` and every vertex within `rings` edges of one.
    fn grow(&self, seeds: &[u32], rings: usize) -> Vec<bool> {
        let mut inside = vec![false; self.rest.len()];
        let mut front: Vec<u32> = seeds.to_vec();
        for &v in seeds {
            inside[v as usize] = true;
        }
        for _ in 0..rings {
            let mut next = Vec::new();
            for &v in &front {
                for &u in &self.neighbours[v as usize] {
                    if !std::mem::replace(&mut inside[u as usize], true) {
                        next.push(u);
                    }
                }
            }
            front = next;
        }
        inside
    }

    /// Jacobi sweeps of the as-rigid-as-possible local and global steps over the free
    /// vertices of `region` (those not on its rim and not pinned); returns how many moved.
    fn relax(
        &self,
        p: &mut [DVec3],
        region: &[bool],
        pinned: &[bool],
        scale: f64,
        rings: usize,
    ) -> usize {
        let free = self.free(region, pinned);
        let members: Vec<usize> = (0..p.len()).filter(|&v| region[v]).collect();
        let mut slot = vec![usize::MAX; p.len()];
        for (k, &v) in members.iter().enumerate() {
            slot[v] = k;
        }
        let mut rotations: Vec<DMat3> = Vec::new();
        for sweep in 0..SWEEPS.max(3 * rings) {
            let snapshot: &[DVec3] = p;
            // The local step (rotations) every few global steps: the rotations change
            // slowly, the positions need the sweeps to travel.
            if sweep % LOCAL_EVERY == 0 {
                let mut own: Vec<DMat3> = members
                    .par_iter()
                    .map(|&v| self.rotation(snapshot, v))
                    .collect();
                // Each rotation averaged with its neighbours': a folded ring's own fit is
                // folded too, the skin around it says how it turned.
                for _ in 0..ROTATION_SMOOTHING {
                    own = members
                        .par_iter()
                        .enumerate()
                        .map(|(k, &v)| {
                            let sum = self.neighbours[v]
                                .iter()
                                .filter_map(|&u| own.get(slot[u as usize]))
                                .fold(own[k], |a, b| a + *b);
                            nearest_rotation(sum).unwrap_or(own[k])
                        })
                        .collect();
                }
                rotations = own;
            }
            let moved: Vec<DVec3> = free
                .par_iter()
                .map(|&v| {
                    let rv = rotations[slot[v]];
                    let nb = &self.neighbours[v];
                    let sum: DVec3 = nb
                        .iter()
                        .map(|&u| {
                            let u = u as usize;
                            let r = match slot[u] {
                                usize::MAX => rv,
                                k => (rv + rotations[k]) * 0.5,
                            };
                            snapshot[u] + r * (self.rest[v] - self.rest[u]) * scale
                        })
                        .sum();
                    sum / nb.len().max(1) as f64
                })
                .collect();
            for (&v, q) in free.iter().zip(moved) {
                if q.is_finite() {
                    p[v] = p[v].lerp(q, STEP);
                }
            }
        }
        free.len()
    }

    /// The rotation that best takes vertex `v`'s rest ring (and normal) to its ring in `p`.
    fn rotation(&self, p: &[DVec3], v: usize) -> DMat3 {
        let outer = |a: DVec3, b: DVec3| DMat3::from_cols(a * b.x, a * b.y, a * b.z);
        let mut s = DMat3::ZERO;
        let mut len2 = 0.0;
        for &u in &self.neighbours[v] {
            let (e, r) = (p[u as usize] - p[v], self.rest[u as usize] - self.rest[v]);
            s += outer(e, r);
            len2 += r.length_squared();
        }
        let n = vertex_normal(p, &self.triangles, &self.faces_of[v]);
        let n0 = self.rest_normals[v];
        s += outer(n, n0) * (len2 / self.neighbours[v].len().max(1) as f64);
        nearest_rotation(s).unwrap_or_else(|| DMat3::from_quat(DQuat::from_rotation_arc(n0, n)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_crushed_patch_is_mended_and_the_rest_stays_put() {
        let c = crate::glb::test_canonical();
        let rest = &c.skin.mesh;
        let check = SkinCheck::new(rest);
        let relax = SkinRelax::new(rest);
        // Pull a ring of vertices into one point: crushed edges and folds.
        let mut p = rest.positions.clone();
        let centre = 4000usize;
        let ring = relax.neighbours[centre].clone();
        for &u in &ring {
            p[u as usize] = p[centre] + (p[u as usize] - p[centre]) * 0.05;
        }
        assert!(!check.of(&p).whole());
        let before = p.clone();
        let far = rest
            .positions
            .iter()
            .enumerate()
            .max_by(|a, b| {
                a.1.distance(rest.positions[centre])
                    .total_cmp(&b.1.distance(rest.positions[centre]))
            })
            .map(|(v, _)| v)
            .unwrap();
        let mut pinned = vec![false; p.len()];
        pinned[ring[0] as usize] = true;
        let done = relax.mend(&check, &mut p, &pinned);
        let q = check.of(&p);
        assert!(q.whole(), "{q:?} after {done:?}");
        assert!(done.suspects > 0 && done.relaxed > 0, "{done:?}");
        assert_eq!(p[far], before[far], "a vertex far away moved");
        assert_eq!(
            p[ring[0] as usize], before[ring[0] as usize],
            "a pinned vertex moved"
        );
        // The mend keeps the surface where it was: nothing moved further than the ring.
        let r = ring
            .iter()
            .map(|&u| rest.positions[u as usize].distance(rest.positions[centre]))
            .fold(0.0, f64::max);
        let worst = p
            .iter()
            .zip(&before)
            .map(|(a, b)| a.distance(*b))
            .fold(0.0, f64::max);
        assert!(worst < 3.0 * r, "moved {worst} m for a ring of {r} m");
    }

    #[test]
    fn a_whole_skin_is_left_alone() {
        let c = crate::glb::test_canonical();
        let rest = &c.skin.mesh;
        let mut p: Vec<DVec3> = rest.positions.iter().map(|x| *x * 0.8).collect();
        let before = p.clone();
        let done = SkinRelax::new(rest).mend(&SkinCheck::new(rest), &mut p, &[]);
        assert_eq!(
            (done.suspects, done.relaxed, done.rounds),
            (0, 0, 0),
            "{done:?}"
        );
        assert!(done.quality.whole(), "{done:?}");
        assert_eq!(p, before);
    }
}
