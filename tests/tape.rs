//! Tape sheets: the final skin measures what was entered (the sheet fit), on the bundled
//! pony sheet and on synthetic sheets of proportions off the presets, whose truth is the
//! canonical warped (not morphed) and measured as a person measures.

use crate::util::{canonical, rbf, root};
use canter::report::{Input, MorphReport};
use canter::synth::{Preset, SynthOptions, synth};

fn morph(values: Vec<Option<f64>>) -> MorphReport {
    canter::report::morph_input(canonical(), rbf(), &Input::Tape(values), "sheet", 0.0)
        .expect("tape morph")
        .report
}

/// The ids of the bundled pony sheet: the nine an owner fills in.
fn owners_nine() -> Vec<&'static str> {
    let sheet = canter::input::load_tape(&root().join("protocols/examples/pony-tape.csv"))
        .expect("pony sheet");
    sheet
        .iter()
        .filter(|(_, v)| v.is_some())
        .map(|(id, _)| id)
        .collect()
}

/// The measurements `keep` of `all` (every one when `keep` is empty).
fn only(all: &[Option<f64>], keep: &[&str]) -> Vec<Option<f64>> {
    all.iter()
        .zip(canter::protocol::tape())
        .map(|(v, t)| v.filter(|_| keep.is_empty() || keep.contains(&t.id.as_str())))
        .collect()
}

fn is_girth(id: &str) -> bool {
    canter::protocol::tape()
        .iter()
        .any(|t| t.id == id && t.kind == "girth")
}

/// Every entered measurement re-measured on the final skin: linear ones within `linear`
/// percent, girths within `girth`.
fn assert_met(r: &MorphReport, linear: f64, girth: f64, what: &str) {
    for m in &r.measurements {
        let d = m.difference_pct.expect("re-measured");
        let limit = if is_girth(&m.id) { girth } else { linear };
        assert!(
            d.abs() <= limit,
            "{what}: {} entered {:.1} cm, the skin measures {:+.2} %",
            m.id,
            m.entered_m * 100.0,
            d
        );
    }
}

#[test]
fn the_bundled_pony_sheet_is_met_on_the_skin() {
    let sheet = canter::input::load_tape(&root().join("protocols/examples/pony-tape.csv"))
        .expect("pony sheet");
    let r = morph(sheet.iter().map(|(_, v)| v).collect());
    assert_eq!(r.measurements.len(), 9);
    // Before the fit: heart girth -6.9 %, fore cannon circumference -10.6 %, neck +5.6 %.
    assert_met(&r, 0.5, 0.5, "pony sheet");
    assert!(r.flagged.is_empty(), "{:?}", r.flagged);
    let girth = r
        .measurements
        .iter()
        .find(|m| m.id == "heart_girth")
        .unwrap();
    assert!(
        girth
            .moved
            .iter()
            .any(|p| p.parameter == "barrel width" && p.factor > 1.05),
        "{:?}",
        girth.moved
    );
    assert!(
        r.sheet_fit_steps
            .is_some_and(|s| s <= canter::morph::sheet_fit::MAX_STEPS)
    );
    assert!(r.text().contains("fit moved"), "{}", r.text());
    // Weight: the formula on the entered girth and length (135² × 110 / 11880), and the
    // skin's volume, which the fitted girth now sets (the reference pony is about 180 kg,
    // horse-anatomy.md §2.6).
    let w = r.weight.as_ref().expect("weight");
    assert!((w.from_formula_kg - 168.75).abs() < 0.01, "{w:?}");
    assert!((150.0..210.0).contains(&w.from_volume_kg), "{w:?}");
    assert!(r.text().contains("weight: "), "{}", r.text());
}

