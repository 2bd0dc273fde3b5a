//! Wavefront OBJ of a model: the skin and each component as its own group.
//!
//! The file is in metres in the glTF world frame (+Y up, +Z toward the head, +X the
//! horse's left), rest pose. Group `skin` comes first, with one smooth vertex normal per
//! vertex (`f a//a b//b c//c`); then one group per bone (`bone:<name>`), muscle
//! (`muscle:<name>`) and tissue ellipsoid (`tissue:<name>`), without normals. Vertex
//! indices are 1-based and global across groups, as OBJ requires; since the skin comes
//! first its vertex and normal indices coincide.

use crate::geometry::TriMesh;
use crate::model::Canonical;
use std::fmt::Write;

/// Decimals written for coordinates (micrometres) and normal components.
const DECIMALS: usize = 6;

/// The model as a Wavefront OBJ text: the skin with normals, then every bone, muscle and
/// tissue as a named group (see the module documentation for the layout).
pub fn write_obj(model: &Canonical) -> String {
    let bones = model.bone_meshes_world();
    let muscles = model.muscle_meshes_world();
    let tissues = model.tissue_meshes_world();
    let mut groups: Vec<(String, &TriMesh)> =
        Vec::with_capacity(bones.len() + muscles.len() + tissues.len());
    groups.extend(
        model
            .bones
            .iter()
            .zip(&bones)
            .map(|(b, m)| (format!("bone:{}", group_name(&b.name)), m)),
    );
    groups.extend(
        model
            .muscles
            .iter()
            .zip(&muscles)
            .map(|(x, m)| (format!("muscle:{}", group_name(&x.name)), m)),
    );
    groups.extend(
        model
            .tissues
            .iter()
            .zip(&tissues)
            .map(|(t, m)| (format!("tissue:{}", group_name(&t.name)), m)),
    );

    let skin = &model.skin.mesh;
    let component_vertices: usize = groups.iter().map(|(_, m)| m.positions.len()).sum();
    let component_triangles: usize = groups.iter().map(|(_, m)| m.triangles.len()).sum();
    // About 32 bytes a vertex or normal line, 60 a skin face and 30 a component face.
    let capacity = 1024
        + 64 * skin.positions.len()
        + 60 * skin.triangles.len()
        + 32 * component_vertices
        + 30 * component_triangles
        + 32 * groups.len();
    let mut s = String::with_capacity(capacity);
    // Writing to a String cannot fail.
    let _ = write_into(&mut s, model, &groups);
    s
}

/// Writes the OBJ text into `w`: header, the skin group, then `groups` in order.
fn write_into(
    w: &mut impl Write,
    model: &Canonical,
    groups: &[(String, &TriMesh)],
) -> std::fmt::Result {
    let skin = &model.skin.mesh;
    writeln!(
        w,
        "# Wavefront OBJ written by canter {}: {}",
        env!("CARGO_PKG_VERSION"),
        model.name
    )?;
    writeln!(
        w,
        "# units: metres; frame: glTF world, +Y up, +Z toward the head, +X the horse's left"
    )?;
    writeln!(
        w,
        "# groups: skin ({} vertices, {} triangles, with normals), {} bones, {} muscles, {} tissues",
        skin.positions.len(),
        skin.triangles.len(),
        model.bones.len(),
        model.muscles.len(),
        model.tissues.len()
    )?;
    writeln!(w, "# rest pose; vertex indices are 1-based and global")?;

    writeln!(w, "g skin")?;
    for p in &skin.positions {
        writeln!(
            w,
            "v {:.DECIMALS$} {:.DECIMALS$} {:.DECIMALS$}",
            p.x, p.y, p.z
        )?;
    }
    for n in skin.vertex_normals() {
        writeln!(
            w,
            "vn {:.DECIMALS$} {:.DECIMALS$} {:.DECIMALS$}",
            n.x, n.y, n.z
        )?;
    }
    for t in &skin.triangles {
        let [a, b, c] = t.map(|i| u64::from(i) + 1);
        writeln!(w, "f {a}//{a} {b}//{b} {c}//{c}")?;
    }

    let mut base = skin.positions.len() as u64 + 1;
    for (name, mesh) in groups {
        writeln!(w, "g {name}")?;
        for p in &mesh.positions {
            writeln!(
                w,
                "v {:.DECIMALS$} {:.DECIMALS$} {:.DECIMALS$}",
                p.x, p.y, p.z
            )?;
        }
        for t in &mesh.triangles {
            let [a, b, c] = t.map(|i| u64::from(i) + base);
            writeln!(w, "f {a} {b} {c}")?;
        }
        base += mesh.positions.len() as u64;
    }
    Ok(())
}

