//! The skin as an implicit surface: each component contributes an approximate signed
//! distance, the skin is their smooth union (clipped at the ground), and marching
//! tetrahedra turns it into a closed, 2-manifold triangle mesh.
//!
//! Marching tetrahedra on the Kuhn (six tetrahedra about the main diagonal) split of each
//! grid cube is chosen over marching cubes because it has no ambiguous cases: neighbouring
//! cells always agree on the shared faces, so the output is watertight and manifold by
//! construction (given that no grid value is exactly zero, which the sampler ensures).

use super::mesh::TriMesh;
use glam::{DMat3, DVec3};
use rayon::prelude::*;
use std::collections::HashMap;

/// One solid that the skin wraps, with its approximate signed distance.
#[derive(Clone, Debug, PartialEq)]
pub enum Primitive {
    /// An ellipsoid: centre, axes (columns, a rotation) and radii along them.
    Ellipsoid {
        /// Centre.
        center: DVec3,
        /// Local axes as the columns of a rotation.
        axes: DMat3,
        /// Radii along the local axes.
        radii: DVec3,
    },
    /// A tube piece between two elliptical sections with flat ends: section `a` at `a`,
    /// section `b` at `b`, the `u` axis shared (perpendicular to b - a).
    Tube {
        /// Centre of the first section.
        a: DVec3,
        /// Centre of the second section.
        b: DVec3,
        /// Unit side axis of both sections.
        u: DVec3,
        /// Half-extents (along u, along v) at `a`.
        ra: (f64, f64),
        /// Half-extents (along u, along v) at `b`.
        rb: (f64, f64),
        /// Whether each end (at `a`, at `b`) is a rounded dome rather than flat: interior
        /// joints of a bent chain are rounded so the outside of the bend has no notch.
        round: (bool, bool),
    },
}

fn ellipse_distance(x: f64, y: f64, rx: f64, ry: f64) -> f64 {
    // Inigo Quilez's first-order ellipse distance: exact on the surface, good nearby.
    let (rx, ry) = (rx.max(1e-6), ry.max(1e-6));
    let k0 = ((x / rx).powi(2) + (y / ry).powi(2)).sqrt();
    let k1 = ((x / (rx * rx)).powi(2) + (y / (ry * ry)).powi(2)).sqrt();
    if k1 < 1e-12 {
        -rx.min(ry)
    } else {
        k0 * (k0 - 1.0) / k1
    }
}

impl Primitive {
    /// Approximate signed distance (negative inside), accurate near the surface.
    pub fn distance(&self, p: DVec3) -> f64 {
        match self {
            Primitive::Ellipsoid {
                center,
                axes,
                radii,
            } => {
                let q = axes.transpose() * (p - *center);
                let r = radii.max(DVec3::splat(1e-6));
                let k0 = (q / r).length();
                let k1 = (q / (r * r)).length();
                if k1 < 1e-12 {
                    -r.min_element()
                } else {
                    k0 * (k0 - 1.0) / k1
                }
            }
            Primitive::Tube {
                a,
                b,
                u,
                ra,
                rb,
                round,
            } => {
                let axis = *b - *a;
                let len = axis.length().max(1e-9);
                let t = axis / len;
                let v = t.cross(*u);
                let w = p - *a;
                let along = w.dot(t);
                let s = (along / len).clamp(0.0, 1.0);
                let (ru, rv) = (ra.0 + (rb.0 - ra.0) * s, ra.1 + (rb.1 - ra.1) * s);
                let (x, y) = (w.dot(*u), w.dot(v));
                let dome = |r: (f64, f64), z: f64| {
                    let e = Primitive::Ellipsoid {
                        center: DVec3::ZERO,
                        axes: DMat3::IDENTITY,
                        radii: DVec3::new(r.0, r.1, 0.5 * r.0.max(r.1)),
                    };
                    e.distance(DVec3::new(x, y, z))
                };
                if along < 0.0 && round.0 {
                    return dome(*ra, along);
                }
                if along > len && round.1 {
                    return dome(*rb, along - len);
                }
                let radial = ellipse_distance(x, y, ru, rv);
                let out = if along < 0.0 {
                    -along
                } else if along > len {
                    along - len
                } else {
                    0.0
                };
                if out > 0.0 {
                    if radial > 0.0 {
                        (radial * radial + out * out).sqrt()
                    } else {
                        out
                    }
                } else {
                    radial.max(-along.min(len - along))
                }
            }
        }
    }

