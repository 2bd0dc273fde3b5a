//! A bounding-volume hierarchy over triangles, for the two queries the canonical builder
//! needs: the nearest ray hit (feature vertices, §2: rays shot from components along their
//! normals to the skin) and the closest point (marker vertices, §2: anchored to the closest
//! point of the nearest bone or muscle surface).

use super::mesh::TriMesh;
use glam::DVec3;

/// A ray hit: distance along the (unit) direction, the triangle, and barycentrics (u, v)
/// of the hit for the triangle's second and third corners.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RayHit {
    /// Distance from the ray origin to the hit.
    pub t: f64,
    /// Index of the triangle hit, in the order given to [`Bvh::new`].
    pub triangle: u32,
    /// Barycentric weight of the triangle's second corner.
    pub u: f64,
    /// Barycentric weight of the triangle's third corner.
    pub v: f64,
}

/// The closest point on the triangles to a query point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ClosestPoint {
    /// The point on the surface.
    pub point: DVec3,
    /// Its distance to the query.
    pub distance: f64,
    /// The triangle it lies on.
    pub triangle: u32,
}

#[derive(Clone, Debug)]
struct Node {
    lo: DVec3,
    hi: DVec3,
    /// Leaf: first triangle index into `order`, count > 0. Inner: left child at `start`,
    /// right child at `start + 1`... stored as explicit children.
    start: u32,
    count: u32,
    left: u32,
    right: u32,
}

/// A median-split BVH over a triangle soup.
#[derive(Clone, Debug)]
pub struct Bvh {
    tris: Vec<[DVec3; 3]>,
    /// Each triangle's plane (unit normal, offset), to skip one that cannot be nearer.
    planes: Vec<(DVec3, f64)>,
    order: Vec<u32>,
    nodes: Vec<Node>,
}

const LEAF: usize = 4;

impl Bvh {
    /// Builds the hierarchy over all triangles of `mesh`.
    pub fn new(mesh: &TriMesh) -> Self {
        let tris: Vec<[DVec3; 3]> = (0..mesh.triangles.len()).map(|t| mesh.corners(t)).collect();
        let mut order: Vec<u32> = (0..tris.len() as u32).collect();
        let centroids: Vec<DVec3> = tris.iter().map(|t| (t[0] + t[1] + t[2]) / 3.0).collect();
        let mut nodes = Vec::new();
        if !tris.is_empty() {
            build(&tris, &centroids, &mut order, 0, &mut nodes);
        }
        let planes = tris.iter().map(plane).collect();
        Self {
            tris,
            planes,
            order,
            nodes,
        }
    }

    /// Number of triangles indexed.
    pub fn len(&self) -> usize {
        self.tris.len()
    }

    /// True when there are no triangles.
    pub fn is_empty(&self) -> bool {
        self.tris.is_empty()
    }

    /// The nearest hit along `dir` (need not be unit) within `max_t` (in units of |dir|
    /// normalised), ignoring hits closer than `min_t`.
    pub fn cast_ray(&self, origin: DVec3, dir: DVec3, min_t: f64, max_t: f64) -> Option<RayHit> {
        let dir = dir.normalize_or_zero();
        if self.nodes.is_empty() || dir == DVec3::ZERO {
            return None;
        }
        let inv = DVec3::new(1.0 / dir.x, 1.0 / dir.y, 1.0 / dir.z);
        let mut best: Option<RayHit> = None;
        let mut limit = max_t;
        let mut stack = vec![0u32];
        while let Some(n) = stack.pop() {
            let node = &self.nodes[n as usize];
            if !slab(node.lo, node.hi, origin, inv, limit) {
                continue;
            }
            if node.count > 0 {
                for &ti in &self.order[node.start as usize..(node.start + node.count) as usize] {
                    let hit = ray_triangle(origin, dir, &self.tris[ti as usize]);
                    if let Some((t, u, v)) = hit.filter(|h| h.0 >= min_t && h.0 < limit) {
                        limit = t;
                        best = Some(RayHit {
                            t,
                            triangle: ti,
                            u,
                            v,
                        });
                    }
                }
            } else {
                stack.push(node.left);
                stack.push(node.right);
            }
        }
        best
    }

