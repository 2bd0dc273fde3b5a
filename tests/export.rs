//! `canter export` on the committed canonical: the OBJ and CSV files parsed back and
//! checked against the model, and the errors a user meets (bad format, missing model).

use crate::util::*;
use std::collections::HashSet;

/// Runs `canter export canonical/horse.glb --format FORMAT --out DIR/FILE` and returns the
/// file's bytes and the printed line.
fn export(format: &str, file: &str) -> (Vec<u8>, String) {
    let tmp = tempdir();
    let out = tmp.path().join("sub").join(file);
    let model = root().join("canonical/horse.glb");
    let o = canter(
        tmp.path(),
        &[
            "export",
            model.to_str().expect("utf8"),
            "--format",
            format,
            "--out",
            out.to_str().expect("utf8"),
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    (std::fs::read(&out).expect("written"), stdout(&o))
}

#[test]
fn obj_holds_the_skin_with_normals_and_every_component_as_a_group() {
    let m = canonical();
    let (bytes, printed) = export("obj", "horse.obj");
    let skin = &m.skin.mesh;
    assert!(
        printed.contains("horse.obj")
            && printed.contains(&format!(
                "{} skin vertices, {} bones, {} muscles, {} tissues",
                skin.positions.len(),
                m.bones.len(),
                m.muscles.len(),
                m.tissues.len()
            )),
        "{printed}"
    );
    let text = String::from_utf8(bytes).expect("utf8");
    assert!(
        text.starts_with("# Wavefront OBJ written by canter"),
        "{}",
        &text[..200]
    );
    assert!(text.contains("metres") && text.contains("+Y up"));

    let meshes: Vec<_> = [
        m.bone_meshes_world(),
        m.muscle_meshes_world(),
        m.tissue_meshes_world(),
    ]
    .concat();
    let component_vertices: usize = meshes.iter().map(|x| x.positions.len()).sum();
    let component_triangles: usize = meshes.iter().map(|x| x.triangles.len()).sum();

    let (mut v, mut vn, mut f, mut skin_faces) = (0usize, 0usize, 0usize, 0usize);
    let mut groups: Vec<&str> = Vec::new();
    let mut faces: Vec<[usize; 3]> = Vec::new();
    let mut first_skin_vertex = None;
    for line in text.lines() {
        let mut w = line.split_whitespace();
        match w.next() {
            Some("v") => {
                let xyz: Vec<f64> = w.map(|x| x.parse().expect("number")).collect();
                assert_eq!(xyz.len(), 3, "{line}");
                first_skin_vertex.get_or_insert(xyz);
                v += 1;
            }
            Some("vn") => {
                let n: Vec<f64> = w.map(|x| x.parse().expect("number")).collect();
                let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
                assert!(len == 0.0 || (len - 1.0).abs() < 1e-5, "{line}");
                vn += 1;
            }
            Some("g") => groups.push(w.next().expect("group name")),
            Some("f") => {
                let in_skin = groups.last() == Some(&"skin");
                let c: Vec<usize> = w
                    .map(|c| {
                        if in_skin {
                            let (a, b) = c.split_once("//").expect("v//vn in the skin");
                            assert_eq!(a, b, "{line}");
                            a.parse().expect("index")
                        } else {
                            c.parse().expect("index")
                        }
                    })
                    .collect();
                assert_eq!(c.len(), 3, "{line}");
                faces.push([c[0], c[1], c[2]]);
                f += 1;
                skin_faces += usize::from(in_skin);
            }
            Some(c) => assert!(c.starts_with('#'), "unexpected line {line}"),
            None => {}
        }
    }
    assert_eq!(v, skin.positions.len() + component_vertices);
    assert_eq!(vn, skin.positions.len());
    assert_eq!(skin_faces, skin.triangles.len());
    assert_eq!(f, skin.triangles.len() + component_triangles);
    // Skin faces index only skin vertices (and their normals); all faces are in range.
    for (i, t) in faces.iter().enumerate() {
        for &c in t {
            assert!(c >= 1 && c <= v, "face {i}: index {c} out of 1..={v}");
            if i < skin_faces {
                assert!(c <= skin.positions.len(), "skin face {i}: {c}");
            }
        }
    }
    let first = first_skin_vertex.expect("a vertex");
    let p = skin.positions[0];
    assert!(
        (first[0] - p.x).abs() < 1e-6
            && (first[1] - p.y).abs() < 1e-6
            && (first[2] - p.z).abs() < 1e-6
    );

    let mut expected = vec!["skin".to_string()];
    expected.extend(m.bones.iter().map(|b| format!("bone:{}", b.name)));
    expected.extend(m.muscles.iter().map(|x| format!("muscle:{}", x.name)));
    expected.extend(m.tissues.iter().map(|t| format!("tissue:{}", t.name)));
    assert_eq!(groups, expected);
    let unique: HashSet<_> = groups.iter().collect();
    assert_eq!(unique.len(), groups.len(), "group names repeat");
    for g in ["bone:skull", "muscle:l_gluteus_medius", "tissue:l_rump"] {
        assert!(groups.contains(&g), "{g} missing");
    }
}

#[test]
fn csv_holds_the_markers_in_protocol_order_and_one_joint_per_segment() {
    let m = canonical();
    let (bytes, printed) = export("csv", "horse.csv");
    assert!(
        printed.contains("horse.csv")
            && printed.contains(&format!("89 markers, {} joint centres", m.segments.len())),
        "{printed}"
    );
    let mut r = csv::Reader::from_reader(bytes.as_slice());
    let headers: Vec<String> = r
        .headers()
        .expect("header")
        .iter()
        .map(String::from)
        .collect();
    assert_eq!(
        &headers[..6],
        ["kind", "name", "parent", "x_m", "y_m", "z_m"]
    );
    let col = |name: &str| headers.iter().position(|h| h == name).expect(name);
    let (kind, name, parent, anchor, segment) = (
        col("kind"),
        col("name"),
        col("parent"),
        col("anchor"),
        col("segment"),
    );
    let recs: Vec<csv::StringRecord> = r.records().map(|x| x.expect("record")).collect();
    let xyz = |rec: &csv::StringRecord| -> [f64; 3] {
        [3, 4, 5].map(|i| rec[i].parse::<f64>().expect("coordinate"))
    };
    let close = |a: [f64; 3], b: glam::DVec3| {
        (a[0] - b.x).abs() < 1e-6 && (a[1] - b.y).abs() < 1e-6 && (a[2] - b.z).abs() < 1e-6
    };

    let markers: Vec<_> = recs.iter().filter(|r| &r[kind] == "marker").collect();
    let joints: Vec<_> = recs.iter().filter(|r| &r[kind] == "joint").collect();
    assert_eq!(markers.len() + joints.len(), recs.len(), "other kinds");
    assert_eq!(markers.len(), 89);
    let protocol: Vec<&str> = canter::protocol::markers()
        .iter()
        .map(|x| x.id.as_str())
        .collect();
    let ids: Vec<&str> = markers.iter().map(|r| &r[name]).collect();
    assert_eq!(ids, protocol);
    for r in &markers {
        let mk = m.marker(&r[name]).expect("model marker");
        assert!(close(xyz(r), mk.position), "{}: {:?}", &r[name], r);
        assert_eq!(&r[parent], "");
        assert!(["bone", "muscle", "tissue"].contains(&&r[anchor]), "{r:?}");
        if &r[anchor] != "muscle" {
            assert!(m.segment(&r[segment]).is_some(), "{r:?}");
        }
    }

    assert_eq!(joints.len(), m.segments.len());
    for (r, s) in joints.iter().zip(&m.segments) {
        assert_eq!(&r[name], s.name);
        let want = s.parent.map(|p| m.segments[p].name.as_str()).unwrap_or("");
        assert_eq!(&r[parent], want, "{}", s.name);
        assert!(
            close(xyz(r), s.world_from_segment.translation),
            "{}",
            s.name
        );
    }
    let roots: Vec<_> = joints.iter().filter(|r| r[parent].is_empty()).collect();
    assert_eq!(roots.len(), 1);
    let root_segment = m
        .segments
        .iter()
        .find(|s| s.parent.is_none())
        .expect("root");
    assert_eq!(&roots[0][name], root_segment.name);
}

#[test]
fn a_bad_format_fails_naming_it_and_the_valid_ones() {
    let tmp = tempdir();
    let model = root().join("canonical/horse.glb");
    let o = canter(
        tmp.path(),
        &[
            "export",
            model.to_str().expect("utf8"),
            "--format",
            "stl",
            "--out",
            "x.stl",
        ],
    );
    assert_eq!(o.status.code(), Some(1));
    let err = stderr(&o);
    assert!(err.contains("`stl`"), "{err}");
    for f in ["obj", "gltf", "csv"] {
        assert!(err.contains(f), "{err}");
    }
    assert!(!tmp.path().join("x.stl").exists());
}

#[test]
fn a_missing_model_fails_naming_the_path() {
    let tmp = tempdir();
    let o = canter(
        tmp.path(),
        &[
            "export",
            "no/such/horse.glb",
            "--format",
            "obj",
            "--out",
            "x.obj",
        ],
    );
    assert_eq!(o.status.code(), Some(1));
    let err = stderr(&o);
    assert!(err.contains("no/such/horse.glb"), "{err}");
    assert!(!tmp.path().join("x.obj").exists());
}
