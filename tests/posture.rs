//! Horses that do not stand like the canonical (§7): synthetic targets in a posture, their
//! skin built anew from their posed components, morphed from their markers.

use crate::util::{canonical, canter, rbf, root, stderr, stdout, tempdir};
use canter::report::MorphRun;
use canter::synth::posture::Posture;
use canter::synth::{Preset, SkinSource, Synth, SynthOptions, synth_posed};
use glam::DVec3;

/// A riding horse (`seed`, 1 mm noise) in the named `posture`, its skin built on a grid
/// `coarse` times the spec's.
fn posed(posture: &str, seed: u64, coarse: f64) -> Synth {
    posed_as(Preset::Riding, posture, seed, coarse)
}

/// [`posed`] for any preset.
fn posed_as(preset: Preset, posture: &str, seed: u64, coarse: f64) -> Synth {
    let spec = canter::spec::Spec::load(&root().join("canonical/horse")).unwrap();
    let resolved = spec.resolve().unwrap();
    let mut source = SkinSource::new(&resolved, &spec.creature.skin);
    source.cell *= coarse;
    let o = SynthOptions {
        preset,
        seed,
        noise: 1e-3,
        scale: 1.0,
    };
    let posture = Posture::named(posture, canonical()).unwrap();
    synth_posed(canonical(), source, &o, &posture).unwrap()
}

/// The morph and report of markers `pts` (`None`: not taken).
fn morph(pts: Vec<Option<DVec3>>, name: &str) -> MorphRun {
    let input = canter::report::Input::Markers(pts);
    canter::report::morph_input(canonical(), rbf(), &input, name, 0.0).unwrap()
}

/// The markers of `s` whose ids `keep` takes; the others not taken.
fn taking(s: &Synth, keep: impl Fn(&str) -> bool) -> Vec<Option<DVec3>> {
    s.markers
        .iter()
        .zip(canter::protocol::markers())
        .map(|(p, k)| keep(&k.id).then_some(*p))
        .collect()
}

/// Whether a marker is on the head, the poll included.
fn on_head(id: &str) -> bool {
    canter::protocol::on_head(id) || id == "poll"
}

/// [`on_head`], or on the neck (atlas wings, C3, C6).
fn on_head_or_neck(id: &str) -> bool {
    let bare = id.trim_start_matches("l_").trim_start_matches("r_");
    on_head(id) || ["atlas_wing", "c3", "c6"].contains(&bare)
}

#[test]
fn a_turned_head_is_found_and_the_skin_stays_whole() {
    let canonical = canonical();
    let s = posed("head-left", 1, 1.0);
    let run = morph(s.markers.iter().map(|p| Some(*p)).collect(), "head-left");
    let r = &run.report;
    // Before the trunk alignment and the bending neck: 1.11 %, skull and mandible 24°
    // off, 12 torn edges and 14 new folds at the head-neck seam.
    assert!(r.rms_marker_error_pct < 0.6, "{}", r.rms_marker_error_pct);
    // The all-marker alignment flagged the head's markers here (nasion, supraorbitals,
    // canthi); the trunk alignment and the bending neck flag none of them.
    assert!(
        !r.flagged.iter().any(|f| on_head_or_neck(f)),
        "a clean posed set flags {:?}",
        r.flagged
    );
    assert_eq!(r.skin_quality.new_folds, 0, "{:?}", r.skin_quality);
    assert!(r.skin_quality.torn_edges <= 6, "{:?}", r.skin_quality);
    let truth = canter::report::compare_to_truth(&run.morph.model, &s.truth, canonical).unwrap();
    let angles = truth.joint_angle_deg.unwrap();
    assert!(angles.rms < 3.0, "{angles:?}");
    // The head's joints with markers of their own within 6° of the truth (24° before);
    // how the turn shares out over the neck's links the markers say less precisely.
    let errors = canter::morph::posture::turn_errors(&run.morph.model, &s.truth, canonical);
    for name in ["t1", "skull", "mandible"] {
        let e = errors[canonical.segment(name).unwrap()];
        assert!(e < 6.0, "{name}: {e:.1}° from the truth");
    }
    let skull = r.posture.iter().find(|j| j.segment == "skull").unwrap();
    assert!(skull.total_deg < 12.0, "{skull:?}");
    // The whole head turn is found along the neck and the skull.
    let yaw: f64 = r
        .posture
        .iter()
        .filter(|j| j.segment.starts_with('c') || j.segment == "skull")
        .map(|j| j.yaw_deg)
        .sum();
    assert!((yaw - 35.0).abs() < 8.0, "the head is turned {yaw}° in all");
    let d = truth.skin_distance_pct.unwrap();
    assert!(d.mean < 0.75, "{d:?}");
}

