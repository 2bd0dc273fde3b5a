//! Geodesic zones (§4): each skin vertex takes the zone of the segment whose bone or tissue
//! is nearest, then labels are cleaned so each zone is one connected patch, and zones that
//! share a skin edge become neighbours.

use crate::geometry::{Bvh, TriMesh};
use crate::model::{Bone, Tissue};
use crate::spec::Resolved;
use glam::DAffine3;
use rayon::prelude::*;

/// Zone of each skin vertex and each zone's neighbours.
pub fn assign(
    r: &Resolved,
    world: &[DAffine3],
    bones: &[Bone],
    tissues: &[Tissue],
    skin: &TriMesh,
) -> (Vec<u16>, Vec<Vec<usize>>) {
    let mut all = TriMesh::default();
    let mut owner: Vec<u16> = Vec::new();
    for b in bones {
        let m = b.mesh.transformed(&glam::DMat4::from(world[b.segment]));
        owner.extend(std::iter::repeat_n(
            r.segments[b.segment].zone as u16,
            m.triangles.len(),
        ));
        all.append(&m);
    }
    for t in tissues {
        let w = world[t.segment];
        let m = t.mesh(&w, 16, 8);
        owner.extend(std::iter::repeat_n(
            r.segments[t.segment].zone as u16,
            m.triangles.len(),
        ));
        all.append(&m);
    }
    let bvh = Bvh::new(&all);
    let mut zone: Vec<u16> = skin
        .positions
        .par_iter()
        .map(|p| {
            bvh.closest_point(*p, f64::INFINITY)
                .map(|c| owner[c.triangle as usize])
                .unwrap_or(0)
        })
        .collect();
    let nb = skin.vertex_neighbours();
    let nz = r.zones.len();
    // Majority smoothing, then island removal: every zone keeps only its largest patch.
    for _ in 0..2 {
        zone = (0..zone.len())
            .map(|i| {
                let mut counts = std::collections::BTreeMap::new();
                for &j in &nb[i] {
                    *counts.entry(zone[j as usize]).or_insert(0usize) += 1;
                }
                let own = counts.get(&zone[i]).copied().unwrap_or(0);
                match counts
                    .iter()
                    .max_by_key(|(z, c)| (**c, std::cmp::Reverse(**z)))
                {
                    Some((z, c)) if *c > own + 1 => *z,
                    _ => zone[i],
                }
            })
            .collect();
    }
    for _ in 0..6 {
        let (label, sizes, comp_zone) = patches(&zone, &nb);
        let mut biggest = vec![usize::MAX; nz];
        for (c, &z) in comp_zone.iter().enumerate() {
            let b = &mut biggest[z as usize];
            if *b == usize::MAX || sizes[c] > sizes[*b] {
                *b = c;
            }
        }
        let mut changed = false;
        let mut new = zone.clone();
        for i in 0..zone.len() {
            let c = label[i] as usize;
            if biggest[zone[i] as usize] == c {
                continue;
            }
            // Take the most common zone across this island's border.
            if let Some(&j) = nb[i].iter().find(|&&j| label[j as usize] as usize != c) {
                new[i] = zone[j as usize];
                changed = true;
            }
        }
        zone = new;
        if !changed {
            break;
        }
    }
    let mut neighbours = vec![std::collections::BTreeSet::new(); nz];
    for t in &skin.triangles {
        for k in 0..3 {
            let (a, b) = (
                zone[t[k] as usize] as usize,
                zone[t[(k + 1) % 3] as usize] as usize,
            );
            if a != b {
                neighbours[a].insert(b);
                neighbours[b].insert(a);
            }
        }
    }
    (
        zone,
        neighbours
            .into_iter()
            .map(|s| s.into_iter().collect())
            .collect(),
    )
}

/// Connected same-zone patches: label per vertex, patch sizes, patch zone.
fn patches(zone: &[u16], nb: &[Vec<u32>]) -> (Vec<u32>, Vec<usize>, Vec<u16>) {
    let mut label = vec![u32::MAX; zone.len()];
    let mut sizes = Vec::new();
    let mut zs = Vec::new();
    for s in 0..zone.len() {
        if label[s] != u32::MAX {
            continue;
        }
        let id = sizes.len() as u32;
        let mut stack = vec![s as u32];
        label[s] = id;
        let mut n = 0;
        while let Some(v) = stack.pop() {
            n += 1;
            for &w in &nb[v as usize] {
                if label[w as usize] == u32::MAX && zone[w as usize] == zone[s] {
                    label[w as usize] = id;
                    stack.push(w);
                }
            }
        }
        sizes.push(n);
        zs.push(zone[s]);
    }
    (label, sizes, zs)
}
