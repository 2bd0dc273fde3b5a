//! The tape tables of docs/morph.md: every entered measurement re-measured on the final
//! skin, for the bundled pony sheet and synthetic sheets of every preset with 3, 9 and all
//! 30 measurements (measured on the synthetic truth, which is the canonical warped, not
//! morphed). Run: `cargo run --release --example tape_sheets [-- --rows]` (`--rows` prints
//! every measurement of every sheet).

use canter::morph::skin::{SkinOptions, SkinRbf};
use canter::report::{self, Input};
use canter::synth::{Preset, SynthOptions, synth};

/// The three a vet takes for weight.
const THREE: [&str; 3] = ["withers_height", "heart_girth", "body_length"];

fn main() -> anyhow::Result<()> {
    let rows = std::env::args().any(|a| a == "--rows");
    let dir = env!("CARGO_MANIFEST_DIR");
    let canonical = canter::glb::read(&std::fs::read(format!("{dir}/canonical/horse.glb"))?)?;
    let rbf = SkinRbf::new(&canonical, SkinOptions::paper(&canonical))?;
    let info = canter::protocol::tape();
    let pony =
        canter::input::load_tape(format!("{dir}/protocols/examples/pony-tape.csv").as_ref())?;
    // The bundled pony sheet's nine, the sheet an owner fills in.
    let nine: Vec<&str> = pony
        .iter()
        .filter(|(_, v)| v.is_some())
        .map(|(id, _)| id)
        .collect();
    let mut sheets: Vec<(String, Vec<Option<f64>>)> = vec![(
        "pony-tape.csv".into(),
        pony.iter().map(|(_, v)| v).collect(),
    )];
    for (preset, seeds) in [
        (Preset::Pony, 1..=1u64),
        (Preset::Riding, 1..=1),
        (Preset::Draft, 1..=1),
        (Preset::Random, 1..=3),
    ] {
        for seed in seeds {
            let s = synth(
                &canonical,
                &SynthOptions {
                    preset,
                    seed,
                    noise: 0.001,
                    scale: 1.0,
                },
            );
            let all = canter::measure::tape(&s.truth);
            for (name, keep) in [("3", &THREE[..]), ("9", &nine[..]), ("30", &[][..])] {
                let v: Vec<Option<f64>> = all
                    .iter()
                    .zip(info)
                    .map(|(v, t)| v.filter(|_| keep.is_empty() || keep.contains(&t.id.as_str())))
                    .collect();
                sheets.push((format!("{preset:?} seed {seed}, {name}"), v));
            }
        }
    }
    println!(
        "| sheet | entered | worst linear %, without → with the fit | worst girth %, without → with | flagged | morphs | ms |"
    );
    println!("|---|---|---|---|---|---|---|");
    let only = std::env::args().skip_while(|a| a != "--only").nth(1);
    let is_girth = |id: &str| info.iter().any(|t| t.id == id && t.kind == "girth");
    // The worst linear and girth differences, percent, of `re` against `entered`.
    let worst_of = |pairs: &mut dyn Iterator<Item = (&str, f64)>| {
        let mut w = [(0.0f64, String::new()), (0.0f64, String::new())];
        for (id, d) in pairs {
            let slot = &mut w[is_girth(id) as usize];
            if d.abs() > slot.0.abs() {
                *slot = (d, id.to_string());
            }
        }
        w
    };
    for (name, values) in &sheets {
        if only.as_ref().is_some_and(|o| !name.contains(o.as_str())) {
            continue;
        }
        // Without the fit: the component morph from the estimated markers, its skin.
        let mut plain = canter::morph::from_tape(&canonical, values)?;
        canter::morph::morph_skin(&rbf, &mut plain)?;
        let re = canter::measure::tape(&plain.model);
        let before = worst_of(&mut info.iter().enumerate().filter_map(|(k, t)| {
            let (e, r) = (values[k]?, re[k]?);
            Some((t.id.as_str(), 100.0 * (r - e) / e))
        }));
        let started = std::time::Instant::now();
        let run = report::morph_input(&canonical, &rbf, &Input::Tape(values.clone()), name, 0.0)?;
        let ms = started.elapsed().as_secs_f64() * 1e3;
        let r = &run.report;
        let after = worst_of(
            &mut r
                .measurements
                .iter()
                .filter_map(|m| Some((m.id.as_str(), m.difference_pct?))),
        );
        if rows {
            for m in &r.measurements {
                let moved: Vec<String> = m
                    .moved
                    .iter()
                    .map(|p| format!("{} x{:.3}", p.parameter, p.factor))
                    .collect();
                println!(
                    "|   {} | {:.1} cm | {:+.2} % | {} | {} |",
                    m.id,
                    m.entered_m * 100.0,
                    m.difference_pct.unwrap_or(f64::NAN),
                    moved.join(", "),
                    m.reason.as_deref().unwrap_or("")
                );
            }
        }
        let flagged: Vec<&str> = r
            .measurements
            .iter()
            .filter(|m| m.flagged)
            .map(|m| m.id.as_str())
            .collect();
        let cell = |b: &(f64, String), a: &(f64, String)| {
            format!("{:+.2} ({}) → {:+.2} ({})", b.0, b.1, a.0, a.1)
        };
        println!(
            "| {name} | {} | {} | {} | {} | {} | {ms:.0} |",
            r.measurements.len(),
            cell(&before[0], &after[0]),
            cell(&before[1], &after[1]),
            if flagged.is_empty() {
                "-".to_string()
            } else {
                flagged.join(" ")
            },
            r.sheet_fit_steps.unwrap_or(0),
        );
    }
    Ok(())
}
