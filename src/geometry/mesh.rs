//! Indexed triangle meshes, their normals, and the topology checks that `canonical info`
//! reports (closed, 2-manifold, connected).

use glam::{DMat4, DVec3};
use std::collections::HashMap;

/// An indexed triangle mesh: positions and counter-clockwise (outward) triangles.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TriMesh {
    /// Vertex positions, metres, in the frame the owner names.
    pub positions: Vec<DVec3>,
    /// Triangles as indices into `positions`, counter-clockwise seen from outside.
    pub triangles: Vec<[u32; 3]>,
}

/// What the edge and vertex structure of a mesh says about it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub struct MeshTopology {
    /// Every edge is shared by exactly two triangles: the mesh bounds a volume.
    pub watertight: bool,
    /// Every edge has at most two triangles, used in opposite directions, and every
    /// vertex's triangles form a single fan: the surface is locally a disc everywhere.
    pub manifold: bool,
    /// Number of edge-connected pieces.
    pub components: usize,
    /// Edges used by one triangle only.
    pub boundary_edges: usize,
    /// Edges used by more than two triangles, or twice in the same direction.
    pub nonmanifold_edges: usize,
    /// Vertices whose triangle fan is split into more than one piece.
    pub nonmanifold_vertices: usize,
    /// Euler characteristic V - E + F over the used vertices.
    pub euler: i64,
}

/// At most this many steps across a triangle in [`TriMesh::face_points`].
const MAX_FACE_STEPS: usize = 64;

impl TriMesh {
    /// A mesh from positions and triangles.
    pub fn new(positions: Vec<DVec3>, triangles: Vec<[u32; 3]>) -> Self {
        Self {
            positions,
            triangles,
        }
    }

    /// Points alone, no faces: a part the containment measures look at only near the skin
    /// (the points of a surface between its vertices).
    pub fn points(positions: Vec<DVec3>) -> Self {
        Self::new(positions, Vec::new())
    }

    /// Appends `other`, re-indexing its triangles.
    pub fn append(&mut self, other: &TriMesh) {
        let base = self.positions.len() as u32;
        self.positions.extend_from_slice(&other.positions);
        self.triangles.extend(
            other
                .triangles
                .iter()
                .map(|t| [t[0] + base, t[1] + base, t[2] + base]),
        );
    }

    /// The mesh with every position mapped by `m` (an affine transform). A transform with a
    /// negative determinant (a mirror) also flips the winding so triangles stay outward.
    pub fn transformed(&self, m: &DMat4) -> TriMesh {
        let positions = self
            .positions
            .iter()
            .map(|p| m.transform_point3(*p))
            .collect();
        let flip = m.determinant() < 0.0;
        let triangles = self
            .triangles
            .iter()
            .map(|t| if flip { [t[0], t[2], t[1]] } else { *t })
            .collect();
        TriMesh {
            positions,
            triangles,
        }
    }

    /// The three corner positions of triangle `t`.
    pub fn corners(&self, t: usize) -> [DVec3; 3] {
        let [a, b, c] = self.triangles[t];
        [
            self.positions[a as usize],
            self.positions[b as usize],
            self.positions[c as usize],
        ]
    }

    /// Area-weighted unit normal of each triangle (zero for a degenerate one).
    pub fn face_normals(&self) -> Vec<DVec3> {
        (0..self.triangles.len())
            .map(|t| {
                let [a, b, c] = self.corners(t);
                (b - a).cross(c - a).normalize_or_zero()
            })
            .collect()
    }

    /// Unit vertex normals, averaged from adjacent faces weighted by area.
    pub fn vertex_normals(&self) -> Vec<DVec3> {
        let mut n = vec![DVec3::ZERO; self.positions.len()];
        for t in 0..self.triangles.len() {
            let [a, b, c] = self.corners(t);
            let fn_ = (b - a).cross(c - a);
            for &i in &self.triangles[t] {
                n[i as usize] += fn_;
            }
        }
        n.iter().map(|v| v.normalize_or_zero()).collect()
    }

    /// Signed volume enclosed (positive for an outward-wound closed mesh).
    pub fn volume(&self) -> f64 {
        (0..self.triangles.len())
            .map(|t| {
                let [a, b, c] = self.corners(t);
                a.dot(b.cross(c)) / 6.0
            })
            .sum()
    }

