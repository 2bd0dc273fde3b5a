//! The component morph (§3) on synthetic targets: joint-centre accuracy from markers and
//! from tape, muscle stability from draft to pony, and the `morph`/`synth` commands.

use crate::util::*;
use canter::model::Canonical;
use canter::morph::fit::fit;
use canter::synth::{Preset, SynthOptions, synth};
use glam::DVec3;

fn canonical() -> Canonical {
    crate::util::canonical().clone()
}

/// R.m.s. joint-centre error of `got` against `truth` (after the best rigid fit, since the
/// two world frames may differ by one), as a fraction of the truth's body length; over
/// all segments and over those with a joint rule.
fn joint_errors(got: &Canonical, truth: &Canonical) -> (f64, f64) {
    let a: Vec<DVec3> = got
        .segments
        .iter()
        .map(|s| s.world_from_segment.translation)
        .collect();
    let b: Vec<DVec3> = truth
        .segments
        .iter()
        .map(|s| s.world_from_segment.translation)
        .collect();
    let f = fit(&a, &b, false).expect("fit");
    let rules = canter::morph::hierarchy::rule_markers(got);
    let (mut all, mut ruled, mut n_ruled) = (0.0, 0.0, 0);
    for (i, (p, q)) in a.iter().zip(&b).enumerate() {
        let e = f.apply(*p).distance_squared(*q);
        all += e;
        if rules[i].is_some() {
            ruled += e;
            n_ruled += 1;
        }
    }
    let bl = truth.body_length();
    (
        (all / a.len() as f64).sqrt() / bl,
        (ruled / n_ruled.max(1) as f64).sqrt() / bl,
    )
}

const PRESETS: [Preset; 4] = [Preset::Pony, Preset::Riding, Preset::Draft, Preset::Random];

#[test]
fn markers_place_every_joint_within_1_5_percent_and_ruled_ones_within_1_percent() {
    let c = canonical();
    for preset in PRESETS {
        for seed in [1, 2] {
            let s = synth(
                &c,
                &SynthOptions {
                    preset,
                    seed,
                    noise: 0.001,
                    scale: 1.0,
                },
            );
            let pts: Vec<Option<DVec3>> = s.markers.iter().map(|p| Some(*p)).collect();
            let m = canter::morph::from_markers(&c, &pts).expect("morph");
            let (all, ruled) = joint_errors(&m.model, &s.truth);
            assert!(
                all < 0.015,
                "{preset:?} seed {seed}: joints r.m.s. {:.2} % of body length",
                all * 100.0
            );
            assert!(
                ruled < 0.01,
                "{preset:?} seed {seed}: ruled joints {:.2} %",
                ruled * 100.0
            );
            assert!(m.estimated.is_empty());
        }
    }
}

#[test]
fn a_standing_pony_keeps_its_pasterns_from_folding_against_its_hooves() {
    // The pony's short digits differ from the canonical's in proportion; the two markers
    // of a pastern then pulled P2 one way and P3 the other. The worst pastern or hoof per
    // set was 6.2-8.4° off (mean 7.0°) before the pastern joint held its flexion, 4.1-5.9°
    // (mean 5.1°) after.
    let c = canonical();
    let worst: Vec<(String, f64)> = (1..=4)
        .map(|seed| {
            let o = SynthOptions {
                preset: Preset::Pony,
                seed,
                noise: 0.001,
                scale: 1.0,
            };
            let s = synth(&c, &o);
            let pts: Vec<Option<DVec3>> = s.markers.iter().map(|p| Some(*p)).collect();
            let m = canter::morph::from_markers(&c, &pts).expect("morph");
            let err = canter::morph::posture::turn_errors(&m.model, &s.truth, &c);
            c.segments
                .iter()
                .zip(err)
                .filter(|(g, _)| g.name.ends_with("_p2") || g.name.ends_with("_p3"))
                .map(|(g, e)| (g.name.clone(), e))
                .fold((String::new(), 0.0), |a, b| if b.1 > a.1 { b } else { a })
        })
        .collect();
    let mean = worst.iter().map(|w| w.1).sum::<f64>() / worst.len() as f64;
    assert!(
        mean < 5.6,
        "worst pastern or hoof per set, degrees: {worst:?}"
    );
}

#[test]
fn missing_markers_are_estimated_and_listed() {
    let c = canonical();
    let s = synth(
        &c,
        &SynthOptions {
            preset: Preset::Riding,
            seed: 5,
            noise: 0.001,
            scale: 1.0,
        },
    );
    let ids = canter::protocol::markers();
    let drop = ["r_elbow", "l_c3", "nasion", "r_hind_splint_head"];
    let pts: Vec<Option<DVec3>> = ids
        .iter()
        .zip(&s.markers)
        .map(|(k, p)| {
            if drop.contains(&k.id.as_str()) {
                None
            } else {
                Some(*p)
            }
        })
        .collect();
    let m = canter::morph::from_markers(&c, &pts).expect("morph");
    let mut est = m.estimated.clone();
    est.sort();
    let mut want: Vec<String> = drop.iter().map(|s| s.to_string()).collect();
    want.sort();
    assert_eq!(est, want);
    let (all, _) = joint_errors(&m.model, &s.truth);
    assert!(all < 0.015, "{all}");
}

