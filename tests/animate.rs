//! `canter animate` and `canter export --format gltf`: a morphed pony walks, the GLB
//! validates, holds the walk the way stock viewers play it, and reads back as the model.

use crate::gltf_validator::validate;
use crate::util::{canonical, canter, morphed_pony, root, stderr, stdout, tempdir};
use serde_json::Value;
use std::path::Path;

/// The validator's error count, with its messages on failure.
fn assert_valid(file: &Path) {
    let report = validate(file);
    let issues = &report["issues"];
    assert_eq!(
        issues["numErrors"].as_u64(),
        Some(0),
        "{}: {}",
        file.display(),
        serde_json::to_string_pretty(&issues["messages"]).unwrap_or_default()
    );
    assert_eq!(
        issues["numWarnings"].as_u64(),
        Some(0),
        "{}",
        issues["messages"]
    );
}

#[test]
fn a_morphed_pony_walks_into_a_valid_glb() {
    let tmp = tempdir();
    let d = tmp.path();
    let morphed = morphed_pony(d, 3);
    let o = canter(
        d,
        &[
            "animate",
            morphed.to_str().expect("utf8"),
            "--gait",
            "walk",
            "--cycles",
            "3",
            "--fps",
            "24",
            "--out",
            "walk.glb",
            "--render",
            "walk.png",
            "--json",
        ],
    );
    assert!(o.status.success(), "animate: {}", stderr(&o));
    let s: Value = serde_json::from_str(&stdout(&o)).expect("--json");
    let per = s["frames_per_stride"].as_u64().expect("frames_per_stride");
    assert_eq!(s["frames"].as_u64(), Some(3 * per + 1), "{s}");
    let stride = s["stride_s"].as_f64().expect("stride_s");
    assert!(
        (0.9..=1.0).contains(&stride),
        "a pony's stride is 0.9–1.0 s: {s}"
    );
    assert!(s["ms_per_frame"].as_f64().is_some_and(|v| v > 0.0), "{s}");
    assert!(
        s["foot_slip_mm"].as_f64().is_some_and(|v| v.is_finite()),
        "{s}"
    );
    // The withers rise twice a stride (reference §5.2: by about 2–4 cm).
    assert_eq!(s["withers_rises"].as_u64(), Some(2), "{s}");
    let withers = s["withers_range_mm"].as_f64().expect("withers_range_mm");
    assert!((10.0..=100.0).contains(&withers), "{s}");
    // The frame whose components reach farthest through the skin, named.
    let o = &s["components_outside_mm"];
    assert!(o["max"].as_f64().is_some_and(|v| v >= 0.0), "{s}");
    assert!(o["frame"].as_u64().is_some(), "{s}");
    assert!(o["component"].is_string(), "{s}");
    // The stride's least whole frame is reported, within the stride.
    let q = &s["skin_quality"];
    assert!(q["torn_edges"].is_u64() && q["new_folds"].is_u64(), "{s}");
    let per = s["frames_per_stride"].as_u64().expect("frames_per_stride");
    assert!(q["frame"].as_u64().is_some_and(|f| f < per), "{s}");
    assert!(
        q["max_edge_ratio"].as_f64().is_some_and(|r| r >= 1.0),
        "{s}"
    );
    // Every frame mended where a bend squashes it: before the mend, this pony's worst
    // frame had 98 torn edges and 52 new folds. A stride's worst frame still keeps an edge
    // or two past the limit (walking the full rest state: 2, in one frame of 22).
    assert!(q["torn_edges"].as_u64().is_some_and(|n| n <= 3), "{s}");
    assert!(q["new_folds"].as_u64().is_some_and(|n| n <= 10), "{s}");
    assert!(d.join("walk.png").exists());

    let walk = d.join("walk.glb");
    assert_valid(&walk);
    let bytes = std::fs::read(&walk).expect("walk.glb");
    // canter reads the walk back as the model at rest.
    let rest = canter::glb::read(&std::fs::read(&morphed).expect("morphed")).expect("morphed");
    let back = canter::glb::read(&bytes).expect("walk.glb as a model");
    assert_eq!(back.segments.len(), rest.segments.len());
    assert_eq!(
        back.skin.mesh.positions.len(),
        rest.skin.mesh.positions.len()
    );
    // One animation: TRS keys on every segment, weights keys on the skin.
    // The gltf crate refuses the (required) KHR_mesh_quantization; its reader is used here
    // for the document's structure only, unvalidated (the Khronos validator passed it).
    let doc = gltf::Gltf::from_slice_without_validation(&bytes)
        .expect("gltf")
        .document;
    assert!(
        doc.extensions_required()
            .any(|e| e == "KHR_mesh_quantization"),
        "the walk's targets are quantized"
    );
    let anims: Vec<_> = doc.animations().collect();
    assert_eq!(anims.len(), 1);
    let channels: Vec<_> = anims[0].channels().collect();
    let targets = |name: &str| {
        channels
            .iter()
            .filter(|c| c.target().node().name() == Some(name))
            .map(|c| format!("{:?}", c.target().property()))
            .collect::<Vec<_>>()
    };
    assert!(targets("segment:l_fore_cannon").contains(&"Rotation".to_string()));
    assert_eq!(targets("skin"), ["MorphTargetWeights"]);
    let skin = doc
        .meshes()
        .find(|m| m.name() == Some("skin"))
        .expect("skin mesh");
    let prim = skin.primitives().next().expect("primitive");
    assert_eq!(prim.morph_targets().count() as u64, per);
    // Skinned to the segments (one joint per segment).
    let skin_node = doc
        .nodes()
        .find(|n| n.name() == Some("skin"))
        .expect("skin node");
    assert_eq!(
        skin_node.skin().map(|s| s.joints().count()),
        Some(rest.segments.len())
    );
    assert!(prim.get(&gltf::Semantic::Joints(0)).is_some());
    assert!(
        prim.get(&gltf::Semantic::Normals).is_some(),
        "the skin has normals"
    );
    // The longest channel spans the whole walk.
    let end = channels
        .iter()
        .filter_map(|c| c.sampler().input().max())
        .filter_map(|v| v.as_array().and_then(|a| a.first()).and_then(Value::as_f64))
        .fold(0.0, f64::max);
    assert!(
        (end - (3 * per) as f64 / 24.0).abs() < 1e-4,
        "ends at {end} s"
    );
}

