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

/// Rings around a group of folds left after the rigid relaxation that are smoothed,
/// tried in turn ([`SkinRelax::unfold`]); the relaxation after takes [`RINGS`]' first
/// more.
const FOLD_RINGS: [usize; 5] = [2, 4, 8, 16, 32];

/// Folds within this many edges of each other are mended as one.
const FOLD_GAP: usize = 4;

/// Smoothing sweeps over a fold's region (a move travels about a ring a sweep). On four
/// posed morphs (walk 0.1 and 0.6, grazing, barn) 20 sweeps left 8 folds and a torn edge,
/// 60 left 6 folds, 150 left 4 and a torn edge (docs/morph.md).
const FOLD_SWEEPS: usize = 60;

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
    /// or new folds, as rigidly as possible; vertices flagged in `pinned` never move.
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

    /// [`SkinRelax::mend`], then [`SkinRelax::unfold`] where folds or tears are left;
    /// vertices in `held` move only with the rigid rounds (markers, whose places the
    /// report measures).
    /// A morph's skin is mended so; an animation's frames only rigidly, since on the
    /// canonical's walk the unfolding cost 40 % more time a frame for one fold less in the
    /// worst frame (docs/benchmarks.md).
    pub fn mend_and_unfold(
        &self,
        check: &SkinCheck,
        positions: &mut [DVec3],
        pinned: &[bool],
        held: &[bool],
    ) -> Mended {
        let mut done = self.mend(check, positions, pinned);
        if positions.len() == self.rest.len() && !done.quality.whole() {
            let flag = |f: &[bool], v: usize| f.get(v).copied().unwrap_or(false);
            let kept: Vec<bool> = (0..positions.len())
                .map(|v| flag(pinned, v) || flag(held, v))
                .collect();
            done.quality = self.unfold(check, positions, &kept, done.quality, &mut done);
        }
        done
    }

    /// Mends the folds and tears the rigid relaxation left. Where a swung forearm's skin
    /// meets the chest's, the zone interpolants ring: a vertex's neighbours 1 cm away are
    /// displaced 3 cm differently, and the relaxation settles in the folded shape. Around
    /// each group of folds and torn edges the displacement is smoothed (the rest shape
    /// kept), then the skin around relaxed rigidly from there; each ring of [`FOLD_RINGS`]
    /// in turn until one leaves fewer of the group's kind (folds, then torn edges) and no
    /// more of the other. Returns the skin's quality after.
    fn unfold(
        &self,
        check: &SkinCheck,
        positions: &mut [DVec3],
        pinned: &[bool],
        mut quality: SkinQuality,
        done: &mut Mended,
    ) -> SkinQuality {
        // The folds first, then the torn edges that are left. Taken both at once, a group
        // whose tear was mended while its fold stayed was done with, and the coarse 90°
        // knee of tests/posture.rs kept 2 folds that this order mends.
        for tears in [false, true] {
            let seen = if tears {
                check.inspect(positions, TEAR_RATIO, false)
            } else {
                check.inspect(positions, f64::INFINITY, true)
            };
            let median = seen.median_ratio;
            for cluster in self.clusters(&seen.suspects, FOLD_GAP) {
                for rings in FOLD_RINGS {
                    let region = self.grow(&cluster, rings);
                    let kept = positions.to_vec();
                    let moved = self.smooth_displacement(positions, &region, pinned);
                    let around = self.grow(&cluster, rings + RINGS[0]);
                    self.relax(positions, &around, pinned, median, rings + RINGS[0]);
                    let now = check.of(positions);
                    let (folds, torn) = (
                        (now.new_folds, quality.new_folds),
                        (now.torn_edges, quality.torn_edges),
                    );
                    let (mended, kept_whole) = if tears { (torn, folds) } else { (folds, torn) };
                    if mended.0 < mended.1 && kept_whole.0 <= kept_whole.1 {
                        quality = now;
                        done.relaxed += moved;
                        done.rounds += 1;
                        break;
                    }
                    positions.copy_from_slice(&kept);
                }
                if quality.whole() {
                    return quality;
                }
            }
        }
        quality
    }

    /// `seeds` (sorted) in groups: two seeds within `gap` edges of each other are in one.
    fn clusters(&self, seeds: &[u32], gap: usize) -> Vec<Vec<u32>> {
        let is_seed = |v: u32| seeds.binary_search(&v).is_ok();
        let mut group = vec![usize::MAX; self.rest.len()];
        // Edges to the group's nearest seed, for the vertices a group has reached.
        let mut dist = vec![usize::MAX; self.rest.len()];
        let mut out: Vec<Vec<u32>> = Vec::new();
        for &s in seeds {
            if group[s as usize] != usize::MAX {
                continue;
            }
            let k = out.len();
            let mut members = Vec::new();
            let mut front = std::collections::VecDeque::from([s]);
            (group[s as usize], dist[s as usize]) = (k, 0);
            while let Some(v) = front.pop_front() {
                // A seed is reached at distance 0 and never nearer: once each.
                if is_seed(v) {
                    members.push(v);
                }
                for &u in &self.neighbours[v as usize] {
                    let du = if is_seed(u) { 0 } else { dist[v as usize] + 1 };
                    let nearer = group[u as usize] != k || du < dist[u as usize];
                    if du <= gap && nearer {
                        (group[u as usize], dist[u as usize]) = (k, du);
                        front.push_back(u);
                    }
                }
            }
            out.push(members);
        }
        out
    }

    /// Sweeps that move each free vertex of `region` to its rest place plus the mean of its
    /// neighbours' displacements: the displacement smoothed, the rest shape kept. Returns
    /// how many vertices moved.
    fn smooth_displacement(&self, p: &mut [DVec3], region: &[bool], pinned: &[bool]) -> usize {
        let free = self.free(region, pinned);
        for _ in 0..FOLD_SWEEPS {
            let snapshot: &[DVec3] = p;
            let moved: Vec<DVec3> = free
                .par_iter()
                .map(|&v| {
                    let nb = &self.neighbours[v];
                    let sum = nb
                        .iter()
                        .map(|&u| snapshot[u as usize] - self.rest[u as usize])
                        .sum::<DVec3>();
                    self.rest[v] + sum / nb.len().max(1) as f64
                })
                .collect();
            for (&v, q) in free.iter().zip(moved) {
                if q.is_finite() {
                    p[v] = p[v].lerp(q, 0.5);
                }
            }
        }
        free.len()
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
    fn a_crumpled_patch_is_unfolded_and_nothing_far_moves() {
        let c = crate::glb::test_canonical();
        let rest = &c.skin.mesh;
        let check = SkinCheck::new(rest);
        let relax = SkinRelax::new(rest);
        // Each vertex within 3 cm of a centre pushed in or out along its normal by turns,
        // as a ringing interpolant displaces it: triangles flip over.
        let centre = 4000usize;
        let normals = rest.vertex_normals();
        let mut p = rest.positions.clone();
        let mut pushed = 0;
        for (v, q) in p.iter_mut().enumerate() {
            let d = rest.positions[v].distance(rest.positions[centre]);
            if d < 0.03 {
                let sign = if v % 2 == 0 { 1.0 } else { -1.0 };
                *q += normals[v] * (sign * 0.012 * (1.0 - d / 0.03));
                pushed += 1;
            }
        }
        let q = check.of(&p);
        assert!(
            q.new_folds >= 3 && q.torn_edges == 0,
            "{q:?} ({pushed} pushed)"
        );
        let before = p.clone();
        // A vertex at the patch's edge held (a marker): it stays where it was.
        let held = (0..p.len())
            .find(|&v| {
                let d = rest.positions[v].distance(rest.positions[centre]);
                (0.024..0.028).contains(&d)
            })
            .unwrap();
        let mut pinned = vec![false; p.len()];
        pinned[held] = true;
        let mut done = Mended::default();
        let after = relax.unfold(&check, &mut p, &pinned, q, &mut done);
        assert_eq!(p[held], before[held], "the held vertex moved");
        assert_eq!(after, check.of(&p));
        assert!(after.whole(), "{after:?} from {q:?}");
        assert!(done.rounds > 0 && done.relaxed > 0, "{done:?}");
        // Only the patch and the rings around it move.
        for (v, (a, b)) in p.iter().zip(&before).enumerate() {
            if rest.positions[v].distance(rest.positions[centre]) > 0.6 {
                assert_eq!(a, b, "vertex {v} far from the patch moved");
            }
        }
    }

    #[test]
    fn folds_near_each_other_are_one_group_and_far_ones_two() {
        let c = crate::glb::test_canonical();
        let relax = SkinRelax::new(&c.skin.mesh);
        let a = 4000u32;
        // Three edges away from `a`, and far away.
        let (two, three) = (relax.grow(&[a], 2), relax.grow(&[a], 3));
        let near = (0..three.len()).find(|&v| three[v] && !two[v]).unwrap() as u32;
        let far = (a + 40_000) % c.skin.mesh.positions.len() as u32;
        let mut seeds = vec![a, near, far];
        seeds.sort_unstable();
        let mut groups = relax.clusters(&seeds, FOLD_GAP);
        for g in &mut groups {
            g.sort_unstable();
        }
        groups.sort();
        let mut together = vec![a, near];
        together.sort_unstable();
        let mut want = vec![together, vec![far]];
        want.sort();
        assert_eq!(groups, want);
        assert_eq!(relax.clusters(&seeds, 0).len(), 3);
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