#[test]
fn too_few_markers_say_which_are_needed() {
    let c = canonical();
    let mut pts = vec![None; 89];
    pts[0] = Some(DVec3::ZERO);
    let e = canter::morph::from_markers(&c, &pts)
        .expect_err("too few")
        .to_string();
    assert!(
        e.contains("l_tuber_coxae") && e.contains("l_fore_toe"),
        "{e}"
    );
}

fn tape_subset(t: &[Option<f64>], keep: &[&str]) -> Vec<Option<f64>> {
    canter::protocol::tape()
        .iter()
        .zip(t)
        .map(|(info, v)| {
            if keep.contains(&info.id.as_str()) {
                *v
            } else {
                None
            }
        })
        .collect()
}

#[test]
fn a_vets_three_numbers_morph_and_more_measurements_do_better() {
    let c = canonical();
    for preset in PRESETS {
        let s = synth(
            &c,
            &SynthOptions {
                preset,
                seed: 1,
                noise: 0.001,
                scale: 1.0,
            },
        );
        let tape = canter::measure::tape(&s.truth);
        let vet = tape_subset(&tape, &["withers_height", "heart_girth", "body_length"]);
        let few = canter::morph::from_tape(&c, &vet).expect("vet's three");
        let all = canter::morph::from_tape(&c, &tape).expect("all");
        let (e3, _) = joint_errors(&few.model, &s.truth);
        let (e30, _) = joint_errors(&all.model, &s.truth);
        assert!(e30 < e3, "{preset:?}: all measurements {e30} vs three {e3}");
        assert!(e30 < 0.015, "{preset:?}: {e30}");
        // Linear measures re-measured on the morphed components: within 3 %.
        let re = canter::measure::tape(&all.model);
        for ((info, e), r) in canter::protocol::tape().iter().zip(&tape).zip(&re) {
            if info.kind == "girth" {
                continue;
            }
            let (e, r) = (e.expect("entered"), r.expect("remeasured"));
            assert!(
                (r - e).abs() / e < 0.03,
                "{preset:?} {}: {e} vs {r}",
                info.id
            );
        }
    }
}

#[test]
fn no_muscle_slice_inverts_collapses_or_flips_from_draft_down_to_pony() {
    let c = canonical();
    let draft = synth(
        &c,
        &SynthOptions {
            preset: Preset::Draft,
            seed: 2,
            noise: 0.0,
            scale: 1.0,
        },
    )
    .truth;
    let mut cases: Vec<(String, Canonical, Canonical)> = Vec::new();
    for preset in PRESETS {
        let s = synth(
            &c,
            &SynthOptions {
                preset,
                seed: 3,
                noise: 0.001,
                scale: 1.0,
            },
        );
        cases.push((
            format!("canonical to {preset:?}"),
            c.clone(),
            s.truth.clone(),
        ));
    }
    let pony = synth(
        &c,
        &SynthOptions {
            preset: Preset::Pony,
            seed: 4,
            noise: 0.001,
            scale: 1.0,
        },
    );
    cases.push(("draft to pony".into(), draft, pony.truth));
    for (name, from, target) in cases {
        let pts: Vec<Option<DVec3>> = target.markers.iter().map(|m| Some(m.position)).collect();
        let m = canter::morph::from_markers(&from, &pts).expect("morph");
        let frames = m.model.rest_transforms();
        let rest = from.rest_transforms();
        for (mu, orig) in m.model.muscles.iter().zip(&from.muscles) {
            let s = mu.shape(&frames);
            let o = orig.shape(&rest);
            for k in 0..s.centers.len() {
                let (t, u, _) = s.frames[k];
                assert!(
                    s.radii[k].0 > 0.2 * o.radii[k].0 * m.scale
                        && s.radii[k].1 > 0.2 * o.radii[k].1 * m.scale,
                    "{name}: {} slice {k} collapsed",
                    mu.name
                );
                if k + 1 < s.centers.len() {
                    let step = s.centers[k + 1] - s.centers[k];
                    assert!(step.dot(t) > 0.0, "{name}: {} slice {k} inverted", mu.name);
                    assert!(
                        u.dot(s.frames[k + 1].1) > 0.5,
                        "{name}: {} slice {k} flipped",
                        mu.name
                    );
                }
            }
            assert!((s.volume() - mu.rest_volume).abs() < 1e-9 * mu.rest_volume.max(1e-12) + 1e-12);
        }
    }
}

