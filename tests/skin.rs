//! The skin morph (§4) and the fit report (§5.1) on synthetic targets: accuracy against
//! the truth's skin, smoothness across zone boundaries, flagging of misplaced and swapped
//! markers and of a mistyped measurement, and the `morph`/`report` commands.

use crate::util::*;
use canter::model::Canonical;
use canter::morph::skin::{SkinOptions, SkinRbf, seam_stats};
use canter::morph::{self, ComponentMorph};
use canter::report::{self, Flagging, MarkerFit};
use canter::synth::{Preset, Rng, SynthOptions, synth};
use glam::DVec3;

fn target(preset: Preset, seed: u64) -> canter::synth::Synth {
    synth(
        canonical(),
        &SynthOptions {
            preset,
            seed,
            noise: 0.001,
            scale: 1.0,
        },
    )
}

fn morphed(points: &[DVec3]) -> ComponentMorph {
    let pts: Vec<Option<DVec3>> = points.iter().map(|p| Some(*p)).collect();
    let mut m = morph::from_markers(canonical(), &pts).expect("morph");
    morph::morph_skin(rbf(), &mut m).expect("skin");
    m
}

fn fit_report(points: &[DVec3]) -> Vec<MarkerFit> {
    let m = morphed(points);
    report::marker_fits(canonical(), rbf(), &m, Flagging::default())
}

fn flagged(rows: &[MarkerFit]) -> Vec<String> {
    rows.iter()
        .filter(|r| r.flagged)
        .map(|r| r.id.clone())
        .collect()
}

/// Skin r.m.s. against the truth's skin after the best rigid fit, % of body length.
fn skin_error(got: &Canonical, truth: &Canonical) -> f64 {
    canter::report::compare_to_truth(got, truth, canonical())
        .and_then(|c| c.skin_rms_pct)
        .expect("comparison")
}

#[test]
fn morphed_skin_keeps_topology_and_fits_markers_and_truth() {
    // Markers under 1 % and skin under 0.75 % of body length r.m.s. (docs/skin-morph.md).
    for (preset, skin_bound) in [
        (Preset::Pony, 0.75),
        (Preset::Riding, 0.75),
        (Preset::Random, 0.75),
        (Preset::Draft, 0.75),
    ] {
        for seed in [1, 2] {
            let s = target(preset, seed);
            let m = morphed(&s.markers);
            let c = canonical();
            assert_eq!(m.model.skin.mesh.triangles, c.skin.mesh.triangles);
            assert_eq!(
                m.model.skin.mesh.positions.len(),
                c.skin.mesh.positions.len()
            );
            assert!(m.model.skin.mesh.positions.iter().all(|p| p.is_finite()));
            let bl = s.truth.body_length();
            let rms = m.marker_rms();
            let marker_pct = 100.0 * rms / bl;
            let skin_pct = skin_error(&m.model, &s.truth);
            assert!(
                marker_pct < 1.0,
                "{preset:?}/{seed}: markers {marker_pct:.2} %"
            );
            assert!(
                skin_pct < skin_bound,
                "{preset:?}/{seed}: skin {skin_pct:.2} % (bound {skin_bound})"
            );
        }
    }
}

#[test]
fn the_skin_is_as_smooth_across_zone_boundaries_as_inside_zones() {
    let s = target(Preset::Pony, 3);
    let m = morphed(&s.markers);
    let st = seam_stats(&canonical().skin, &m.model.skin.mesh.positions);
    assert!(
        st.boundary_edges > 1000 && st.interior_edges > 100_000,
        "{st:?}"
    );
    // A seam would show as a change of dihedral angle across boundary edges far above
    // the change inside zones.
    assert!(
        st.boundary_median_deg < 2.0 * st.interior_median_deg + 0.2,
        "{st:?}"
    );
    assert!(st.boundary_p99_deg < 2.0 * st.interior_p99_deg, "{st:?}");
}

#[test]
fn markers_in_the_feature_set_pin_the_skin_to_them() {
    let s = target(Preset::Riding, 4);
    let c = canonical();
    let with = SkinRbf::new(
        c,
        SkinOptions {
            include_markers: true,
            ..SkinOptions::paper(c)
        },
    )
    .expect("rbf");
    let pts: Vec<Option<DVec3>> = s.markers.iter().map(|p| Some(*p)).collect();
    let mut a = morph::from_markers(c, &pts).expect("morph");
    let mut b = a.clone();
    morph::morph_skin(rbf(), &mut a).expect("skin");
    morph::morph_skin(&with, &mut b).expect("skin");
    for (k, p) in b.model.markers.iter().zip(&b.markers) {
        assert!(k.position.distance(*p) < 1e-6, "{}", k.id);
    }
    // The paper's comparison (§5.1): the two skins differ by well under 1 % r.m.s.
    let (pa, pb) = (&a.model.skin.mesh.positions, &b.model.skin.mesh.positions);
    let rms = (pa
        .iter()
        .zip(pb)
        .map(|(x, y)| x.distance_squared(*y))
        .sum::<f64>()
        / pa.len() as f64)
        .sqrt();
    assert!(100.0 * rms / s.truth.body_length() < 1.0, "{rms}");
}

