//! Whether a morphed or posed skin is whole: no edge torn (stretched or squashed far
//! beyond the body's own change of scale) and no pair of adjacent triangles folded over
//! that was not folded in the canonical. Both compare the skin with the canonical's, vertex
//! for vertex (the same topology).

use crate::geometry::TriMesh;
use glam::DVec3;
use serde::{Deserialize, Serialize};

/// An edge is torn when its length ratio to the canonical's, over the median ratio of all
/// edges, is above this or below its inverse.
pub const TEAR_RATIO: f64 = 4.0;

/// Adjacent triangles are folded when their normals are more than this far apart, degrees.
pub const FOLD_DEG: f64 = 120.0;

/// `skin_quality` of report.json.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct SkinQuality {
    /// Edges whose length ratio to the canonical's, divided by the median ratio, is above
    /// [`TEAR_RATIO`] or below its inverse.
    pub torn_edges: usize,
    /// Adjacent triangle pairs whose normals are more than [`FOLD_DEG`] apart and were not
    /// in the canonical.
    pub new_folds: usize,
    /// The largest edge length ratio over the median ratio (or its inverse, whichever is
    /// larger).
    pub max_edge_ratio: f64,
}

impl SkinQuality {
    /// Whether nothing is torn or folded.
    pub fn whole(&self) -> bool {
        self.torn_edges == 0 && self.new_folds == 0
    }
}

fn normal(p: &[DVec3], t: &[u32; 3]) -> DVec3 {
    let [a, b, c] = t.map(|i| p.get(i as usize).copied().unwrap_or(DVec3::ZERO));
    (b - a).cross(c - a).normalize_or_zero()
}

/// [`SkinQuality`] of `positions` on the canonical skin `rest` (same vertex order). To
/// check many skins on one rest skin, build a [`SkinCheck`] once.
pub fn skin_quality(rest: &TriMesh, positions: &[DVec3]) -> SkinQuality {
    SkinCheck::new(rest).of(positions)
}

/// One interior edge of the rest skin: its vertices, its two triangles, its rest length
/// and whether the triangles were already folded at rest.
#[derive(Clone, Copy, Debug)]
struct RestEdge {
    ends: [u32; 2],
    faces: [u32; 2],
    length: f64,
    folded: bool,
}

/// A rest skin's edges, measured once, for checking every skin of its topology (each
/// morph of a canonical, each frame of a walk).
#[derive(Clone, Debug)]
pub struct SkinCheck {
    triangles: Vec<[u32; 3]>,
    vertices: usize,
    edges: Vec<RestEdge>,
}

/// Whether the normals of triangles `f` at `p` are more than [`FOLD_DEG`] apart.
fn folded(p: &[DVec3], triangles: &[[u32; 3]], f: [u32; 2]) -> bool {
    let n = |k: u32| normal(p, &triangles[k as usize]);
    n(f[0]).dot(n(f[1])) < FOLD_DEG.to_radians().cos()
}

impl SkinCheck {
    /// The check against `rest`.
    pub fn new(rest: &TriMesh) -> SkinCheck {
        let p = &rest.positions;
        let edges = rest
            .interior_edges()
            .into_iter()
            .map(|(ends, faces)| RestEdge {
                ends,
                faces,
                length: p[ends[0] as usize].distance(p[ends[1] as usize]),
                folded: folded(p, &rest.triangles, faces),
            })
            .collect();
        SkinCheck {
            triangles: rest.triangles.clone(),
            vertices: p.len(),
            edges,
        }
    }

    /// One pass over the edges of `positions` (same vertex order as the rest skin; another
    /// count finds nothing): their [`SkinQuality`], and the vertices of every edge whose
    /// length ratio over the median is beyond `spread` either way and, with `folds`, of
    /// every new fold: where a skin is torn, or about to be.
    pub fn inspect(&self, positions: &[DVec3], spread: f64, folds: bool) -> Inspection {
        let mut seen = Inspection {
            quality: SkinQuality::default(),
            suspects: Vec::new(),
            median_ratio: 1.0,
        };
        if positions.len() != self.vertices || self.edges.is_empty() {
            return seen;
        }
        let ratios: Vec<f64> = self
            .edges
            .iter()
            .map(|e| {
                let [a, b] = e.ends.map(|v| positions[v as usize]);
                a.distance(b) / e.length.max(1e-12)
            })
            .collect();
        let mut finite: Vec<f64> = ratios.iter().copied().filter(|r| r.is_finite()).collect();
        if !finite.is_empty() {
            let mid = finite.len() / 2;
            seen.median_ratio = *finite.select_nth_unstable_by(mid, f64::total_cmp).1;
        }
        seen.median_ratio = seen.median_ratio.max(1e-12);
        let q = &mut seen.quality;
        for (e, r) in self.edges.iter().zip(&ratios) {
            let rel = r / seen.median_ratio;
            let edge_spread = if rel.is_finite() && rel > 0.0 {
                rel.max(1.0 / rel)
            } else {
                f64::INFINITY
            };
            if edge_spread > TEAR_RATIO {
                q.torn_edges += 1;
            }
            q.max_edge_ratio = q.max_edge_ratio.max(edge_spread);
            let new_fold = !e.folded && folded(positions, &self.triangles, e.faces);
            if new_fold {
                q.new_folds += 1;
            }
            if edge_spread > spread || (folds && new_fold) {
                seen.suspects.extend(e.ends);
            }
        }
        seen.suspects.sort_unstable();
        seen.suspects.dedup();
        seen
    }

    /// [`SkinQuality`] of `positions` (same vertex order as the rest skin; another count
    /// gives the default, nothing measured).
    pub fn of(&self, positions: &[DVec3]) -> SkinQuality {
        self.inspect(positions, f64::INFINITY, false).quality
    }
}

/// What [`SkinCheck::inspect`] found in a skin.
#[derive(Clone, Debug, PartialEq)]
pub struct Inspection {
    /// Torn edges and new folds.
    pub quality: SkinQuality,
    /// Vertices of the suspect edges and folds, sorted, once each.
    pub suspects: Vec<u32>,
    /// The median edge length ratio to the rest skin's: the body's own change of scale.
    pub median_ratio: f64,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_scaled_skin_is_whole_and_a_pulled_vertex_tears() {
        let rest = crate::glb::test_canonical().skin.mesh.clone();
        let scaled: Vec<DVec3> = rest.positions.iter().map(|p| *p * 0.7).collect();
        let q = skin_quality(&rest, &scaled);
        assert!(q.whole(), "{q:?}");
        assert!((q.max_edge_ratio - 1.0).abs() < 1e-9);
        let mut pulled = rest.positions.clone();
        pulled[100] += DVec3::new(0.0, 0.3, 0.0);
        let q = skin_quality(&rest, &pulled);
        assert!(q.torn_edges >= 3, "{q:?}");
        assert!(q.max_edge_ratio > 4.0);
        // A vertex moved across the opposite edge of its triangle turns it over.
        let mut pushed = rest.positions.clone();
        let t = rest.triangles[500];
        let [a, b, c] = t.map(|i| rest.positions[i as usize]);
        pushed[t[0] as usize] = b + c - a;
        assert!(skin_quality(&rest, &pushed).new_folds >= 1);
    }
}