    /// Every hit along `dir` (need not be unit) nearer than `max_t`, nearest first, hits
    /// at the same distance in the order [`Bvh::cast_ray`] meets them: one walk of the
    /// tree for what casting again past each hit finds one at a time.
    pub fn ray_hits(&self, origin: DVec3, dir: DVec3, max_t: f64) -> Vec<RayHit> {
        let dir = dir.normalize_or_zero();
        let mut hits: Vec<(usize, RayHit)> = Vec::new();
        if self.nodes.is_empty() || dir == DVec3::ZERO {
            return Vec::new();
        }
        let inv = DVec3::new(1.0 / dir.x, 1.0 / dir.y, 1.0 / dir.z);
        let mut stack = vec![0u32];
        while let Some(n) = stack.pop() {
            let node = &self.nodes[n as usize];
            if !slab(node.lo, node.hi, origin, inv, max_t) {
                continue;
            }
            if node.count > 0 {
                for &ti in &self.order[node.start as usize..(node.start + node.count) as usize] {
                    let hit = ray_triangle(origin, dir, &self.tris[ti as usize]);
                    if let Some((t, u, v)) = hit.filter(|h| h.0 >= 0.0 && h.0 < max_t) {
                        let triangle = ti;
                        hits.push((hits.len(), RayHit { t, triangle, u, v }));
                    }
                }
            } else {
                stack.push(node.left);
                stack.push(node.right);
            }
        }
        hits.sort_by(|a, b| a.1.t.total_cmp(&b.1.t).then(a.0.cmp(&b.0)));
        hits.into_iter().map(|h| h.1).collect()
    }

    /// The closest point on any triangle to `p`, searching no farther than `max_dist`.
    pub fn closest_point(&self, p: DVec3, max_dist: f64) -> Option<ClosestPoint> {
        let root = self.nodes.first()?;
        let mut best: Option<ClosestPoint> = None;
        let mut limit2 = max_dist * max_dist;
        // Each node waits with the squared distance to its box, computed once: it is
        // looked at only if that is still within the bound when it comes off the stack.
        let mut stack = Stack::new();
        stack.push(box_distance2(p, root), 0);
        while let Some((d2, n)) = stack.pop() {
            if d2 > limit2 {
                continue;
            }
            let node = &self.nodes[n as usize];
            if node.count > 0 {
                for &ti in &self.order[node.start as usize..(node.start + node.count) as usize] {
                    // A triangle whose plane lies beyond the bound cannot hold a nearer
                    // point; the slack keeps rounding from dropping a tie.
                    let (normal, offset) = self.planes[ti as usize];
                    let h = normal.dot(p) - offset;
                    if h * h > limit2 * PLANE_SLACK {
                        continue;
                    }
                    let q = closest_on_triangle(p, &self.tris[ti as usize]);
                    let d2 = (q - p).length_squared();
                    if d2 <= limit2 {
                        limit2 = d2;
                        best = Some(ClosestPoint {
                            point: q,
                            distance: d2.sqrt(),
                            triangle: ti,
                        });
                    }
                }
            } else {
                // Visit the nearer child first so the bound shrinks sooner.
                let da = box_distance2(p, &self.nodes[node.left as usize]);
                let db = box_distance2(p, &self.nodes[node.right as usize]);
                if da < db {
                    stack.push(db, node.right);
                    stack.push(da, node.left);
                } else {
                    stack.push(da, node.left);
                    stack.push(db, node.right);
                }
            }
        }
        best
    }
}

/// A triangle is skipped when the square of its plane's distance exceeds the bound's by
/// more than this factor: far above a float's rounding, far below what a skip saves.
const PLANE_SLACK: f64 = 1.0 + 1e-9;

/// Squared distance from `p` to a node's box (0 inside it).
fn box_distance2(p: DVec3, node: &Node) -> f64 {
    (p.clamp(node.lo, node.hi) - p).length_squared()
}

/// The unit normal and offset of a triangle's plane (zero for a degenerate one, which
/// is then never skipped).
fn plane(t: &[DVec3; 3]) -> (DVec3, f64) {
    let n = (t[1] - t[0]).cross(t[2] - t[0]).normalize_or_zero();
    (n, n.dot(t[0]))
}

/// The nodes waiting in a closest-point search, on the call's own stack: a median-split
/// tree over at most `u32::MAX` triangles is at most 32 levels deep, and a depth-first
/// walk holds at most one waiting sibling per level.
struct Stack {
    items: [(f64, u32); 64],
    len: usize,
}

impl Stack {
    fn new() -> Self {
        Stack {
            items: [(0.0, 0); 64],
            len: 0,
        }
    }

    fn push(&mut self, d2: f64, node: u32) {
        self.items[self.len] = (d2, node);
        self.len += 1;
    }

    fn pop(&mut self) -> Option<(f64, u32)> {
        self.len = self.len.checked_sub(1)?;
        Some(self.items[self.len])
    }
}

/// Subtrees over at least this many triangles build their halves in parallel.
const PARALLEL_BUILD: usize = 8192;