#[test]
fn every_kernel_and_no_affine_part_give_a_finite_skin() {
    let s = target(Preset::Pony, 5);
    let c = canonical();
    let pts: Vec<Option<DVec3>> = s.markers.iter().map(|p| Some(*p)).collect();
    let base = morph::from_markers(c, &pts).expect("morph");
    let bl = c.body_length();
    // The Gaussian needs a shape near the spacing of the feature points (3 cm): wider, its
    // systems are too badly conditioned (docs/skin-morph.md).
    for (name, shape) in [
        ("soliton", bl / 6.0),
        ("multiquadric", bl / 6.0),
        ("inverse-multiquadric", bl / 6.0),
        ("gaussian", bl / 25.0),
    ] {
        for affine in [true, false] {
            let o = SkinOptions {
                kernel: canter::rbf::Kernel::named(name, shape).expect("kernel"),
                affine,
                include_markers: false,
                smoothing: 0.0,
            };
            let r = SkinRbf::new(c, o).expect("rbf");
            let mut m = base.clone();
            morph::morph_skin(&r, &mut m).expect("skin");
            assert!(
                m.model.skin.mesh.positions.iter().all(|p| p.is_finite()),
                "{name} {affine}"
            );
            let err = skin_error(&m.model, &s.truth);
            // Without L, a Gaussian dies out between the feature points and the skin sags
            // toward no displacement: why the affine part is the default.
            let bound = if !affine && name == "gaussian" {
                10.0
            } else {
                2.0
            };
            assert!(err < bound, "{name} affine {affine}: skin {err:.2} %");
        }
    }
}

#[test]
fn clean_moved_and_swapped_markers_are_flagged_as_they_should_be() {
    let ids = canter::protocol::markers();
    let (mut clean_with_flags, mut sets) = (0, 0);
    for preset in [Preset::Pony, Preset::Riding, Preset::Draft, Preset::Random] {
        for seed in 1..=3u64 {
            let s = target(preset, seed);
            let rows = fit_report(&s.markers);
            sets += 1;
            if !flagged(&rows).is_empty() {
                clean_with_flags += 1;
            }
            // One marker moved 8 cm: it is flagged, and at most one other is.
            let mut rng = Rng::new(seed * 77 + preset as u64);
            let i = (rng.next_u64() % 89) as usize;
            let dir = DVec3::new(rng.normal(), rng.normal(), rng.normal()).normalize();
            let mut p = s.markers.clone();
            p[i] += dir * 0.08;
            let rows = fit_report(&p);
            let f = flagged(&rows);
            assert!(
                rows[i].flagged,
                "{preset:?}/{seed}: moved {} not flagged: {f:?}",
                ids[i].id
            );
            assert!(rows[i].reason.is_some());
            assert!(
                f.len() <= 2,
                "{preset:?}/{seed}: moved {}: {f:?}",
                ids[i].id
            );
            // A left/right swap: both flagged.
            let lefts: Vec<usize> = (0..89).filter(|&k| ids[k].id.starts_with("l_")).collect();
            let a = lefts[(rng.next_u64() % lefts.len() as u64) as usize];
            let twin = morph::align::twin(&ids[a].id).expect("twin");
            let b = morph::align::index(&twin).expect("index");
            let mut p = s.markers.clone();
            p.swap(a, b);
            let rows = fit_report(&p);
            assert!(
                rows[a].flagged && rows[b].flagged,
                "{preset:?}/{seed}: swap {}: {:?}",
                ids[a].id,
                flagged(&rows)
            );
        }
    }
    // Clean sets: at most one false flag in ten.
    assert!(
        clean_with_flags * 10 <= sets,
        "{clean_with_flags} of {sets} clean sets flagged"
    );
}

#[test]
fn a_unit_slip_and_a_wrong_landmark_are_explained() {
    let s = target(Preset::Riding, 6);
    let ids = canter::protocol::markers();
    // A swapped pair of different landmarks on one leg: each sits where the other should.
    let a = morph::align::index("l_fore_fetlock").expect("id");
    let mut p = s.markers.clone();
    p[a] = p[morph::align::index("l_fore_pastern").expect("id")] + DVec3::splat(0.002);
    let rows = fit_report(&p);
    assert!(rows[a].flagged, "{:?}", flagged(&rows));
    let why = rows[a].reason.clone().unwrap_or_default();
    assert!(why.contains("l_fore_pastern"), "{}: {why}", ids[a].id);
}

