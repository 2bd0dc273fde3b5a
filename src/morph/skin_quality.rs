//! Whether a morphed or posed skin is whole: no edge torn (stretched or squashed far
//! beyond the body's own change of scale) and no pair of adjacent triangles folded over
//! that was not folded in the canonical. Both compare the skin with the canonical's, vertex
//! for vertex (the same topology).

use crate::geometry::TriMesh;
use glam::DVec3;
use serde::{Deserialize, Serialize};
use std::collections::HashMap;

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

/// Each interior edge once, with the two triangles that share it.
fn edges(mesh: &TriMesh) -> Vec<((u32, u32), [usize; 2])> {
    let mut map: HashMap<(u32, u32), Vec<usize>> = HashMap::with_capacity(mesh.triangles.len() * 2);
    for (k, t) in mesh.triangles.iter().enumerate() {
        for e in 0..3 {
            let (a, b) = (t[e], t[(e + 1) % 3]);
            map.entry((a.min(b), a.max(b))).or_default().push(k);
        }
    }
    let mut v: Vec<((u32, u32), [usize; 2])> = map
        .into_iter()
        .filter_map(|(e, f)| match f[..] {
            [a, b] => Some((e, [a, b])),
            _ => None,
        })
        .collect();
    v.sort_unstable_by_key(|(e, _)| *e);
    v
}

fn normal(p: &[DVec3], t: &[u32; 3]) -> DVec3 {
    let [a, b, c] = t.map(|i| p.get(i as usize).copied().unwrap_or(DVec3::ZERO));
    (b - a).cross(c - a).normalize_or_zero()
}

/// [`SkinQuality`] of `positions` on the canonical skin `rest` (same vertex order).
pub fn skin_quality(rest: &TriMesh, positions: &[DVec3]) -> SkinQuality {
    SkinCheck::new(rest).of(positions)
}

/// The edges of a rest skin, found once, for checking many skins on it (animation frames).
pub struct SkinCheck<'a> {
    rest: &'a TriMesh,
    list: Vec<((u32, u32), [usize; 2])>,
}

impl<'a> SkinCheck<'a> {
    /// The check against `rest`.
    pub fn new(rest: &'a TriMesh) -> SkinCheck<'a> {
        SkinCheck {
            rest,
            list: edges(rest),
        }
    }

    /// [`SkinQuality`] of `positions` (same vertex order as the rest skin).
    pub fn of(&self, positions: &[DVec3]) -> SkinQuality {
        quality(self.rest, &self.list, positions)
    }
}

fn quality(rest: &TriMesh, list: &[((u32, u32), [usize; 2])], positions: &[DVec3]) -> SkinQuality {
    if positions.len() != rest.positions.len() || rest.triangles.is_empty() {
        return SkinQuality::default();
    }
    let ratio = |(a, b): (u32, u32)| {
        let r = rest.positions[a as usize].distance(rest.positions[b as usize]);
        let m = positions[a as usize].distance(positions[b as usize]);
        m / r.max(1e-12)
    };
    let ratios: Vec<f64> = list.iter().map(|(e, _)| ratio(*e)).collect();
    let mut sorted: Vec<f64> = ratios.iter().copied().filter(|r| r.is_finite()).collect();
    sorted.sort_by(f64::total_cmp);
    let median = sorted
        .get(sorted.len() / 2)
        .copied()
        .unwrap_or(1.0)
        .max(1e-12);
    let mut q = SkinQuality::default();
    let cos_fold = FOLD_DEG.to_radians().cos();
    for ((_, [f0, f1]), r) in list.iter().zip(&ratios) {
        let rel = r / median;
        let spread = if rel.is_finite() && rel > 0.0 {
            rel.max(1.0 / rel)
        } else {
            f64::INFINITY
        };
        if spread > TEAR_RATIO {
            q.torn_edges += 1;
        }
        if spread > q.max_edge_ratio {
            q.max_edge_ratio = spread;
        }
        let folded = |p: &[DVec3]| {
            normal(p, &rest.triangles[*f0]).dot(normal(p, &rest.triangles[*f1])) < cos_fold
        };
        if folded(positions) && !folded(&rest.positions) {
            q.new_folds += 1;
        }
    }
    q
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