#[test]
fn a_tape_morphs_components_stay_inside_its_skin_as_measured_and_at_rest() {
    // The bundled pony's barrel tissue stood 19.7 mm out of its morphed skin and its 6th
    // ribs 15 mm; a draft sheet's 6th ribs 19.6 mm, its rest state's 8th 21.7 mm.
    let pony = canter::input::load_tape(&root().join("protocols/examples/pony-tape.csv"))
        .expect("pony sheet");
    let draft = "id,value,unit\nwithers_height,165,cm\nbody_length,175,cm\nheart_girth,215,cm\n\
                 fore_cannon_circumference,27,cm\nchest_width,50,cm\nhead_length,65,cm\n\
                 neck_length,80,cm\ncroup_height,165,cm\nhip_width,62,cm\n";
    let draft = canter::input::parse_tape(draft, "draft.csv".as_ref()).expect("sheet");
    for (name, sheet) in [("pony", pony), ("draft", draft)] {
        let values: Vec<Option<f64>> = sheet.iter().map(|(_, v)| v).collect();
        let mut run =
            canter::report::morph_input(canonical(), rbf(), &Input::Tape(values), name, 0.0)
                .expect("tape morph");
        run.report.measure_components(&run.morph.model);
        let o = run.report.components_outside.as_ref().expect("measured");
        let limit = canter::model::containment::LIMIT_MM;
        assert!(o.max_mm <= limit, "{name} as measured: {}", o.describe());
        let settled = run.report.settled.as_ref().expect("settled");
        assert!(run.report.text().contains(&settled.describe()));
        // The tape passes over what the skin was pushed over: still met.
        assert_met(&run.report, 0.5, 0.5, name);
        let rest = canter::morph::rest::rest_state(canonical(), rbf(), &run.morph).expect("rest");
        let o = canter::model::containment::components_outside(&rest);
        assert!(o.max_mm <= limit, "{name} at rest: {}", o.describe());
    }
}

#[test]
fn sheets_of_three_nine_and_thirty_measurements_off_the_presets_are_met() {
    let nine = owners_nine();
    assert_eq!(nine.len(), 9);
    let s = synth(
        canonical(),
        &SynthOptions {
            preset: Preset::Random,
            seed: 4,
            noise: 0.0,
            scale: 1.0,
        },
    );
    let all = canter::measure::tape(&s.truth);
    let vet = ["withers_height", "heart_girth", "body_length"];
    for keep in [&vet[..], &nine[..], &[][..]] {
        let sheet = only(&all, keep);
        let n = sheet.iter().flatten().count();
        let r = morph(sheet);
        // Thirty measurements over-determine the legs and the trunk (more lengths than
        // the bones have): within 2 % there, within 0.5 % with fewer.
        let (linear, girth) = if n == 30 { (2.0, 1.5) } else { (0.5, 0.5) };
        assert_met(&r, linear, girth, &format!("{n} measurements"));
        assert!(r.flagged.is_empty(), "{n}: {:?}", r.flagged);
        if n == 30 {
            let mut d: Vec<f64> = r
                .measurements
                .iter()
                .filter(|m| !is_girth(&m.id))
                .filter_map(|m| m.difference_pct.map(f64::abs))
                .collect();
            d.sort_by(f64::total_cmp);
            assert!(d[d.len() / 2] < 0.5, "median {:?}", d);
            assert!(d.iter().filter(|&&d| d > 1.0).count() <= 2, "{d:?}");
        }
    }
}

#[test]
fn the_stations_measure_a_girth_as_the_whole_skin_does() {
    let s = synth(
        canonical(),
        &SynthOptions {
            preset: Preset::Draft,
            seed: 2,
            noise: 0.0,
            scale: 1.0,
        },
    );
    let sheet = canter::measure::tape(&s.truth);
    let info = canter::protocol::tape();
    let girths: Vec<bool> = info.iter().map(|t| t.kind == "girth").collect();
    let stations = canter::morph::sheet_fit::Stations::new(canonical(), &girths);
    let part = canter::morph::from_tape(canonical(), &sheet).unwrap();
    let mut whole = part.clone();
    let at_stations = stations.measure(rbf(), &part).unwrap();
    canter::morph::interpolate_skin(rbf(), &mut whole).unwrap();
    let on_skin = canter::measure::tape(&whole.model);
    for (k, t) in info.iter().enumerate() {
        let (a, b) = (at_stations[k].unwrap(), on_skin[k].unwrap());
        assert!((a - b).abs() <= 1e-6 * b, "{}: {a} vs {b}", t.id);
    }
}