/// The walk a viewer plays from the file (skinning plus the residual morph targets, decoded
/// by the specification in `gltf_eval`) is the walk canter computed, key by key: the skin
/// within the residuals' tolerance, every muscle, and in a file a quarter of the dense one's
/// size.
#[test]
fn the_file_plays_the_walk_canter_computed() {
    let tmp = tempdir();
    let morphed = morphed_pony(tmp.path(), 5);
    let model = canter::glb::read(&std::fs::read(morphed).expect("morphed")).expect("model");
    let (rest, _) = canter::export::gltf::normalised(&model, canonical()).expect("rest state");
    let options = canter::morph::skin::SkinOptions::paper(&rest);
    let anim = canter::export::gltf::walk(&rest, options, 2, 24.0).expect("walk");
    let bytes =
        canter::export::gltf::glb(&rest, Some(&anim), canter::glb::Layers::ALL).expect("glb");
    let file = crate::gltf_eval::Gltf::parse(&bytes);
    let clip = &anim.clip;
    let skin = file.node_named("skin");
    let muscles: Vec<usize> = rest
        .muscles
        .iter()
        .map(|m| file.node_named(&format!("muscle:{}", m.name)))
        .collect();
    let limit = canter::glb::POSITION_TOLERANCE + 1e-4;
    let mut skin_errors = Vec::new();
    let mut muscle_worst: f64 = 0.0;
    // Where a component comes near, the file draws no skin vertex inward of canter's
    // (it left out up to 2 mm there before, and the components showed through).
    let mut sunk: f64 = 0.0;
    let mut close = 0;
    for key in 0..clip.times.len() {
        let target = clip.target_of_key[key];
        let shift = clip.travel[key];
        let played = file.posed(skin, key);
        for (p, q) in played.iter().zip(&clip.skin[target]) {
            skin_errors.push(p.distance(*q + shift));
        }
        let normals = canter::geometry::TriMesh::new(
            clip.skin[target].clone(),
            rest.skin.mesh.triangles.clone(),
        )
        .vertex_normals();
        for &v in &clip.skin_close[target] {
            let v = v as usize;
            let inward = -(played[v] - (clip.skin[target][v] + shift)).dot(normals[v]);
            sunk = sunk.max(inward);
            close += 1;
        }
        for (mi, &node) in muscles.iter().enumerate() {
            let played = file.posed(node, key);
            for (p, q) in played.iter().zip(&clip.muscles[target][mi]) {
                muscle_worst = muscle_worst.max(p.distance(*q + shift));
            }
        }
    }
    skin_errors.sort_by(f64::total_cmp);
    let worst = skin_errors.last().copied().unwrap_or(f64::NAN);
    let median = skin_errors[skin_errors.len() / 2];
    eprintln!(
        "skin as played: median {:.3} mm, worst {:.3} mm; muscles worst {:.3} mm; file {:.1} MB",
        median * 1e3,
        worst * 1e3,
        muscle_worst * 1e3,
        bytes.len() as f64 / 1e6
    );
    assert!(
        worst < limit,
        "the skin is played {worst} m from canter's walk"
    );
    assert!(median < 5e-4, "median {median} m");
    eprintln!(
        "skin near components as played: at most {:.3} mm inward over {close} vertex-frames",
        sunk * 1e3
    );
    assert!(close > 0, "no skin vertex near a component in any frame");
    // The components stand 1 mm under the skin; half of that is the most it may lose.
    assert!(
        sunk < 5e-4,
        "the file draws the skin {sunk} m inward of canter's where a component is near"
    );
    assert!(
        muscle_worst < limit,
        "a muscle is played {muscle_worst} m off"
    );
    // One full float target per frame would take 24 bytes a vertex; the residuals a
    // fraction of that.
    let dense = clip.skin.len() * rest.skin.mesh.positions.len() * 24;
    assert!(
        bytes.len() * 3 < dense,
        "{} bytes for {dense} of dense targets",
        bytes.len()
    );
}

