//! Horses that do not stand like the canonical (§7): synthetic targets in a posture, their
//! skin built anew from their posed components, morphed from their markers.

use crate::util::{canter, root, stderr, stdout, tempdir};
use canter::morph::skin::{SkinOptions, SkinRbf};
use canter::synth::posture::Posture;
use canter::synth::{Preset, SkinSource, SynthOptions, synth_posed};

#[test]
fn a_turned_head_is_found_and_the_skin_stays_whole() {
    let canonical =
        canter::glb::read(&std::fs::read(root().join("canonical/horse.glb")).unwrap()).unwrap();
    let spec = canter::spec::Spec::load(&root().join("canonical/horse")).unwrap();
    let resolved = spec.resolve().unwrap();
    let source = SkinSource::new(&resolved, &spec.creature.skin);
    let posture = Posture::named("head-left", &canonical).unwrap();
    let o = SynthOptions {
        preset: Preset::Riding,
        seed: 1,
        noise: 1e-3,
        scale: 1.0,
    };
    let s = synth_posed(&canonical, source, &o, &posture).unwrap();
    let rbf = SkinRbf::new(&canonical, SkinOptions::paper(&canonical)).unwrap();
    let pts: Vec<_> = s.markers.iter().map(|p| Some(*p)).collect();
    let run = canter::report::morph_input(
        &canonical,
        &rbf,
        &canter::report::Input::Markers(pts),
        "head-left",
        0.0,
    )
    .unwrap();
    let r = &run.report;
    // Before the trunk alignment and the bending neck: 1.11 %, skull and mandible 24°
    // off, 12 torn edges and 14 new folds at the head-neck seam.
    assert!(r.rms_marker_error_pct < 0.6, "{}", r.rms_marker_error_pct);
    assert!(
        r.flagged.is_empty(),
        "a clean posed set flags {:?}",
        r.flagged
    );
    assert_eq!(r.skin_quality.new_folds, 0, "{:?}", r.skin_quality);
    assert!(r.skin_quality.torn_edges <= 6, "{:?}", r.skin_quality);
    let truth = canter::report::compare_to_truth(&run.morph.model, &s.truth, &canonical).unwrap();
    let angles = truth.joint_angle_deg.unwrap();
    assert!(angles.worst.1 < 8.0, "{angles:?}");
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
    assert!(report["truth"]["skin_distance_pct"]["mean"].is_f64());
    assert!(report["truth"]["joint_angle_deg"]["rms"].is_f64());
    let skull = report["posture"]
        .as_array()
        .unwrap()
        .iter()
        .find(|j| j["segment"] == "skull")
        .unwrap();
    assert!(skull["total_deg"].as_f64().unwrap() > 10.0, "{skull}");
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