/// Builds the subtree over `order` (the triangles `base..base + order.len()` of the final
/// order) into `nodes`, numbered depth first from `nodes.len()` (a node, its left subtree,
/// then its right), and returns its root. Large halves are built on their own and
/// appended renumbered: the same tree as one pass would build.
fn build(
    tris: &[[DVec3; 3]],
    centroids: &[DVec3],
    order: &mut [u32],
    base: usize,
    nodes: &mut Vec<Node>,
) -> u32 {
    let (mut lo, mut hi) = (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY));
    for &i in order.iter() {
        for p in &tris[i as usize] {
            lo = lo.min(*p);
            hi = hi.max(*p);
        }
    }
    let me = nodes.len() as u32;
    nodes.push(Node {
        lo,
        hi,
        start: base as u32,
        count: 0,
        left: 0,
        right: 0,
    });
    if order.len() <= LEAF {
        nodes[me as usize].count = order.len() as u32;
        return me;
    }
    let ext = hi - lo;
    let axis = if ext.x >= ext.y && ext.x >= ext.z {
        0
    } else if ext.y >= ext.z {
        1
    } else {
        2
    };
    let mid = order.len() / 2;
    order.select_nth_unstable_by(mid, |a, b| {
        centroids[*a as usize][axis]
            .total_cmp(&centroids[*b as usize][axis])
            .then(a.cmp(b))
    });
    let parallel = order.len() >= PARALLEL_BUILD;
    let (l, r) = order.split_at_mut(mid);
    let (left, right) = if parallel {
        let (ln, rn) = rayon::join(
            || {
                let mut v = Vec::new();
                build(tris, centroids, l, base, &mut v);
                v
            },
            || {
                let mut v = Vec::new();
                build(tris, centroids, r, base + mid, &mut v);
                v
            },
        );
        (append(nodes, ln), append(nodes, rn))
    } else {
        let left = build(tris, centroids, l, base, nodes);
        (left, build(tris, centroids, r, base + mid, nodes))
    };
    nodes[me as usize].left = left;
    nodes[me as usize].right = right;
    me
}

/// Appends a subtree numbered from 0 to `nodes`, renumbering its inner nodes' children;
/// returns its root's new number.
fn append(nodes: &mut Vec<Node>, subtree: Vec<Node>) -> u32 {
    let offset = nodes.len() as u32;
    nodes.extend(subtree.into_iter().map(|mut n| {
        if n.count == 0 {
            n.left += offset;
            n.right += offset;
        }
        n
    }));
    offset
}

fn slab(lo: DVec3, hi: DVec3, o: DVec3, inv: DVec3, max_t: f64) -> bool {
    let t1 = (lo - o) * inv;
    let t2 = (hi - o) * inv;
    let tmin = t1.min(t2).max_element().max(0.0);
    let tmax = t1.max(t2).min_element().min(max_t);
    // NaN from 0 * inf (ray in a slab plane) compares false: treat as a hit to stay safe.
    tmin <= tmax || tmin.is_nan() || tmax.is_nan()
}

/// Möller–Trumbore, two-sided. Returns (t, u, v).
fn ray_triangle(o: DVec3, d: DVec3, tri: &[DVec3; 3]) -> Option<(f64, f64, f64)> {
    let e1 = tri[1] - tri[0];
    let e2 = tri[2] - tri[0];
    let p = d.cross(e2);
    let det = e1.dot(p);
    if det.abs() < 1e-15 {
        return None;
    }
    let inv = 1.0 / det;
    let s = o - tri[0];
    let u = s.dot(p) * inv;
    if !(0.0..=1.0).contains(&u) {
        return None;
    }
    let q = s.cross(e1);
    let v = d.dot(q) * inv;
    if v < 0.0 || u + v > 1.0 {
        return None;
    }
    Some((e2.dot(q) * inv, u, v))
}