    /// Total surface area.
    pub fn area(&self) -> f64 {
        (0..self.triangles.len())
            .map(|t| {
                let [a, b, c] = self.corners(t);
                0.5 * (b - a).cross(c - a).length()
            })
            .sum()
    }

    /// Axis-aligned bounds (min, max); `None` for an empty mesh.
    pub fn bounds(&self) -> Option<(DVec3, DVec3)> {
        let first = *self.positions.first()?;
        Some(
            self.positions
                .iter()
                .fold((first, first), |(lo, hi), p| (lo.min(*p), hi.max(*p))),
        )
    }

    /// Every edge shared by exactly two triangles, once, as (lower vertex, higher vertex)
    /// and the two triangles, sorted by vertices: what a check of the angle across an edge
    /// or of its length needs.
    pub fn interior_edges(&self) -> Vec<([u32; 2], [u32; 2])> {
        use rayon::prelude::*;
        // Each half edge as (lower << 32 | higher, triangle): one integer key sorts fast.
        let mut half: Vec<(u64, u32)> = Vec::with_capacity(self.triangles.len() * 3);
        for (k, t) in self.triangles.iter().enumerate() {
            for e in 0..3 {
                let (a, b) = (t[e], t[(e + 1) % 3]);
                half.push(((u64::from(a.min(b)) << 32) | u64::from(a.max(b)), k as u32));
            }
        }
        half.par_sort_unstable();
        half.chunk_by(|x, y| x.0 == y.0)
            .filter_map(|run| match run {
                [(e, f0), (_, f1)] => Some(([(*e >> 32) as u32, *e as u32], [*f0, *f1])),
                _ => None,
            })
            .collect()
    }

    /// Points along every edge longer than `spacing`, at most `spacing` apart (the ends
    /// left out: they are vertices). A thin part's long triangles (a rib) can cross a
    /// surface with every vertex on one side of it; these points find where.
    pub fn edge_points(&self, spacing: f64) -> Vec<DVec3> {
        self.edge_samples(spacing)
            .into_iter()
            .map(|s| s.0)
            .collect()
    }

    /// Points inside every triangle with an edge longer than `spacing`, at most `spacing`
    /// apart (edges and corners left out: [`TriMesh::edge_points`] and the vertices). A
    /// flat triangle spanning a concave surface (a rib's outer face across the groove
    /// behind the elbow) comes out of it between its edges.
    pub fn face_points(&self, spacing: f64) -> Vec<DVec3> {
        self.face_samples(spacing)
            .into_iter()
            .map(|s| s.0)
            .collect()
    }

    /// [`TriMesh::edge_points`] then [`TriMesh::face_points`], each with the vertices of
    /// the edge or triangle it lies on (an edge's second end repeated): a caller that
    /// knows how far its vertices lie from something bounds each point by them.
    pub fn between_samples(&self, spacing: f64) -> Vec<(DVec3, [u32; 3])> {
        let mut samples = self.edge_samples(spacing);
        samples.extend(self.face_samples(spacing));
        samples
    }

    fn edge_samples(&self, spacing: f64) -> Vec<(DVec3, [u32; 3])> {
        let mut points = Vec::new();
        if !(spacing.is_finite() && spacing > 0.0) {
            return points;
        }
        // Each edge once, though two triangles share it (or one, in part of a surface).
        let mut edges: Vec<(u32, u32)> = self
            .triangles
            .iter()
            .flat_map(|t| (0..3).map(move |k| (t[k].min(t[(k + 1) % 3]), t[k].max(t[(k + 1) % 3]))))
            .collect();
        edges.sort_unstable();
        edges.dedup();
        for (a, b) in edges {
            let (p, q) = (self.positions[a as usize], self.positions[b as usize]);
            let n = (p.distance(q) / spacing).ceil() as usize;
            points.extend((1..n).map(|i| (p.lerp(q, i as f64 / n as f64), [a, b, b])));
        }
        points
    }

    fn face_samples(&self, spacing: f64) -> Vec<(DVec3, [u32; 3])> {
        let mut samples = Vec::new();
        if !(spacing.is_finite() && spacing > 0.0) {
            return samples;
        }
        let mut points = Vec::new();
        for (t, corners) in self.triangles.iter().enumerate() {
            points.clear();
            self.strips(t, spacing, false, &mut points);
            samples.extend(points.iter().map(|p| (*p, *corners)));
        }
        samples
    }