/// What a viewer shows of the walk with every layer on is the skin: no bone, muscle or
/// tissue vertex, nor a point of their faces near the skin, more than 5 mm outside the
/// posed skin in any frame of `model`'s walk at `fps`, and no frame torn more than 3 edges.
/// The skin is pushed out over what reaches it (`geometry::cover`); before, the
/// canonical's walk reached 36.4 mm (the belly tissue) and the demo pony's 35.4 mm (the
/// barrel). One test per model, so that the harness walks them side by side.
fn walks_with_nothing_through_its_skin(name: &str, model: &Path, fps: &str, dir: &Path) {
    let o = canter(
        dir,
        &[
            "animate",
            model.to_str().expect("utf8"),
            "--cycles",
            "1",
            "--fps",
            fps,
            "--out",
            "walk.glb",
            "--json",
        ],
    );
    assert!(o.status.success(), "animate {name}: {}", stderr(&o));
    let s: Value = serde_json::from_str(&stdout(&o)).expect("animate --json");
    let c = &s["components_outside_mm"];
    let max = c["max"].as_f64().expect("max");
    eprintln!(
        "components outside {name}'s walking skin: {max:.1} mm ({})",
        c["component"]
    );
    assert_eq!(c["vertices_beyond_limit"].as_u64(), Some(0), "{name}: {c}");
    assert!(max <= 5.0, "{name}: {c}");
    // The push does not tear the skin: every frame as whole as before it.
    let q = &s["skin_quality"];
    assert!(
        q["torn_edges"].as_u64().is_some_and(|n| n <= 3),
        "{name}: {q}"
    );
}