    /// Axis-aligned bounds of the solid.
    pub fn bounds(&self) -> (DVec3, DVec3) {
        match self {
            Primitive::Ellipsoid {
                center,
                axes,
                radii,
            } => {
                // Half-extent along world axis i is |row_i(axes) * radii|.
                let m = *axes;
                let e = DVec3::new(
                    (DVec3::new(m.x_axis.x, m.y_axis.x, m.z_axis.x) * *radii).length(),
                    (DVec3::new(m.x_axis.y, m.y_axis.y, m.z_axis.y) * *radii).length(),
                    (DVec3::new(m.x_axis.z, m.y_axis.z, m.z_axis.z) * *radii).length(),
                );
                (*center - e, *center + e)
            }
            Primitive::Tube { a, b, ra, rb, .. } => {
                let r = ra.0.max(ra.1).max(rb.0).max(rb.1);
                (a.min(*b) - DVec3::splat(r), a.max(*b) + DVec3::splat(r))
            }
        }
    }
}

/// What clips the skin from below: the level ground under a horse standing square, or
/// each hoof's own sole where the hooves are turned (a tipped hoof keeps its toe).
#[derive(Clone, Debug, PartialEq)]
pub enum Ground {
    /// The half-space above `y` = this height.
    Level(f64),
    /// Each sole's half-space, near its hoof only.
    Soles(Vec<Sole>),
}

/// A hoof's sole: the plane through `point` with the unit `normal` pointing into the hoof,
/// clipping the field within `reach` of `centre`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sole {
    /// A point of the plane.
    pub point: DVec3,
    /// The plane's unit normal, into the hoof.
    pub normal: DVec3,
    /// The hoof's centre: the sole clips only within `reach` of it.
    pub centre: DVec3,
    /// How far from `centre` the sole clips, metres.
    pub reach: f64,
}

impl Ground {
    /// The field `body` at `p` clipped by the ground: the larger of the two, as an
    /// intersection of the skin with the half-spaces.
    fn clip(&self, body: f64, p: DVec3) -> f64 {
        match self {
            Ground::Level(y) => body.max(y - p.y),
            Ground::Soles(soles) => soles
                .iter()
                .filter(|s| s.centre.distance_squared(p) < s.reach * s.reach)
                .fold(body, |b, s| b.max(s.normal.dot(s.point - p))),
        }
    }
}

/// The skin's implicit function: the exponential smooth minimum of the primitives'
/// distances (blend radius `blend`), intersected with the half-space above the ground.
#[derive(Clone, Debug)]
pub struct SkinField {
    primitives: Vec<Primitive>,
    groups: Vec<u32>,
    group_blend: Vec<f64>,
    ground: Ground,
    cutoff: f64,
    lo: DVec3,
    block: f64,
    dims: [usize; 3],
    cells: Vec<Vec<u32>>,
}

/// Side of the blocks of the field's spatial index, metres.
const BLOCK: f64 = 0.05;

/// The primitives' bounds padded by the blend cutoff, and the cutoff.
fn padded_bounds(primitives: &[Primitive], group_blend: &[f64]) -> (DVec3, DVec3, f64) {
    let blend = group_blend.iter().copied().fold(1e-4, f64::max);
    let cutoff = 8.0 * blend.max(1e-4);
    let (mut lo, mut hi) = (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY));
    for p in primitives {
        let (a, b) = p.bounds();
        lo = lo.min(a);
        hi = hi.max(b);
    }
    if primitives.is_empty() {
        lo = DVec3::ZERO;
        hi = DVec3::ONE;
    }
    (lo - DVec3::splat(cutoff), hi + DVec3::splat(cutoff), cutoff)
}

/// What a field of `primitives` and a polygonizer at cell `h` would allocate, counted
/// without allocating: (blocks of the field's index, grid points of the polygonizer). A
/// build checks both against its budget before it starts.
pub fn footprint(primitives: &[Primitive], group_blend: &[f64], h: f64) -> (f64, f64) {
    let (lo, hi, _) = padded_bounds(primitives, group_blend);
    let count = |step: f64| {
        let e = (hi - lo) / step;
        (e.x.ceil() + 2.0) * (e.y.ceil() + 2.0) * (e.z.ceil() + 2.0)
    };
    let blocks = count(BLOCK);
    (blocks, if h > 0.0 { count(h) } else { f64::INFINITY })
}