    /// Triangle `t`'s points at most `spacing` apart, corners and edges included.
    pub fn triangle_points(&self, t: usize, spacing: f64) -> Vec<DVec3> {
        let mut points = Vec::new();
        if spacing.is_finite() && spacing > 0.0 {
            self.strips(t, spacing, true, &mut points);
        } else {
            points.extend(self.corners(t));
        }
        points
    }

    /// Whether any point of triangle `t` can lie outside a surface or less than `margin`
    /// inside it, its corners lying `depth` (signed, positive outside, by vertex) from it:
    /// a signed distance changes no faster than the point moves, so a point of the
    /// triangle lies no farther out than any corner's depth plus the longest edge.
    pub fn can_reach(&self, t: usize, depth: &[f64], margin: f64) -> bool {
        let deepest = self.triangles[t]
            .iter()
            .map(|&v| depth.get(v as usize).copied().unwrap_or(f64::NEG_INFINITY))
            .fold(f64::INFINITY, f64::min);
        deepest + self.longest_edge(t) + margin > 0.0
    }

    /// How far out of a surface point `p` of an edge or triangle (its `corners`) can lie,
    /// the corners lying `depth` (signed, by vertex) from it: the least of a corner's
    /// depth plus the way to it (a corner with no depth is passed over).
    /// [`TriMesh::can_reach`] bounds every point of a triangle at once, more loosely: the
    /// deepest corner plus the longest edge.
    pub fn reach_at(&self, p: DVec3, corners: &[u32], depth: &[f64]) -> f64 {
        corners
            .iter()
            .filter_map(|&v| {
                let i = v as usize;
                Some(depth.get(i)? + p.distance(*self.positions.get(i)?))
            })
            .fold(f64::INFINITY, f64::min)
    }

    /// The length of triangle `t`'s longest edge.
    pub fn longest_edge(&self, t: usize) -> f64 {
        let [a, b, c] = self.corners(t);
        a.distance(b).max(b.distance(c)).max(c.distance(a))
    }

    /// Triangle `t` sampled in strips parallel to its shortest edge, each at most
    /// `spacing` from the next and sampled at most `spacing` apart: as many points as its
    /// area and outline need (a rib's sliver gets a row, not a square grid), at most
    /// [`MAX_FACE_STEPS`] strips and points a strip. `boundary`: the corners and edges too.
    fn strips(&self, t: usize, spacing: f64, boundary: bool, out: &mut Vec<DVec3>) {
        let [p0, p1, p2] = self.corners(t);
        // The apex faces the shortest edge.
        let lengths = [p1.distance(p2), p2.distance(p0), p0.distance(p1)];
        let k = (0..3)
            .min_by(|&x, &y| lengths[x].total_cmp(&lengths[y]))
            .unwrap_or(0);
        let [a, b, c] = [[p0, p1, p2], [p1, p2, p0], [p2, p0, p1]][k];
        let n =
            ((a.distance(b).max(a.distance(c)) / spacing).ceil() as usize).clamp(1, MAX_FACE_STEPS);
        if boundary {
            out.push(a);
        }
        for i in 1..=n {
            let f = i as f64 / n as f64;
            let (p, q) = (a.lerp(b, f), a.lerp(c, f));
            let m = ((p.distance(q) / spacing).ceil() as usize).clamp(1, MAX_FACE_STEPS);
            for j in 0..=m {
                let on_edge = i == n || j == 0 || j == m;
                if boundary || !on_edge {
                    out.push(p.lerp(q, j as f64 / m as f64));
                }
            }
        }
    }

    /// Each vertex's neighbours through triangle edges, sorted and without duplicates.
    pub fn vertex_neighbours(&self) -> Vec<Vec<u32>> {
        let mut nb: Vec<Vec<u32>> = vec![Vec::new(); self.positions.len()];
        for t in &self.triangles {
            for k in 0..3 {
                let (a, b) = (t[k], t[(k + 1) % 3]);
                nb[a as usize].push(b);
                nb[b as usize].push(a);
            }
        }
        for v in &mut nb {
            v.sort_unstable();
            v.dedup();
        }
        nb
    }