/// Closest point on a triangle (Ericson, Real-Time Collision Detection §5.1.5).
pub fn closest_on_triangle(p: DVec3, tri: &[DVec3; 3]) -> DVec3 {
    let [a, b, c] = *tri;
    let ab = b - a;
    let ac = c - a;
    let ap = p - a;
    let d1 = ab.dot(ap);
    let d2 = ac.dot(ap);
    if d1 <= 0.0 && d2 <= 0.0 {
        return a;
    }
    let bp = p - b;
    let d3 = ab.dot(bp);
    let d4 = ac.dot(bp);
    if d3 >= 0.0 && d4 <= d3 {
        return b;
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        return a + ab * (d1 / (d1 - d3));
    }
    let cp = p - c;
    let d5 = ab.dot(cp);
    let d6 = ac.dot(cp);
    if d6 >= 0.0 && d5 <= d6 {
        return c;
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        return a + ac * (d2 / (d2 - d6));
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        return b + (c - b) * ((d4 - d3) / ((d4 - d3) + (d5 - d6)));
    }
    let denom = 1.0 / (va + vb + vc);
    a + ab * (vb * denom) + ac * (vc * denom)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::shapes;
    use proptest::prelude::*;

    fn sphere() -> TriMesh {
        shapes::ellipsoid(DVec3::ZERO, DVec3::ONE, 64, 32)
    }

    #[test]
    fn ray_from_centre_hits_the_unit_sphere_at_one() {
        let b = Bvh::new(&sphere());
        for d in [DVec3::X, DVec3::new(0.3, -0.5, 0.8), -DVec3::Z] {
            let h = b.cast_ray(DVec3::ZERO, d, 0.0, 10.0).expect("hit");
            assert!((h.t - 1.0).abs() < 0.01, "{h:?}");
        }
        assert!(
            b.cast_ray(DVec3::new(0.0, 5.0, 0.0), DVec3::X, 0.0, 10.0)
                .is_none()
        );
        assert!(b.cast_ray(DVec3::ZERO, DVec3::X, 0.0, 0.5).is_none());
    }

    #[test]
    fn a_tree_built_in_parallel_is_numbered_depth_first_and_finds_the_closest_points() {
        let m = shapes::ellipsoid(DVec3::ZERO, DVec3::new(1.0, 0.5, 0.7), 192, 96);
        assert!(
            m.triangles.len() > 2 * PARALLEL_BUILD,
            "{}",
            m.triangles.len()
        );
        let b = Bvh::new(&m);
        // Depth first: an inner node's left child follows it; its right child follows
        // the left's whole subtree, so every node is numbered once.
        let mut seen = vec![false; b.nodes.len()];
        for (i, n) in b.nodes.iter().enumerate() {
            if n.count == 0 {
                assert_eq!(n.left as usize, i + 1);
                assert!(n.right as usize > i + 1 && (n.right as usize) < b.nodes.len());
                for c in [n.left, n.right] {
                    assert!(!seen[c as usize], "node {c} is a child twice");
                    seen[c as usize] = true;
                }
            }
        }
        assert_eq!(
            seen.iter().filter(|s| !**s).count(),
            1,
            "only the root is no child"
        );
        let mut leaves: Vec<u32> = b
            .nodes
            .iter()
            .filter(|n| n.count > 0)
            .flat_map(|n| b.order[n.start as usize..(n.start + n.count) as usize].to_vec())
            .collect();
        leaves.sort_unstable();
        assert_eq!(leaves, (0..m.triangles.len() as u32).collect::<Vec<_>>());
        for p in [
            DVec3::new(0.3, 0.9, -0.2),
            DVec3::new(-0.1, 0.05, 0.2),
            DVec3::X * 2.0,
        ] {
            let brute = (0..m.triangles.len())
                .map(|t| (closest_on_triangle(p, &m.corners(t)) - p).length())
                .fold(f64::INFINITY, f64::min);
            let got = b.closest_point(p, 100.0).expect("some");
            assert!((got.distance - brute).abs() < 1e-12, "{p}");
        }
    }

    proptest! {
        #[test]
        fn every_hit_along_a_ray_is_what_casting_again_past_each_one_finds(
            x in -2.0f64..2.0, y in -2.0f64..2.0, z in -2.0f64..2.0,
            dx in -1.0f64..1.0, dy in -1.0f64..1.0, dz in -1.0f64..1.0,
        ) {
            // Two spheres, one inside the other: a ray crosses up to four sheets.
            let mut m = shapes::ellipsoid(DVec3::ZERO, DVec3::new(1.0, 0.5, 0.7), 16, 8);
            let inner = shapes::ellipsoid(DVec3::ZERO, DVec3::splat(0.3), 12, 6);
            let base = m.positions.len() as u32;
            m.positions.extend(inner.positions);
            m.triangles.extend(inner.triangles.iter().map(|t| t.map(|v| v + base)));
            let b = Bvh::new(&m);
            let (p, d) = (DVec3::new(x, y, z), DVec3::new(dx, dy, dz));
            let mut one_by_one = Vec::new();
            let mut t = 0.0;
            while let Some(h) = b.cast_ray(p, d, t, 100.0) {
                one_by_one.push(h);
                t = h.t + 1e-7;
            }
            let mut all = b.ray_hits(p, d, 100.0);
            let mut t = 0.0;
            all.retain(|h| {
                let keep = h.t >= t;
                if keep {
                    t = h.t + 1e-7;
                }
                keep
            });
            prop_assert_eq!(all, one_by_one);
        }

        #[test]
        fn closest_point_matches_brute_force(x in -2.0f64..2.0, y in -2.0f64..2.0, z in -2.0f64..2.0) {
            let m = shapes::ellipsoid(DVec3::ZERO, DVec3::new(1.0, 0.5, 0.7), 16, 8);
            let b = Bvh::new(&m);
            let p = DVec3::new(x, y, z);
            let brute = (0..m.triangles.len())
                .map(|t| (closest_on_triangle(p, &m.corners(t)) - p).length())
                .fold(f64::INFINITY, f64::min);
            let got = b.closest_point(p, 100.0).expect("some");
            prop_assert!((got.distance - brute).abs() < 1e-12);
        }
    }
}