/// `name` with whitespace replaced by `_`, since an OBJ group name ends at whitespace.
fn group_name(name: &str) -> String {
    name.chars()
        .map(|c| if c.is_whitespace() { '_' } else { c })
        .collect()
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::model::{Anchor, Bone, Marker, Segment, Side, SkinMesh, Tissue};
    use glam::{DAffine3, DQuat, DVec3};

    /// A closed tetrahedron with corners at `o` + the unit axes.
    fn tetra(o: DVec3, size: f64) -> TriMesh {
        TriMesh::new(
            vec![
                o,
                o + DVec3::X * size,
                o + DVec3::Y * size,
                o + DVec3::Z * size,
            ],
            vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]],
        )
    }

    /// A two-segment model: a root and a child 1 m up it, a bone on each, one tissue on
    /// the child, a tetrahedral skin and two markers (one on a bone, one on the tissue).
    pub(crate) fn tiny() -> Canonical {
        let root_w = DAffine3::from_translation(DVec3::new(0.0, 1.0, 0.0));
        let child_p = DAffine3::from_translation(DVec3::new(0.0, 0.0, 0.5));
        let seg = |name: &str, parent, w: DAffine3, p: DAffine3| Segment {
            name: name.to_string(),
            parent,
            side: Side::Midline,
            zone: 0,
            world_from_segment: w,
            parent_from_segment: p,
            tip: DVec3::Z * 0.5,
            axis: DVec3::X,
        };
        let segments = vec![
            seg("l6", None, root_w, root_w),
            seg("l_femur", Some(0), root_w * child_p, child_p),
        ];
        let bones = vec![
            Bone {
                name: "l6".into(),
                segment: 0,
                mesh: tetra(DVec3::ZERO, 0.1),
            },
            Bone {
                name: "l_femur".into(),
                segment: 1,
                mesh: tetra(DVec3::ZERO, 0.2),
            },
        ];
        let tissues = vec![Tissue {
            name: "l_rump".into(),
            segment: 1,
            center: DVec3::new(0.0, 0.1, 0.0),
            rotation: DQuat::IDENTITY,
            radii: DVec3::new(0.1, 0.2, 0.3),
        }];
        let skin = tetra(DVec3::new(-1.0, 0.0, -1.0), 2.0);
        let markers = vec![
            Marker {
                id: "withers".into(),
                vertex: 2,
                position: skin.positions[2],
                anchor: Anchor::Bone {
                    segment: 0,
                    local: DVec3::ZERO,
                },
            },
            Marker {
                id: "l_tuber_coxae".into(),
                vertex: 3,
                position: skin.positions[3],
                anchor: Anchor::Tissue {
                    tissue: 0,
                    unit: DVec3::X,
                },
            },
        ];
        Canonical {
            name: "tiny".into(),
            segments,
            bones,
            muscles: Vec::new(),
            tissues,
            skin: SkinMesh {
                zone: vec![0; skin.positions.len()],
                mesh: skin,
            },
            features: Vec::new(),
            markers,
            zones: Vec::new(),
            morph: Default::default(),
        }
    }

    #[test]
    fn groups_indices_and_normals_are_consistent() {
        let m = tiny();
        let text = write_obj(&m);
        let tissue_vertices = m.tissue_meshes_world()[0].positions.len();
        let mut vertices = Vec::new();
        let mut normals = 0;
        let mut groups = Vec::new();
        let mut faces: Vec<(String, Vec<String>)> = Vec::new();
        for line in text.lines() {
            let mut f = line.split_whitespace();
            match f.next() {
                Some("v") => {
                    let xyz: Vec<f64> = f.map(|x| x.parse().unwrap()).collect();
                    assert_eq!(xyz.len(), 3, "{line}");
                    vertices.push(DVec3::new(xyz[0], xyz[1], xyz[2]));
                }
                Some("vn") => normals += 1,
                Some("g") => groups.push(f.next().unwrap().to_string()),
                Some("f") => faces.push((
                    groups.last().unwrap().clone(),
                    f.map(String::from).collect(),
                )),
                Some(c) => assert!(c.starts_with('#'), "{line}"),
                None => {}
            }
        }
        assert_eq!(groups, ["skin", "bone:l6", "bone:l_femur", "tissue:l_rump"]);
        assert_eq!(vertices.len(), 4 + 4 + 4 + tissue_vertices);
        assert_eq!(normals, 4);
        assert_eq!(
            faces.len(),
            4 + 4 + 4 + m.tissue_meshes_world()[0].triangles.len()
        );
        for (g, corners) in &faces {
            assert_eq!(corners.len(), 3);
            for c in corners {
                if g == "skin" {
                    let (v, n) = c.split_once("//").unwrap();
                    assert_eq!(v, n);
                    assert!((1..=4).contains(&v.parse::<usize>().unwrap()));
                } else {
                    assert!(!c.contains('/'), "{c}");
                    let i: usize = c.parse().unwrap();
                    assert!(i > 4 && i <= vertices.len(), "{g}: {i}");
                }
            }
        }
        // The child's bone sits 1 m up and 0.5 m forward (world), the root's at 1 m up.
        assert_eq!(vertices[4], DVec3::new(0.0, 1.0, 0.0));
        assert_eq!(vertices[8], DVec3::new(0.0, 1.0, 0.5));
        assert_eq!(vertices[9], DVec3::new(0.2, 1.0, 0.5));
        // The femur group's first face refers to its own first vertices (9..=12).
        let femur: Vec<&Vec<String>> = faces
            .iter()
            .filter(|(g, _)| g == "bone:l_femur")
            .map(|(_, c)| c)
            .collect();
        assert_eq!(femur[0], &["9", "11", "10"]);
    }

    #[test]
    fn names_with_spaces_stay_one_token() {
        assert_eq!(group_name("long head"), "long_head");
    }
}