impl SkinField {
    /// Prepares the field and its spatial index (blocks of `block` metres listing the
    /// primitives that can matter there). `groups[i]` is the component primitive `i`
    /// belongs to (a component's primitives must be consecutive) and `group_blend[g]` the
    /// blend radius of component `g`.
    pub fn new(
        primitives: Vec<Primitive>,
        groups: Vec<u32>,
        group_blend: Vec<f64>,
        ground: Ground,
    ) -> Self {
        let (lo, hi, cutoff) = padded_bounds(&primitives, &group_blend);
        let block = BLOCK;
        let ext = (hi - lo) / block;
        let dims = [
            ext.x.ceil() as usize + 1,
            ext.y.ceil() as usize + 1,
            ext.z.ceil() as usize + 1,
        ];
        let mut cells = vec![Vec::new(); dims[0] * dims[1] * dims[2]];
        for (i, p) in primitives.iter().enumerate() {
            let (a, b) = p.bounds();
            let a = ((a - DVec3::splat(cutoff) - lo) / block)
                .floor()
                .max(DVec3::ZERO);
            let b = ((b + DVec3::splat(cutoff) - lo) / block).floor();
            for z in a.z as usize..=(b.z as usize).min(dims[2] - 1) {
                for y in a.y as usize..=(b.y as usize).min(dims[1] - 1) {
                    for x in a.x as usize..=(b.x as usize).min(dims[0] - 1) {
                        cells[(z * dims[1] + y) * dims[0] + x].push(i as u32);
                    }
                }
            }
        }
        Self {
            primitives,
            groups,
            group_blend,
            ground,
            cutoff,
            lo,
            block,
            dims,
            cells,
        }
    }

    /// Bounds of the region where the surface can be, padded so that the field is positive
    /// on its boundary.
    pub fn domain(&self) -> (DVec3, DVec3) {
        let hi = self.lo
            + DVec3::new(
                self.dims[0] as f64,
                self.dims[1] as f64,
                self.dims[2] as f64,
            ) * self.block;
        (self.lo, hi)
    }

    /// The field at `p`: negative inside the skin.
    pub fn eval(&self, p: DVec3) -> f64 {
        let c = ((p - self.lo) / self.block).floor();
        let body = if c.min_element() < 0.0
            || c.x as usize >= self.dims[0]
            || c.y as usize >= self.dims[1]
            || c.z as usize >= self.dims[2]
        {
            self.cutoff
        } else {
            let idx = (c.z as usize * self.dims[1] + c.y as usize) * self.dims[0] + c.x as usize;
            self.smooth_min(p, &self.cells[idx])
        };
        self.ground.clip(body, p)
    }

    fn smooth_min(&self, p: DVec3, list: &[u32]) -> f64 {
        // Exact union within a group (the pieces of one bone or muscle), then a
        // log-sum-exp smooth minimum across groups. Blending whole components rather than
        // pieces keeps the union from swelling where a bone is made of many pieces. Each
        // group has its own blend radius (small over the cannons, large over the trunk);
        // the radius used at `p` is the groups' radii weighted by nearness, so it varies
        // smoothly and the surface has no step where the nearest group changes.
        let mut near: [(f64, f64); 48] = [(0.0, 0.0); 48];
        let mut count = 0;
        // A block lists more groups than this only where the body is small against the
        // block (a 1:9 scale model): the nearest groups are kept, since a farther one's
        // weight in the smooth minimum is all but nil; dropping the newest instead cut
        // a block-shaped hole into a scale model's barrel.
        let mut push = |d: f64, k: f64| {
            if count < near.len() {
                near[count] = (d, k);
                count += 1;
            } else if let Some(far) = near.iter_mut().max_by(|a, b| a.0.total_cmp(&b.0))
                && d < far.0
            {
                *far = (d, k);
            }
        };
        let mut group = u32::MAX;
        let mut gmin = self.cutoff;
        for &i in list {
            let g = self.groups[i as usize];
            if g != group {
                if group != u32::MAX {
                    push(gmin, self.group_blend[group as usize]);
                }
                group = g;
                gmin = self.cutoff;
            }
            gmin = gmin.min(self.primitives[i as usize].distance(p).min(self.cutoff));
        }
        if group != u32::MAX {
            push(gmin, self.group_blend[group as usize]);
        }
        let near = &near[..count];
        if near.is_empty() {
            return self.cutoff;
        }
        let m = near.iter().map(|x| x.0).fold(f64::INFINITY, f64::min);
        let kmax = near.iter().map(|x| x.1).fold(1e-6, f64::max);
        let (mut wk, mut w) = (0.0, 0.0);
        for &(d, k) in near {
            let e = (-(d - m) / kmax).exp();
            wk += e * k;
            w += e;
        }
        let k = (wk / w).max(1e-6);
        let sum: f64 = near.iter().map(|&(d, _)| (-(d - m) / k).exp()).sum();
        m - k * sum.ln()
    }