    /// Label of the edge-connected piece of each triangle, numbered from 0 in order of
    /// first appearance, and the number of pieces.
    pub fn triangle_components(&self) -> (Vec<u32>, usize) {
        let mut parent: Vec<u32> = (0..self.positions.len() as u32).collect();
        fn find(p: &mut [u32], mut x: u32) -> u32 {
            while p[x as usize] != x {
                p[x as usize] = p[p[x as usize] as usize];
                x = p[x as usize];
            }
            x
        }
        for t in &self.triangles {
            for k in 1..3 {
                let (a, b) = (find(&mut parent, t[0]), find(&mut parent, t[k]));
                if a != b {
                    parent[a.max(b) as usize] = a.min(b);
                }
            }
        }
        let mut label: HashMap<u32, u32> = HashMap::new();
        let labels = self
            .triangles
            .iter()
            .map(|t| {
                let r = find(&mut parent, t[0]);
                let n = label.len() as u32;
                *label.entry(r).or_insert(n)
            })
            .collect();
        (labels, label.len())
    }

    /// Keeps only the triangles of the largest connected piece (by triangle count) and drops
    /// the vertices no triangle uses. Returns the old index of each kept vertex.
    pub fn keep_largest_component(&mut self) -> Vec<u32> {
        let (labels, n) = self.triangle_components();
        let mut counts = vec![0usize; n];
        for &l in &labels {
            counts[l as usize] += 1;
        }
        let best = (0..n)
            .max_by_key(|&i| (counts[i], std::cmp::Reverse(i)))
            .unwrap_or(0) as u32;
        let kept: Vec<[u32; 3]> = self
            .triangles
            .iter()
            .zip(&labels)
            .filter(|(_, l)| **l == best)
            .map(|(t, _)| *t)
            .collect();
        self.triangles = kept;
        self.compact()
    }

    /// Drops unused vertices, renumbering triangles. Returns the old index of each kept vertex.
    pub fn compact(&mut self) -> Vec<u32> {
        let mut map = vec![u32::MAX; self.positions.len()];
        let mut old = Vec::new();
        for t in &mut self.triangles {
            for i in t.iter_mut() {
                if map[*i as usize] == u32::MAX {
                    map[*i as usize] = old.len() as u32;
                    old.push(*i);
                }
                *i = map[*i as usize];
            }
        }
        self.positions = old.iter().map(|&i| self.positions[i as usize]).collect();
        old
    }