#[test]
fn a_flexed_knee_and_a_walk_frame_keep_the_skin_whole() {
    // Before the skin was mended where it squashes: 28 torn edges and 14 new folds at the
    // inside of the 90° knee, 93 and 63 under the chest and at the elbows mid-stride.
    // Since the truth keeps its fore soles (17.6 mm lower on this horse than the level
    // ground cut them) one edge inside the knee is torn (6.1x), where it was whole; the
    // issue's target is none. Since the limb fit measures the limbs' lengths the walk
    // frame has 11 new folds (at most 10 before; the posture example's walk:0.35, a pony
    // on the full grid, has 5 where it had 6). Since the folds the rigid relaxation leaves
    // are smoothed out, the knee is whole (its worst edge 2.4x) and the walk frame has 6.
    for (posture, max_torn, max_folds, max_ratio) in
        [("knee-flexed", 0, 0, 3.0), ("walk:0.35", 0, 6, 3.5)]
    {
        let s = posed(posture, 3, 2.0);
        let run = morph(s.markers.iter().map(|p| Some(*p)).collect(), posture);
        let q = run.report.skin_quality;
        assert!(q.torn_edges <= max_torn, "{posture}: {q:?}");
        assert!(q.new_folds <= max_folds, "{posture}: {q:?}");
        assert!(q.max_edge_ratio < max_ratio, "{posture}: {q:?}");
        // Mending moves the skin along itself, not off the horse.
        let truth = canter::report::compare_to_truth(&run.morph.model, &s.truth, canonical());
        let d = truth.unwrap().skin_distance_pct.unwrap();
        assert!(d.mean < 0.75, "{posture}: {d:?}");
    }
}

#[test]
fn the_truth_keeps_every_hoof_inside_its_skin() {
    // Mid-stride the left hind's hoof is tipped 25° on its pastern, and the warp of this
    // riding horse set its fore hooves 17.6 mm lower than the canonical's. The level
    // ground y = 0 cut the tipped toe and both fore soles off the truth's skin: each of
    // those hoof bones stood 17.6 mm out of it. Each sole now moves with its hoof.
    let s = posed("walk:0.6", 3, 2.0);
    let t = &s.truth;
    let side = canter::geometry::side::SurfaceSide::new(&t.skin.mesh);
    for b in t.bones.iter().filter(|b| b.name.ends_with("_p3")) {
        let w = t.segments[b.segment].world_from_segment;
        let mesh = canter::geometry::TriMesh::new(
            b.mesh
                .positions
                .iter()
                .map(|p| w.transform_point3(*p))
                .collect(),
            b.mesh.triangles.clone(),
        );
        let out = canter::model::containment::outside_of(&side, &[(b.name.as_str(), &mesh)]);
        // 3.0 mm at most here, on a grid twice the spec's.
        assert!(out.max_mm < 5.0, "{}: {out:?}", b.name);
    }
}