#[test]
fn a_withers_height_typed_18_cm_high_is_flagged_beside_the_croup() {
    // A riding horse's nine measurements from its truth, the withers typed 18 cm high:
    // plausible alone (0.6-2.1 m), not beside the croup height and body length.
    let s = synth(
        canonical(),
        &SynthOptions {
            preset: Preset::Riding,
            seed: 7,
            noise: 0.0,
            scale: 1.0,
        },
    );
    let mut sheet = only(&canter::measure::tape(&s.truth), &owners_nine());
    assert!(morph(sheet.clone()).flagged.is_empty());
    sheet[0] = sheet[0].map(|v| v + 0.18);
    let r = morph(sheet);
    let w = r
        .measurements
        .iter()
        .find(|m| m.id == "withers_height")
        .unwrap();
    assert!(w.flagged, "{:?}", r.measurements);
    let why = w.reason.as_deref().unwrap_or("");
    assert!(why.contains("croup_height / withers_height"), "{why}");
}

#[test]
fn a_sheet_no_horse_has_is_refused_and_the_last_good_morph_kept() {
    let d = crate::util::tempdir();
    let dir = d.path();
    std::fs::write(
        dir.join("good.csv"),
        "id,value,unit\nwithers_height,102,cm\nheart_girth,135,cm\nchest_width,30,cm\n",
    )
    .unwrap();
    std::fs::write(
        dir.join("bad.csv"),
        "id,value,unit\nwithers_height,102,cm\nheart_girth,85,cm\nchest_width,45,cm\n",
    )
    .unwrap();
    let o = crate::util::canter(dir, &["morph", "--tape", "good.csv", "--out", "m"]);
    assert!(o.status.success(), "{}", crate::util::stderr(&o));
    let before = std::fs::read(dir.join("m/report.json")).unwrap();
    let o = crate::util::canter(dir, &["morph", "--tape", "bad.csv", "--out", "m"]);
    assert!(!o.status.success());
    let e = crate::util::stderr(&o);
    assert!(
        e.contains("bad.csv:4:2")
            && e.contains("heart_girth 85.0 cm")
            && e.contains("chest_width 45.0 cm"),
        "{e}"
    );
    assert!(e.contains("(the other row: line 3)"), "{e}");
    assert_eq!(std::fs::read(dir.join("m/report.json")).unwrap(), before);
}

#[test]
fn the_reference_riding_horses_sheet_with_its_croup_length_is_met() {
    // horse-anatomy.md §2.6 (b), a sheet from a breed's numbers, not from canter's model:
    // its croup (52 cm of 165) is shorter than the canonical's proportion. The estimate
    // placed no landmark by the croup length, so the fit shortened the body 6 % to meet
    // it and still missed it by 10 %.
    let text = "id,value,unit\nwithers_height,163,cm\ncroup_height,164,cm\nbody_length,165,cm\n\
                heart_girth,192,cm\nfore_cannon_circumference,20.5,cm\nchest_width,42,cm\n\
                hip_width,54,cm\nhead_length,60,cm\nneck_length,85,cm\ncroup_length,52,cm\n\
                head_width,20.4,cm\n";
    let sheet = canter::input::parse_tape(text, "riding.csv".as_ref()).expect("sheet");
    let r = morph(sheet.iter().map(|(_, v)| v).collect());
    assert_eq!(r.measurements.len(), 11);
    assert_met(&r, 0.5, 0.5, "reference riding horse");
    assert!(r.flagged.is_empty(), "{:?}", r.flagged);
    assert_eq!(r.skin_quality.torn_edges, 0);
}