#[test]
fn a_mistyped_tape_measurement_is_caught() {
    let s = target(Preset::Riding, 2);
    let c = canonical();
    let mut tape = canter::measure::tape(&s.truth);
    let k = canter::protocol::tape()
        .iter()
        .position(|t| t.id == "head_length")
        .expect("head_length");
    let clean = report::tape_fits(c, rbf(), &tape, &tape, Flagging::default());
    assert!(clean.iter().all(|r| !r.flagged), "{clean:?}");
    // 24 cm typed for a head of about 60: a digit slip.
    tape[k] = tape[k].map(|v| v * 24.0 / 42.0);
    let rows = report::tape_fits(c, rbf(), &tape, &tape, Flagging::default());
    let f: Vec<&str> = rows
        .iter()
        .filter(|r| r.flagged)
        .map(|r| r.id.as_str())
        .collect();
    assert_eq!(f, ["head_length"]);
}

#[test]
fn morph_writes_the_skin_and_report_prints_the_table() {
    let tmp = tempdir();
    let d = tmp.path();
    let o = canter(
        d,
        &[
            "synth", "--preset", "riding", "--seed", "3", "--out", "target",
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    // Move one marker 8 cm in the sheet: the morph says so.
    let csv = std::fs::read_to_string(d.join("target/markers.csv")).expect("csv");
    let moved: String = csv
        .lines()
        .map(|l| match l.strip_prefix("l_tuber_ischii,") {
            Some(rest) => {
                let f: Vec<&str> = rest.split(',').collect();
                let x: f64 = f[0].parse().expect("x");
                format!("l_tuber_ischii,{},{}\n", x + 80.0, f[1..].join(","))
            }
            None => format!("{l}\n"),
        })
        .collect();
    std::fs::write(d.join("moved.csv"), moved).expect("write");
    let o = canter(
        d,
        &[
            "morph",
            "--markers",
            "moved.csv",
            "--truth",
            "target/truth.glb",
            "--out",
            "m",
            "--json",
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let r: serde_json::Value = serde_json::from_slice(&o.stdout).expect("json");
    for k in [
        "body_length_m",
        "rms_marker_error_m",
        "rms_marker_error_pct",
        "max_marker_error_m",
    ] {
        assert!(r[k].as_f64().is_some_and(f64::is_finite), "{k}: {}", r[k]);
    }
    for k in ["components", "skin", "report", "total"] {
        assert!(r["timings_ms"][k].as_f64().is_some_and(|t| t > 0.0), "{k}");
    }
    let flagged = r["flagged"].as_array().expect("flagged");
    assert!(flagged.iter().any(|f| f == "l_tuber_ischii"), "{flagged:?}");
    let row = &r["markers"].as_array().expect("markers")
        [canter::morph::align::index("l_tuber_ischii").expect("id")];
    assert!(row["loo_residual_m"].as_f64().expect("loo") > 0.05, "{row}");
    assert!(r["truth"]["skin_rms_pct"].as_f64().is_some());
    let m = canter::glb::read(&std::fs::read(d.join("m/morphed.glb")).expect("glb")).expect("load");
    assert_eq!(m.skin.mesh.triangles, canonical().skin.mesh.triangles);
    let v = crate::gltf_validator::validate(&d.join("m/morphed.glb"));
    assert_eq!(v["issues"]["numErrors"], 0, "{}", v["issues"]);
    // `canter report`: flagged rows first, then by leave-one-out residual.
    let o = canter(d, &["report", "m"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = stdout(&o);
    let first = out
        .lines()
        .find(|l| l.starts_with('!') || l.starts_with("  ") && !l.contains("marker"))
        .expect("a row");
    assert!(first.starts_with("! l_tuber_ischii"), "{out}");
    // Bad options are errors that say what is accepted.
    let o = canter(
        d,
        &[
            "morph",
            "--markers",
            "moved.csv",
            "--out",
            "x",
            "--kernel",
            "cubic",
        ],
    );
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("soliton"), "{}", stderr(&o));
    let o = canter(d, &["report", "nowhere"]);
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("report.json"), "{}", stderr(&o));
}

/// Regression: on a 1:9 scale model digitized with 1 mm noise (the paper's set-up), the
/// tibia's rule had only the stifle, patella and tibial condyle, a centimetre apart at
/// that scale: the noise swung the tibia and the report flagged four clean markers.
#[test]
fn a_scale_model_digitized_with_a_millimetre_of_noise_flags_nothing() {
    for seed in [1, 2] {
        let s = synth(
            canonical(),
            &SynthOptions {
                preset: Preset::Draft,
                seed,
                noise: 0.001,
                scale: 1.0 / 9.0,
            },
        );
        let m = morphed(&s.markers);
        let rows = report::marker_fits(canonical(), rbf(), &m, Flagging::default());
        assert!(
            flagged(&rows).is_empty(),
            "seed {seed}: {:?}",
            flagged(&rows)
        );
        let worst = rows.iter().map(|r| r.residual_m).fold(0.0, f64::max);
        // 1 mm per axis is 0.9 % of this model's body length already.
        assert!(
            worst < 0.04 * s.truth.body_length(),
            "seed {seed}: worst residual {worst} m"
        );
    }
}
