//! The committed canonical horse: determinism of the build, and the counts the issue asks
//! for, computed from the model.

use crate::util::*;

#[test]
fn the_committed_artifact_is_byte_identical_to_a_fresh_build() {
    let tmp = tempdir();
    let out = tmp.path().join("horse.glb");
    let o = canter(
        &root(),
        &[
            "canonical",
            "build",
            "--quiet",
            "--out",
            out.to_str().expect("utf8"),
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let fresh = std::fs::read(&out).expect("fresh");
    let committed = std::fs::read(root().join("canonical/horse.glb")).expect("committed artifact");
    assert!(
        fresh == committed,
        "canonical/horse.glb is stale or the build is not deterministic: rebuild it with \
         `cargo run --release -- canonical build` ({} vs {} bytes)",
        fresh.len(),
        committed.len()
    );
}

#[test]
fn info_reports_the_layers_computed_from_the_model() {
    let o = canter(&root(), &["canonical", "info", "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("json");
    let n = |k: &str| v[k].as_u64().unwrap_or_else(|| panic!("field {k}: {v}"));
    assert!(n("segments") >= 98);
    assert!(n("bones") >= 97);
    assert!(n("muscles") >= 36);
    assert!(n("tissues") >= 8);
    assert!(
        (80_000..=100_000).contains(&n("skin_vertices")),
        "{}",
        n("skin_vertices")
    );
    assert!(n("skin_triangles") > n("skin_vertices"));
    assert!(
        (1_200..=2_000).contains(&n("feature_vertices")),
        "{}",
        n("feature_vertices")
    );
    assert_eq!(n("marker_vertices"), 89);
    assert!(n("zones") >= 16);
    assert_eq!(v["watertight"], true);
    assert_eq!(v["manifold"], true);
    let wh = v["withers_height_m"].as_f64().expect("withers");
    assert!((1.58..=1.68).contains(&wh), "withers height {wh}");
    let bl = v["body_length_m"].as_f64().expect("length");
    assert!((1.55..=1.75).contains(&bl), "body length {bl}");
    // The components against the skin: today a coffin bone reaches 16.8 mm through the
    // hoof wall (10 vertices beyond 5 mm); the info says which.
    let out = &v["components_outside"];
    assert!(out["max_mm"].as_f64().is_some_and(|m| m >= 0.0), "{out}");
    assert!(out["component"].is_string(), "{out}");
}

#[test]
fn the_model_loads_with_every_layer_consistent() {
    let bytes = std::fs::read(root().join("canonical/horse.glb")).expect("artifact");
    let m = canter::glb::read(&bytes).expect("load");
    // Markers in protocol order, each a skin vertex at its recorded position.
    let ids: Vec<&str> = canter::protocol::markers()
        .iter()
        .map(|p| p.id.as_str())
        .collect();
    let got: Vec<&str> = m.markers.iter().map(|k| k.id.as_str()).collect();
    assert_eq!(got, ids);
    for k in &m.markers {
        let v = m.skin.mesh.positions[k.vertex as usize];
        assert!(v.distance(k.position) < 1e-6, "{}", k.id);
    }
    // Anchors evaluated on the rest pose give back the rest positions.
    let rest = m.rest_transforms();
    let shapes: Vec<_> = m.muscles.iter().map(|mu| mu.shape(&rest)).collect();
    let mut worst: f64 = 0.0;
    for f in &m.features {
        let p = f.anchor.position(&rest, &shapes, &m.tissues);
        worst = worst.max(p.distance(m.skin.mesh.positions[f.vertex as usize]));
    }
    assert!(worst < 1e-4, "feature anchors off by {worst} m");
    // Every zone is used, and zones have neighbours (the skin is one piece).
    for (i, z) in m.zones.iter().enumerate() {
        assert!(
            m.skin.zone.iter().any(|x| *x as usize == i),
            "zone {} unused",
            z.name
        );
        assert!(!z.neighbours.is_empty(), "zone {} isolated", z.name);
    }
    // The left fore lower zone does not touch the right one: legs stay apart.
    let zi = |n: &str| m.zones.iter().position(|z| z.name == n).expect(n);
    assert!(
        !m.zones[zi("l_fore_lower")]
            .neighbours
            .contains(&zi("r_fore_lower"))
    );
    // Muscles exist on both sides.
    assert!(m.muscles.iter().any(|x| x.name.starts_with("l_")));
    assert!(m.muscles.iter().any(|x| x.name.starts_with("r_")));
}