    /// Checks edges and vertex fans: see [`MeshTopology`].
    pub fn topology(&self) -> MeshTopology {
        // Directed edge counts: a manifold, consistently oriented closed mesh uses each
        // undirected edge exactly once in each direction.
        let mut edges: HashMap<(u32, u32), (u32, u32)> = HashMap::new();
        for t in &self.triangles {
            for k in 0..3 {
                let (a, b) = (t[k], t[(k + 1) % 3]);
                let e = edges.entry((a.min(b), a.max(b))).or_insert((0, 0));
                if a < b { e.0 += 1 } else { e.1 += 1 }
            }
        }
        let mut boundary = 0;
        let mut nonmanifold = 0;
        for &(f, r) in edges.values() {
            match (f, r) {
                (1, 1) => {}
                (1, 0) | (0, 1) => boundary += 1,
                _ => nonmanifold += 1,
            }
        }
        // Vertex fans: the triangles around a vertex must be one edge-connected fan.
        let mut around: Vec<Vec<u32>> = vec![Vec::new(); self.positions.len()];
        for (i, t) in self.triangles.iter().enumerate() {
            for &v in t {
                around[v as usize].push(i as u32);
            }
        }
        let mut bad_vertices = 0;
        let mut used = 0i64;
        for (v, tris) in around.iter().enumerate() {
            if tris.is_empty() {
                continue;
            }
            used += 1;
            // Link: for each triangle at v, the two other corners form a link edge.
            let mut link: HashMap<u32, Vec<u32>> = HashMap::new();
            for &t in tris {
                let tri = self.triangles[t as usize];
                let others: Vec<u32> = tri.iter().copied().filter(|&x| x != v as u32).collect();
                if others.len() == 2 {
                    link.entry(others[0]).or_default().push(others[1]);
                    link.entry(others[1]).or_default().push(others[0]);
                }
            }
            // Count connected pieces of the link graph.
            let mut seen: HashMap<u32, bool> = link.keys().map(|&k| (k, false)).collect();
            let mut pieces = 0;
            let mut keys: Vec<u32> = link.keys().copied().collect();
            keys.sort_unstable();
            for k in keys {
                if seen[&k] {
                    continue;
                }
                pieces += 1;
                let mut stack = vec![k];
                while let Some(x) = stack.pop() {
                    if let Some(s) = seen.get_mut(&x) {
                        if *s {
                            continue;
                        }
                        *s = true;
                    }
                    for &y in &link[&x] {
                        if !seen[&y] {
                            stack.push(y);
                        }
                    }
                }
            }
            if pieces != 1 {
                bad_vertices += 1;
            }
        }
        let (_, components) = self.triangle_components();
        MeshTopology {
            watertight: boundary == 0 && nonmanifold == 0 && !self.triangles.is_empty(),
            manifold: nonmanifold == 0 && bad_vertices == 0 && !self.triangles.is_empty(),
            components,
            boundary_edges: boundary,
            nonmanifold_edges: nonmanifold,
            nonmanifold_vertices: bad_vertices,
            euler: used - edges.len() as i64 + self.triangles.len() as i64,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::shapes;

    #[test]
    fn a_point_reaches_no_farther_out_than_a_corner_plus_the_way_to_it() {
        let m = TriMesh::new(vec![DVec3::ZERO, DVec3::X, DVec3::Y], vec![[0, 1, 2]]);
        let depth = [-0.5, -0.1, -2.0];
        let p = DVec3::new(0.5, 0.0, 0.0);
        // The deepest corner's bound is the least: -2 + |(0.5, -1)|.
        let least = -2.0 + 1.25f64.sqrt();
        assert!((m.reach_at(p, &[0, 1, 2], &depth) - least).abs() < 1e-12);
        assert!((m.reach_at(p, &[0, 1], &depth) - 0.0).abs() < 1e-12);
        // The whole triangle's bound: the deepest corner plus the longest edge, -2 + √2.
        assert!(m.can_reach(0, &depth, 0.6) && !m.can_reach(0, &depth, 0.58));
        assert_eq!(m.reach_at(p, &[7], &depth), f64::INFINITY);
    }

    /// Whether every point of `m`'s triangles (on a fine grid) lies within `spacing` of
    /// one of `samples`.
    fn covers(m: &TriMesh, samples: &[DVec3], spacing: f64) -> bool {
        (0..m.triangles.len()).all(|t| {
            m.triangle_points(t, spacing / 8.0)
                .iter()
                .all(|q| samples.iter().any(|s| s.distance(*q) <= spacing))
        })
    }

    #[test]
    fn a_large_triangle_gets_points_inside_it_and_a_small_one_none() {
        let m = TriMesh::new(
            vec![
                DVec3::ZERO,
                DVec3::new(0.1, 0.0, 0.0),
                DVec3::new(0.0, 0.1, 0.0),
            ],
            vec![[0, 1, 2]],
        );
        let p = m.face_points(0.025);
        assert!(!p.is_empty());
        assert!(
            p.iter()
                .all(|q| q.x > 0.0 && q.y > 0.0 && q.x + q.y < 0.1 - 1e-12)
        );
        // With its edges' points and its corners, no point of it is farther than the
        // spacing from one.
        let mut all = p.clone();
        all.extend(m.edge_points(0.025));
        all.extend(m.positions.iter().copied());
        assert!(covers(&m, &all, 0.025));
        assert!(covers(&m, &m.triangle_points(0, 0.025), 0.025));
        assert!(m.face_points(1.0).is_empty() && m.face_points(f64::NAN).is_empty());
    }

    #[test]
    fn a_sliver_gets_a_row_of_points_not_a_grid() {
        // A rib's face: 30 cm long, 1 cm wide.
        let m = TriMesh::new(
            vec![
                DVec3::ZERO,
                DVec3::new(0.3, 0.0, 0.0),
                DVec3::new(0.3, 0.01, 0.0),
            ],
            vec![[0, 1, 2]],
        );
        let p = m.triangle_points(0, 0.01);
        assert!(covers(&m, &p, 0.01));
        // One strip a centimetre, two or three points each; a square grid would take 465.
        assert!(p.len() < 100, "{} points", p.len());
    }

    #[test]
    fn long_edges_get_points_at_most_a_spacing_apart_and_short_ones_none() {
        let m = TriMesh::new(
            vec![
                DVec3::ZERO,
                DVec3::new(0.1, 0.0, 0.0),
                DVec3::new(0.0, 0.005, 0.0),
            ],
            vec![[0, 1, 2]],
        );
        let p = m.edge_points(0.03);
        // 0.1 m edge: 3 points inside it; the hypotenuse (just over 0.1 m): 3; 5 mm: none.
        assert_eq!(p.len(), 6, "{p:?}");
        assert!(p.iter().all(|q| q.y <= 0.005 && q.x > 0.0 && q.x < 0.1));
        assert!(m.edge_points(0.0).is_empty() && m.edge_points(f64::NAN).is_empty());
    }

    #[test]
    fn ellipsoid_is_closed_manifold_and_has_the_right_volume() {
        let m = shapes::ellipsoid(DVec3::ZERO, DVec3::new(1.0, 2.0, 3.0), 48, 24);
        let t = m.topology();
        assert!(t.watertight && t.manifold, "{t:?}");
        assert_eq!(t.components, 1);
        assert_eq!(t.euler, 2);
        let exact = 4.0 / 3.0 * std::f64::consts::PI * 6.0;
        assert!((m.volume() - exact).abs() / exact < 0.02, "{}", m.volume());
    }

    #[test]
    fn an_open_mesh_is_not_watertight_and_a_bowtie_is_not_manifold() {
        let quad = TriMesh::new(
            vec![DVec3::ZERO, DVec3::X, DVec3::Y, DVec3::new(1.0, 1.0, 0.0)],
            vec![[0, 1, 2], [1, 3, 2]],
        );
        let t = quad.topology();
        assert!(!t.watertight);
        assert_eq!(t.boundary_edges, 4);
        // Two tetrahedra sharing one vertex: closed but not manifold at that vertex.
        let tet = shapes::ellipsoid(DVec3::ZERO, DVec3::ONE, 3, 2);
        let mut two = tet.clone();
        let mut other = tet.clone();
        for p in &mut other.positions {
            *p = -*p + DVec3::new(0.0, 0.0, 2.0);
        }
        // Weld the top pole of `tet` to the mirrored pole of `other`.
        two.append(&other);
        let n = tet.positions.len() as u32;
        let top = (0..n)
            .find(|&i| tet.positions[i as usize].z > 0.99)
            .expect("pole");
        let bottom = (0..n)
            .find(|&i| other.positions[i as usize].z < 1.01)
            .expect("pole");
        for t in two.triangles.iter_mut().skip(tet.triangles.len()) {
            for i in t.iter_mut() {
                if *i == bottom + n {
                    *i = top;
                }
            }
        }
        let t = two.topology();
        assert!(t.watertight, "{t:?}");
        assert!(!t.manifold, "{t:?}");
        assert_eq!(t.nonmanifold_vertices, 1);
    }

    #[test]
    fn mirror_transform_keeps_outward_winding() {
        let m = shapes::ellipsoid(DVec3::new(1.0, 0.0, 0.0), DVec3::ONE, 16, 8);
        let mirrored = m.transformed(&DMat4::from_scale(DVec3::new(-1.0, 1.0, 1.0)));
        assert!(mirrored.volume() > 0.0);
        assert!((mirrored.volume() - m.volume()).abs() < 1e-9);
    }

    #[test]
    fn largest_component_is_kept() {
        let mut m = shapes::ellipsoid(DVec3::ZERO, DVec3::ONE, 16, 8);
        m.append(&shapes::ellipsoid(
            DVec3::new(5.0, 0.0, 0.0),
            DVec3::splat(0.1),
            6,
            4,
        ));
        let before = m.positions.len();
        m.keep_largest_component();
        assert!(m.positions.len() < before);
        assert_eq!(m.topology().components, 1);
        assert!(m.bounds().expect("bounds").1.x < 1.01);
    }
}