/// `canter synth` with `args` into `dir`, then its markers morphed: the morphed model.
fn synth_and_morph(dir: &Path, args: &[&str]) -> std::path::PathBuf {
    let o = canter(dir, &[&["synth"], args, &["--out", "t"]].concat());
    assert!(o.status.success(), "synth {args:?}: {}", stderr(&o));
    let o = canter(dir, &["morph", "--markers", "t/markers.csv", "--out", "m"]);
    assert!(o.status.success(), "morph {args:?}: {}", stderr(&o));
    dir.join("m/morphed.glb")
}

/// A preset's synthetic horse (seed 5) morphed from its markers, and its walk.
fn preset_walks_with_nothing_through_its_skin(preset: &str) {
    let tmp = tempdir();
    let model = synth_and_morph(tmp.path(), &["--preset", preset, "--seed", "5"]);
    walks_with_nothing_through_its_skin(preset, &model, "30", tmp.path());
}

#[test]
fn nothing_pokes_through_the_canonicals_walking_skin() {
    let tmp = tempdir();
    let model = root().join("canonical/horse.glb");
    walks_with_nothing_through_its_skin("canonical", &model, "30", tmp.path());
}

#[test]
fn nothing_pokes_through_a_morphed_ponys_walking_skin() {
    preset_walks_with_nothing_through_its_skin("pony");
}

#[test]
fn nothing_pokes_through_a_morphed_riding_horses_walking_skin() {
    preset_walks_with_nothing_through_its_skin("riding");
}

#[test]
fn nothing_pokes_through_a_morphed_draft_horses_walking_skin() {
    preset_walks_with_nothing_through_its_skin("draft");
}

/// A horse that did not stand like the canonical when it was measured (head turned, a leg
/// rested), morphed from its markers: its rest state walks.
#[test]
fn nothing_pokes_through_the_walking_skin_of_a_horse_measured_in_another_posture() {
    let tmp = tempdir();
    let model = synth_and_morph(tmp.path(), &["--pose", "random", "--seed", "11"]);
    // At half the frame rate, to keep the suite's time: every other frame of the same
    // stride (0.2 mm; at 30 fps, by hand, 2.5 mm: the hind digital extensor in a frame
    // this skips).
    walks_with_nothing_through_its_skin("posed", &model, "15", tmp.path());
}

/// The demo's tape pony: with the skin meeting every feature point exactly its chest
/// folded over the fifth rib behind the swung right fore (7.0 mm through in frame 8 of 27;
/// at 15 fps no frame falls on it).
#[test]
fn nothing_pokes_through_the_demo_tape_ponys_walking_skin() {
    let tmp = tempdir();
    let sheet = root().join("protocols/examples/pony-tape.csv");
    let o = canter(
        tmp.path(),
        &[
            "morph",
            "--tape",
            sheet.to_str().expect("utf8"),
            "--out",
            "tape",
        ],
    );
    assert!(o.status.success(), "morph tape: {}", stderr(&o));
    let model = tmp.path().join("tape/morphed.glb");
    walks_with_nothing_through_its_skin("tape pony", &model, "30", tmp.path());
}