#[test]
fn synth_records_the_posture_and_the_morph_reports_it() {
    let dir = tempdir();
    let o = canter(
        dir.path(),
        &["synth", "--preset", "pony", "--pose", "barn", "--out", "t"],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let pose: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("t/pose.json")).unwrap()).unwrap();
    let joints = pose["joints"].as_array().unwrap();
    let skull = joints.iter().find(|j| j["segment"] == "skull").unwrap();
    assert!(skull["yaw_deg"].as_f64().unwrap() > 30.0, "{skull}");
    assert_eq!(pose["posture"]["name"], "barn");

    let o = canter(
        dir.path(),
        &[
            "morph",
            "--markers",
            "t/markers.csv",
            "--truth",
            "t/truth.glb",
            "--out",
            "m",
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let text = stdout(&o);
    assert!(text.contains("skin quality:"), "{text}");
    assert!(text.contains("posture:"), "{text}");
    let report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("m/report.json")).unwrap()).unwrap();
    assert!(report["skin_quality"]["torn_edges"].is_u64());
    assert!(report["skin_quality"]["new_folds"].is_u64());
    // The morphed components against the morphed skin, in the report and its summary.
    assert!(text.contains("components outside the skin:"), "{text}");
    let out = &report["components_outside"];
    assert!(out["max_mm"].as_f64().is_some_and(|v| v >= 0.0), "{out}");
    assert!(out["vertices_beyond_limit"].is_u64(), "{out}");
    assert!(report["truth"]["skin_distance_pct"]["mean"].is_f64());
    assert!(report["truth"]["joint_angle_deg"]["rms"].is_f64());
    let skull = report["posture"]
        .as_array()
        .unwrap()
        .iter()
        .find(|j| j["segment"] == "skull")
        .unwrap();
    assert!(skull["total_deg"].as_f64().unwrap() > 10.0, "{skull}");

    // The rest state stands like the same pony morphed as it stood, unposed.
    let o = canter(dir.path(), &["synth", "--preset", "pony", "--out", "u"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = canter(
        dir.path(),
        &["morph", "--markers", "u/markers.csv", "--out", "mu"],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let load = |f: &str| canter::glb::read(&std::fs::read(dir.path().join(f)).unwrap()).unwrap();
    let (rest, unposed, unposed_rest) = (
        load("m/rest.glb"),
        load("mu/morphed.glb"),
        load("mu/rest.glb"),
    );
    let joints = |m: &canter::model::Canonical| -> Vec<glam::DVec3> {
        m.segments
            .iter()
            .map(|s| s.world_from_segment.translation)
            .collect()
    };
    let rms = |a: &canter::model::Canonical, b: &canter::model::Canonical| {
        let (p, q) = (joints(a), joints(b));
        let ss: f64 = p.iter().zip(&q).map(|(x, y)| x.distance_squared(*y)).sum();
        100.0 * (ss / p.len() as f64).sqrt() / b.body_length()
    };
    let (to_unposed, to_rest) = (rms(&rest, &unposed), rms(&rest, &unposed_rest));
    // The unposed pony stands with its left fore ahead of square: its own rest state is
    // the like-for-like comparison.
    assert!(
        to_rest < 1.0 && to_unposed < 2.5,
        "rest state {to_rest:.2} % from the unposed morph's rest state, {to_unposed:.2} % from the unposed morph"
    );
    // Standing square: every hoof at the height the same pony's truth stands it (each leg
    // plumb, a hoof's height is its leg's length), within 1 % of its body length, and as
    // far forward as in the unposed morph's rest state, the posture gone. (The unposed
    // morph's own rest state is no reference for height: its hind hooves stand 2 cm above
    // the truth's, and a rest state as far off passed against it.)
    let truth = load("u/truth.glb");
    let hoof = |m: &canter::model::Canonical, n: &str| {
        m.segments[m.segment(n).unwrap()]
            .world_from_segment
            .translation
    };
    let limit = 0.01 * truth.body_length();
    for n in ["l_fore_p3", "r_fore_p3", "l_hind_p3", "r_hind_p3"] {
        let (a, b, t) = (hoof(&rest, n), hoof(&unposed_rest, n), hoof(&truth, n));
        assert!(
            (a.y - t.y).abs() < limit && (a.z - b.z).abs() < 0.02,
            "{n}: {a} posed, {b} unposed, {t} the truth"
        );
    }

    // `canter animate` walks the rest state: the head turned at the barn does not walk
    // along, and the walk's model is rest.glb (its skin pushed out over the components).
    let o = canter(
        dir.path(),
        &[
            "animate",
            "m/morphed.glb",
            "--cycles",
            "1",
            "--out",
            "walk.glb",
            "--json",
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let s: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    let turned = s["rest"]["joints"].as_array().unwrap();
    let skull = turned.iter().find(|j| j["segment"] == "skull");
    assert!(
        skull.is_some_and(|j| j["degrees"].as_f64().unwrap() > 10.0),
        "{}",
        s["rest"]
    );
    let walk = load("walk.glb");
    let far = |a: &[DVec3], b: &[DVec3]| {
        a.iter()
            .zip(b)
            .map(|(p, q)| p.distance(*q))
            .fold(0.0, f64::max)
    };
    assert!(far(&joints(&walk), &joints(&rest)) < 1e-3);
    // The walk starts from rest.glb's skin pushed out over the components.
    let mut covered = rest.clone();
    canter::model::containment::cover_skin(&mut covered);
    canter::model::containment::cover_dips(&mut covered);
    let worst = far(&walk.skin.mesh.positions, &covered.skin.mesh.positions);
    assert!(
        worst < 1e-3,
        "the walk's skin is {worst} m from rest.glb's, covered"
    );
}

#[test]
fn a_bad_posture_gets_a_clear_error() {
    let dir = tempdir();
    for (pose, says) in [
        ("cartwheel", "unknown posture `cartwheel`"),
        ("skull:yaw=95", "beyond the 60° this joint turns"),
        ("wing:flex=5", "no segment named `wing`"),
        ("skull:twist=5", "the axis must be flex, yaw or roll"),
        ("walk:2", "from 0 to 1"),
    ] {
        let o = canter(dir.path(), &["synth", "--pose", pose, "--out", "t"]);
        assert_eq!(o.status.code(), Some(1), "{pose}");
        assert!(stderr(&o).contains(says), "{pose}: {}", stderr(&o));
    }
    assert!(
        !dir.path().join("t").exists(),
        "nothing is written on a bad posture"
    );
}

#[test]
fn a_turned_head_with_no_head_markers_flags_nothing_it_did_not_measure() {
    let s = posed("head-left", 7, 2.0);
    // The operator could not reach the head: none of its 17 markers is taken.
    let run = morph(taking(&s, |id| !on_head(id)), "no head");
    let r = &run.report;
    assert_eq!(r.estimated.len(), 17, "{:?}", r.estimated);
    for row in r.markers.iter().filter(|m| m.estimated) {
        assert!(
            !row.flagged,
            "{} was estimated, not measured, yet flagged",
            row.id
        );
        assert!(row.loo_residual_m.is_none(), "{}", row.id);
    }
    assert!(r.flagged.len() <= 2, "flagged {:?}", r.flagged);
    // The head was turned 35°, and nothing measured it: the report says its posture is a
    // guess, and only the head's.
    let guessed: Vec<&str> = r
        .posture
        .iter()
        .filter(|j| j.estimated)
        .map(|j| j.segment.as_str())
        .collect();
    assert_eq!(guessed, ["skull", "mandible"]);
    let text = r.text();
    assert!(
        text.contains("posture NOT MEASURED for skull, mandible"),
        "{text}"
    );
    // With every marker taken, no segment is guessed.
    let all = morph(s.markers.iter().map(|p| Some(*p)).collect(), "all");
    assert!(all.report.posture.iter().all(|j| !j.estimated));
    assert!(!all.report.text().contains("NOT MEASURED"));
}

#[test]
fn one_side_digitized_flags_nothing() {
    // The operator could reach only the left side of a horse with its head turned: every
    // right-side marker is estimated from its twin, and nothing clean is flagged. The
    // truth's skin is built on the spec's own grid: on one twice as coarse its brisket is
    // blunter, and its manubrium 5 cm from where any morph puts it (flagged on six seeds
    // of six, none on the spec's grid).
    let s = posed("head-left", 3, 1.0);
    let run = morph(taking(&s, |id| !id.starts_with("r_")), "left side only");
    assert_eq!(run.report.estimated.len(), 39);
    assert!(
        run.report.flagged.is_empty(),
        "flagged {:?}",
        run.report.flagged
    );
}

#[test]
fn a_draft_standing_square_keeps_its_knees_straight() {
    // The carpus carries one marker, the accessory carpal, 3.5 cm behind its axis: a few
    // millimetres of conformation misfit there zig-zagged the left carpus 8.1° one way and
    // the cannon 10.7° the other on this draft, whose truth stands within 0.5° of square;
    // with the cannon's flexion tied to the carpus's, 2.9° and 4.8°.
    let s = posed_as(Preset::Draft, "standing", 3, 1.0);
    let run = morph(
        s.markers.iter().map(|p| Some(*p)).collect(),
        "standing draft",
    );
    let errors = canter::morph::posture::turn_errors(&run.morph.model, &s.truth, canonical());
    let off: Vec<(&str, f64)> = ["l_carpus", "l_fore_cannon", "r_carpus", "r_fore_cannon"]
        .into_iter()
        .map(|n| (n, errors[canonical().segment(n).unwrap()]))
        .collect();
    assert!(
        off.iter().all(|(_, e)| *e < 6.0),
        "degrees from the truth: {off:?}"
    );
}

#[test]
fn a_hock_flexed_70_degrees_is_measured_across_the_joint() {
    // The hock's joint rule takes the malleolus, the point of hock and the splint head,
    // on both sides of the joint: flexed 70° their similarity fit averaged two turns and
    // misplaced the hock, so the tarsus was found 28-34° short. The rules now also run on
    // the markers unposed by the posture found, where they see the leg they were written
    // for (riding 4.5°, random 8.3°; components' markers 0.49-0.50 %, 0.71 % before).
    let c = canonical();
    for (preset, seed) in [(Preset::Riding, 3), (Preset::Random, 12)] {
        let s = posed_as(preset, "hock-flexed", seed, 2.0);
        let pts: Vec<Option<DVec3>> = s.markers.iter().map(|p| Some(*p)).collect();
        let m = canter::morph::from_markers(c, &pts).expect("morph");
        let err = canter::morph::posture::turn_errors(&m.model, &s.truth, c);
        let tarsus = c.segment("r_tarsus").unwrap();
        let bl = m.model.body_length();
        let rms = 100.0 * m.marker_rms() / bl;
        assert!(
            err[tarsus] < 12.0,
            "{preset:?}: r_tarsus {:.1}° off",
            err[tarsus]
        );
        assert!(
            rms < 0.6,
            "{preset:?}: components' markers r.m.s. {rms:.2} %"
        );
    }
}