    /// Gradient by central differences.
    pub fn gradient(&self, p: DVec3, h: f64) -> DVec3 {
        let dx = DVec3::new(h, 0.0, 0.0);
        let dy = DVec3::new(0.0, h, 0.0);
        let dz = DVec3::new(0.0, 0.0, h);
        DVec3::new(
            self.eval(p + dx) - self.eval(p - dx),
            self.eval(p + dy) - self.eval(p - dy),
            self.eval(p + dz) - self.eval(p - dz),
        ) / (2.0 * h)
    }

    /// Moves `p` onto the surface along the gradient (a few Newton steps).
    pub fn project(&self, mut p: DVec3, h: f64) -> DVec3 {
        for _ in 0..3 {
            let f = self.eval(p);
            if f.abs() < 1e-6 {
                break;
            }
            let g = self.gradient(p, h);
            let g2 = g.length_squared();
            if g2 < 1e-12 {
                break;
            }
            let step = g * (f / g2);
            // Never jump more than a cell: far from the surface the gradient is a poor guide.
            p -= step.clamp_length_max(h * 2.0);
        }
        p
    }
}

/// Samples `field` on a grid of spacing `h` over its domain and polygonizes the zero set
/// by marching tetrahedra. `progress` is called with the fraction done.
pub fn polygonize(field: &SkinField, h: f64, progress: &(dyn Fn(f64) + Sync)) -> TriMesh {
    let (lo, hi) = field.domain();
    let n = [
        ((hi.x - lo.x) / h).ceil() as usize + 1,
        ((hi.y - lo.y) / h).ceil() as usize + 1,
        ((hi.z - lo.z) / h).ceil() as usize + 1,
    ];
    let at = |x: usize, y: usize, z: usize| lo + DVec3::new(x as f64, y as f64, z as f64) * h;
    // Values, z-slab by z-slab in parallel. Exact zeros are nudged so no vertex sits on the
    // surface (that is what keeps the output manifold).
    let eps = 1e-9 * h;
    let done = std::sync::atomic::AtomicUsize::new(0);
    let values: Vec<f64> = (0..n[2])
        .into_par_iter()
        .flat_map_iter(|z| {
            let mut slab = Vec::with_capacity(n[0] * n[1]);
            for y in 0..n[1] {
                for x in 0..n[0] {
                    let v = field.eval(at(x, y, z));
                    slab.push(if v.abs() < eps { eps } else { v });
                }
            }
            let d = done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
            progress(0.9 * d as f64 / n[2] as f64);
            slab
        })
        .collect();
    let id = |x: usize, y: usize, z: usize| (z * n[1] + y) * n[0] + x;
    let corner = |c: usize| (c & 1, (c >> 1) & 1, (c >> 2) & 1);
    const TETS: [[usize; 4]; 6] = [
        [0, 1, 3, 7],
        [0, 3, 2, 7],
        [0, 2, 6, 7],
        [0, 6, 4, 7],
        [0, 4, 5, 7],
        [0, 5, 1, 7],
    ];
    let mut verts: Vec<DVec3> = Vec::new();
    let mut edge_vertex: HashMap<(usize, usize), u32> = HashMap::new();
    let mut tris: Vec<[u32; 3]> = Vec::new();
    for z in 0..n[2] - 1 {
        for y in 0..n[1] - 1 {
            for x in 0..n[0] - 1 {
                let mut g = [0usize; 8];
                let mut inside = 0;
                for (c, slot) in g.iter_mut().enumerate() {
                    let (dx, dy, dz) = corner(c);
                    *slot = id(x + dx, y + dy, z + dz);
                    if values[*slot] < 0.0 {
                        inside += 1;
                    }
                }
                if inside == 0 || inside == 8 {
                    continue;
                }
                for tet in TETS {
                    let gi = tet.map(|c| g[c]);
                    let ins: Vec<usize> = (0..4).filter(|&k| values[gi[k]] < 0.0).collect();
                    let outs: Vec<usize> = (0..4).filter(|&k| values[gi[k]] >= 0.0).collect();
                    if ins.is_empty() || outs.is_empty() {
                        continue;
                    }
                    let mut vert = |a: usize, b: usize| -> u32 {
                        let (ga, gb) = (gi[a], gi[b]);
                        let key = (ga.min(gb), ga.max(gb));
                        *edge_vertex.entry(key).or_insert_with(|| {
                            let pos = |g: usize| {
                                let x = g % n[0];
                                let y = (g / n[0]) % n[1];
                                let z = g / (n[0] * n[1]);
                                at(x, y, z)
                            };
                            let (fa, fb) = (values[ga], values[gb]);
                            let t = fa / (fa - fb);
                            verts.push(pos(ga) + (pos(gb) - pos(ga)) * t);
                            verts.len() as u32 - 1
                        })
                    };
                    match ins.len() {
                        1 | 3 => {
                            // One vertex alone on its side: a triangle around it.
                            let (lone, rest) = if ins.len() == 1 {
                                (ins[0], &outs)
                            } else {
                                (outs[0], &ins)
                            };
                            let perm = [lone, rest[0], rest[1], rest[2]];
                            let mut t = [
                                vert(lone, rest[0]),
                                vert(lone, rest[1]),
                                vert(lone, rest[2]),
                            ];
                            // Facing away from a lone inside vertex, toward a lone outside one.
                            let flip = even(perm) != (ins.len() == 1);
                            if flip {
                                t.swap(1, 2);
                            }
                            tris.push(t);
                        }
                        _ => {
                            let (i, j, k, l) = (ins[0], ins[1], outs[0], outs[1]);
                            let mut q = [vert(i, k), vert(i, l), vert(j, l), vert(j, k)];
                            if !even([i, j, k, l]) {
                                q.reverse();
                            }
                            tris.push([q[0], q[1], q[2]]);
                            tris.push([q[0], q[2], q[3]]);
                        }
                    }
                }
            }
        }
    }
    progress(1.0);
    TriMesh::new(verts, tris)
}