/// A viewer's lighter file: `--layers skin` leaves the components and markers out of a
/// walk and of an export, and the files still validate; canter refuses to read them back
/// and says why.
#[test]
fn the_skin_alone_is_a_valid_walk_and_export_that_canter_does_not_read_back() {
    let tmp = tempdir();
    let model = root().join("canonical/horse.glb");
    let model = model.to_str().expect("utf8");
    let o = canter(
        tmp.path(),
        &[
            "animate", model, "--cycles", "1", "--fps", "10", "--layers", "skin", "--out",
            "walk.glb",
        ],
    );
    assert!(o.status.success(), "animate: {}", stderr(&o));
    let o = canter(
        tmp.path(),
        &[
            "export",
            model,
            "--format",
            "gltf",
            "--layers",
            "skin,bones",
            "--out",
            "h.glb",
        ],
    );
    assert!(o.status.success(), "export: {}", stderr(&o));
    for (file, kept) in [("walk.glb", vec!["skin"]), ("h.glb", vec!["skin", "bone:"])] {
        let path = tmp.path().join(file);
        assert_valid(&path);
        let doc = gltf::Gltf::from_slice(&std::fs::read(&path).expect("glb")).map(|g| g.document);
        // The walk requires KHR_mesh_quantization, which the gltf crate refuses: read
        // the mesh names from the JSON chunk instead.
        let names: Vec<String> = match doc {
            Ok(d) => d
                .meshes()
                .filter_map(|m| m.name().map(String::from))
                .collect(),
            Err(_) => glb_json(&path)["meshes"]
                .as_array()
                .expect("meshes")
                .iter()
                .filter_map(|m| m["name"].as_str().map(String::from))
                .collect(),
        };
        for prefix in ["skin", "bone:", "muscle:", "tissue:"] {
            assert_eq!(
                names.iter().any(|n| n.starts_with(prefix)),
                kept.contains(&prefix),
                "{file}: {prefix} in {names:?}"
            );
        }
        let o = canter(
            tmp.path(),
            &["export", file, "--format", "obj", "--out", "x.obj"],
        );
        assert!(!o.status.success(), "{file} read back");
        assert!(stderr(&o).contains("--layers"), "{}", stderr(&o));
    }
    let o = canter(
        tmp.path(),
        &[
            "export", model, "--format", "gltf", "--layers", "bone", "--out", "x.glb",
        ],
    );
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("unknown layer `bone`"),
        "{}",
        stderr(&o)
    );
}

/// The JSON chunk of a GLB file.
fn glb_json(path: &Path) -> Value {
    let bytes = std::fs::read(path).expect("glb");
    let len = u32::from_le_bytes([bytes[12], bytes[13], bytes[14], bytes[15]]) as usize;
    serde_json::from_slice(&bytes[20..20 + len]).expect("json chunk")
}

#[test]
fn export_gltf_writes_every_layer_and_validates() {
    let tmp = tempdir();
    let model = root().join("canonical/horse.glb");
    let o = canter(
        tmp.path(),
        &[
            "export",
            model.to_str().expect("utf8"),
            "--format",
            "gltf",
            "--out",
            "h.glb",
        ],
    );
    assert!(o.status.success(), "export: {}", stderr(&o));
    let file = tmp.path().join("h.glb");
    assert_valid(&file);
    let doc = gltf::Gltf::from_slice(&std::fs::read(&file).expect("h.glb"))
        .expect("gltf")
        .document;
    let names: Vec<String> = doc
        .meshes()
        .filter_map(|m| m.name().map(String::from))
        .collect();
    for prefix in ["skin", "bone:", "muscle:", "tissue:"] {
        assert!(
            names.iter().any(|n| n.starts_with(prefix)),
            "no {prefix} mesh"
        );
    }
    let markers = doc
        .nodes()
        .filter(|n| n.name().is_some_and(|s| s.starts_with("marker:")))
        .count();
    assert_eq!(markers, 89);
}

#[test]
fn animate_refuses_an_unknown_gait_and_a_bad_frame_rate() {
    let tmp = tempdir();
    let model = root().join("canonical/horse.glb");
    let m = model.to_str().expect("utf8");
    let o = canter(
        tmp.path(),
        &["animate", m, "--gait", "gallop", "--out", "x.glb"],
    );
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("gallop"), "{}", stderr(&o));
    let o = canter(tmp.path(), &["animate", m, "--fps", "0", "--out", "x.glb"]);
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("--fps"), "{}", stderr(&o));
    assert!(!tmp.path().join("x.glb").exists());
}