#[test]
fn synth_and_morph_commands_write_a_model_and_a_report() {
    let tmp = tempdir();
    let d = tmp.path();
    let o = canter(
        d,
        &[
            "synth", "--preset", "pony", "--seed", "7", "--out", "target",
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    for f in ["markers.csv", "tape.csv", "truth.glb"] {
        assert!(d.join("target").join(f).exists(), "{f}");
    }
    let o = canter(
        d,
        &[
            "morph",
            "--markers",
            "target/markers.csv",
            "--out",
            "m",
            "--json",
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let r: serde_json::Value = serde_json::from_slice(&o.stdout).expect("json");
    assert_eq!(r["input"], "markers");
    assert_eq!(r["markers"].as_array().map(|a| a.len()), Some(89));
    assert!(r["timings_ms"]["components"].as_f64().expect("timing") > 0.0);
    let bl = r["body_length_m"].as_f64().expect("bl");
    assert!((1.0..1.4).contains(&bl), "pony body length {bl}");
    let m = canter::glb::read(&std::fs::read(d.join("m/morphed.glb")).expect("glb")).expect("load");
    assert_eq!(m.segments.len(), canonical().segments.len());
    let report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(d.join("m/report.json")).expect("report"))
            .expect("json");
    assert_eq!(report["markers"], r["markers"]);
    // The morphed model passes the glTF validator too.
    let v = crate::gltf_validator::validate(&d.join("m/morphed.glb"));
    assert_eq!(v["issues"]["numErrors"], 0, "{}", v["issues"]);

    let o = canter(d, &["morph", "--tape", "target/tape.csv", "--out", "t"]);
    assert!(o.status.success(), "{}", stderr(&o));
    // The whole table is in report.txt and `canter report`; girths re-measured on the skin.
    let o = canter(d, &["report", "t"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let line = stdout(&o)
        .lines()
        .find(|l| l.contains("heart_girth"))
        .map(str::to_string)
        .expect("heart_girth row");
    assert!(!line.contains(" - "), "girth not re-measured: {line}");
    let txt = std::fs::read_to_string(d.join("t/report.txt")).expect("report.txt");
    assert_eq!(txt, stdout(&o));
    // A sheet with no size measurement cannot be morphed, and says what it needs.
    std::fs::write(d.join("thin.csv"), "id,value,unit\nhead_width,20,cm\n").expect("write");
    let o = canter(d, &["morph", "--tape", "thin.csv", "--out", "x"]);
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("withers_height"), "{}", stderr(&o));
}

/// Regression: a 1:9 scale model used to morph with muscle-anchored markers (withers, T13)
/// several centimetres off, because parts of the muscle anchors did not scale.
#[test]
fn the_morph_is_scale_invariant() {
    let c = canonical();
    for scale in [1.0, 1.0 / 9.0] {
        let pts: Vec<Option<DVec3>> = c.markers.iter().map(|m| Some(m.position * scale)).collect();
        let m = canter::morph::from_markers(&c, &pts).expect("morph");
        let worst = m
            .model
            .markers
            .iter()
            .zip(&m.markers)
            .map(|(k, p)| (k.position.distance(*p) / scale, k.id.clone()))
            .fold((0.0, String::new()), |a, b| if b.0 > a.0 { b } else { a });
        assert!(
            worst.0 < 0.02,
            "scale {scale}: {} off by {:.1} mm at full size (anchor {:?})",
            worst.1,
            worst.0 * 1e3,
            c.marker(&worst.1).map(|k| k.anchor)
        );
        assert!(
            (m.scale - scale).abs() < 1e-6 * scale.max(1.0),
            "{}",
            m.scale
        );
    }
}

#[test]
fn a_missing_marker_whose_twin_stands_otherwise_is_placed_by_its_own_limb() {
    // The canonical with its left fore swung 30° forward, the markers where the posed
    // components carry them; the right distal radius missing. Only two markers lie near
    // it, so the only estimate at hand is its twin mirrored, on the swung leg.
    let c = canonical();
    let posture = canter::synth::posture::Posture::named("fore-forward", &c).expect("pose");
    let mut posed = c.clone();
    posed.set_frames(&posture.pose(&c).world(&c));
    let truth: Vec<DVec3> = posed.markers.iter().map(|k| k.position).collect();
    let i = canter::morph::align::index("r_distal_radius").expect("id");
    let mut pts: Vec<Option<DVec3>> = truth.iter().map(|p| Some(*p)).collect();
    pts[i] = None;
    let m = canter::morph::from_markers(&c, &pts).expect("morph");
    let off = m.markers[i].distance(m.world_from_input.apply(truth[i]));
    // The mirrored twin alone was 31.2 cm off (one more pass of the morph: 12.4 cm); the
    // right leg's own components, settled, put it where it is.
    assert!(off < 0.03, "estimated {:.1} cm off", off * 100.0);
}