fn even(p: [usize; 4]) -> bool {
    let mut inv = 0;
    for a in 0..4 {
        for b in a + 1..4 {
            if p[a] > p[b] {
                inv += 1;
            }
        }
    }
    inv % 2 == 0
}

/// Evens out triangle sizes without changing the shape: each pass moves every vertex to
/// its neighbours' centroid within the tangent plane, then back onto the implicit surface.
pub fn relax(mesh: &mut TriMesh, field: &SkinField, passes: usize, h: f64) {
    let nb = mesh.vertex_neighbours();
    for _ in 0..passes {
        let normals = mesh.vertex_normals();
        let old = &mesh.positions;
        let new: Vec<DVec3> = (0..old.len())
            .into_par_iter()
            .map(|i| {
                let p = old[i];
                if nb[i].is_empty() {
                    return p;
                }
                let c = nb[i].iter().map(|&j| old[j as usize]).sum::<DVec3>() / nb[i].len() as f64;
                let d = c - p;
                let moved = p + (d - normals[i] * d.dot(normals[i])) * 0.6;
                field.project(moved, h * 0.25)
            })
            .collect();
        mesh.positions = new;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tube_distance_is_exact_on_simple_cases() {
        let t = Primitive::Tube {
            a: DVec3::ZERO,
            b: DVec3::new(0.0, 0.0, 1.0),
            u: DVec3::X,
            ra: (0.2, 0.1),
            rb: (0.2, 0.1),
            round: (false, false),
        };
        assert!((t.distance(DVec3::new(0.5, 0.0, 0.5)) - 0.3).abs() < 1e-9);
        assert!((t.distance(DVec3::new(0.0, 0.3, 0.5)) - 0.2).abs() < 1e-9);
        assert!((t.distance(DVec3::new(0.0, 0.0, 1.5)) - 0.5).abs() < 1e-9);
        assert!(t.distance(DVec3::new(0.0, 0.0, 0.5)) < 0.0);
    }

    #[test]
    fn a_sole_clips_along_its_own_plane_and_only_near_its_hoof() {
        let ball = |center: DVec3| Primitive::Ellipsoid {
            center,
            axes: DMat3::IDENTITY,
            radii: DVec3::splat(0.1),
        };
        // Two balls dipping 5 cm below the ground, 1 m apart.
        let (a, b) = (DVec3::new(0.0, 0.05, 0.0), DVec3::new(1.0, 0.05, 0.0));
        let field = |ground: Ground| {
            SkinField::new(vec![ball(a), ball(b)], vec![0, 1], vec![1e-3; 2], ground)
        };
        let level = field(Ground::Level(0.0));
        let everywhere = Sole {
            point: DVec3::ZERO,
            normal: DVec3::Y,
            centre: DVec3::ZERO,
            reach: f64::INFINITY,
        };
        let same = field(Ground::Soles(vec![everywhere]));
        let (sunk, behind) = (DVec3::new(0.0, -0.03, 0.0), DVec3::new(-0.05, -0.02, 0.0));
        for p in [a, b, sunk, behind, b + DVec3::new(0.03, -0.02, 0.01)] {
            assert_eq!(level.eval(p), same.eval(p), "at {p}");
        }
        assert!(level.eval(sunk) > 0.0, "the level ground cuts below y = 0");
        assert!(
            level.eval(behind) > 0.0,
            "the level ground cuts below y = 0"
        );
        // The first ball's sole tipped 30° about z through its foot: it cuts the ball along
        // that plane (keeping what lies below y = 0 behind the foot); the second ball,
        // beyond its reach, is not cut at all.
        let n = DVec3::new(-(30f64.to_radians().sin()), 30f64.to_radians().cos(), 0.0);
        let tipped = field(Ground::Soles(vec![Sole {
            point: DVec3::ZERO,
            normal: n,
            centre: a,
            reach: 0.3,
        }]));
        assert!(
            tipped.eval(behind) < 0.0,
            "above the tipped sole, below the ground"
        );
        assert!(
            tipped.eval(a - n * 0.06) > 0.0,
            "1.7 cm beyond the tipped sole is cut"
        );
        let far = b - DVec3::Y * 0.08;
        assert!(
            tipped.eval(far) < 0.0,
            "the far ball is whole below the ground"
        );
    }

    #[test]
    fn a_block_crowded_with_components_keeps_every_one_near() {
        // 64 small blobs, each its own component, in one 5 cm block, as a scale model's
        // ribs and muscles are: the centre of every one is inside the skin.
        let centre = |i: usize| {
            let (x, y, z) = (i % 4, (i / 4) % 4, i / 16);
            DVec3::new(x as f64, y as f64, z as f64) * 0.01 + DVec3::splat(0.005)
        };
        let prims: Vec<Primitive> = (0..64)
            .map(|i| Primitive::Ellipsoid {
                center: centre(i) + DVec3::Y,
                axes: DMat3::IDENTITY,
                radii: DVec3::splat(0.002),
            })
            .collect();
        let groups = (0..prims.len() as u32).collect();
        let blends = vec![0.0005; prims.len()];
        let field = SkinField::new(prims, groups, blends, Ground::Level(0.0));
        for i in 0..64 {
            let f = field.eval(centre(i) + DVec3::Y);
            assert!(f < 0.0, "blob {i}'s centre is outside the skin: {f}");
        }
    }

    #[test]
    fn two_blobs_polygonize_to_one_closed_manifold_surface() {
        let prims = vec![
            Primitive::Ellipsoid {
                center: DVec3::new(0.0, 0.5, 0.0),
                axes: DMat3::IDENTITY,
                radii: DVec3::new(0.2, 0.3, 0.25),
            },
            Primitive::Tube {
                a: DVec3::new(0.0, 0.5, 0.0),
                b: DVec3::new(0.0, 0.5, 0.5),
                u: DVec3::X,
                ra: (0.08, 0.06),
                rb: (0.04, 0.04),
                round: (false, true),
            },
            // Crosses the ground: clipped flat there.
            Primitive::Ellipsoid {
                center: DVec3::new(0.0, 0.1, 0.0),
                axes: DMat3::IDENTITY,
                radii: DVec3::new(0.05, 0.25, 0.05),
            },
        ];
        let groups = (0..prims.len() as u32).collect();
        let blends = vec![0.01; prims.len()];
        let field = SkinField::new(prims, groups, blends, Ground::Level(0.0));
        let mut mesh = polygonize(&field, 0.02, &|_| {});
        let t = mesh.topology();
        assert!(t.watertight && t.manifold, "{t:?}");
        assert!(mesh.volume() > 0.0, "outward winding");
        relax(&mut mesh, &field, 3, 0.02);
        let t = mesh.topology();
        assert!(t.watertight && t.manifold);
        let (lo, _) = mesh.bounds().expect("bounds");
        assert!(lo.y > -0.005, "clipped at the ground: {}", lo.y);
        // Every vertex is back on the surface.
        let worst = mesh
            .positions
            .iter()
            .map(|p| field.eval(*p).abs())
            .fold(0.0, f64::max);
        assert!(worst < 2e-3, "{worst}");
    }
}
