//! The tape flag benchmark of docs/morph.md: synthetic sheets of random proportions (the
//! truth measured as a person measures), clean and with one entry typed 10-20 % off inside
//! its plausible range; how many clean sheets flag anything, how many wrong entries are
//! flagged as the culprit. `--spread` prints each measurement's leave-one-out prediction
//! error on the clean sheets instead. Run:
//! `cargo run --release --example tape_flags [-- --sheets 20] [-- --spread]`.

use canter::morph::skin::{SkinOptions, SkinRbf};
use canter::report;
use canter::synth::{Preset, Rng, SynthOptions, synth};

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let spread = args.iter().any(|a| a == "--spread");
    let sheets: u64 = args
        .iter()
        .skip_while(|a| *a != "--sheets")
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(20);
    let dir = env!("CARGO_MANIFEST_DIR");
    let canonical = canter::glb::read(&std::fs::read(format!("{dir}/canonical/horse.glb"))?)?;
    let rbf = SkinRbf::new(&canonical, SkinOptions::paper(&canonical))?;
    let info = canter::protocol::tape();
    // The bundled pony sheet's nine, the sheet an owner fills in.
    let pony =
        canter::input::load_tape(format!("{dir}/protocols/examples/pony-tape.csv").as_ref())?;
    let nine: Vec<&str> = pony
        .iter()
        .filter(|(_, v)| v.is_some())
        .map(|(id, _)| id)
        .collect();
    let fits = |sheet: &[Option<f64>]| -> anyhow::Result<Vec<report::MeasurementFit>> {
        let run = report::morph_input(
            &canonical,
            &rbf,
            &report::Input::Tape(sheet.to_vec()),
            "sheet",
            0.0,
        )?;
        Ok(run.report.measurements)
    };
    for (name, keep) in [("9", &nine[..]), ("30", &[][..])] {
        let (mut clean_flagged, mut found, mut wrong, mut missed) = (0, 0, 0, Vec::new());
        let mut refused = 0;
        let mut errors: Vec<Vec<f64>> = vec![Vec::new(); info.len()];
        for seed in 1..=sheets {
            let s = synth(
                &canonical,
                &SynthOptions {
                    preset: Preset::Random,
                    seed: 1000 + seed,
                    noise: 0.0,
                    scale: 1.0,
                },
            );
            let truth = canter::measure::tape(&s.truth);
            let sheet: Vec<Option<f64>> = truth
                .iter()
                .zip(info)
                .map(|(v, t)| v.filter(|_| keep.is_empty() || keep.contains(&t.id.as_str())))
                .collect();
            let rows = fits(&sheet)?;
            if spread {
                for r in &rows {
                    if let (Some(k), Some(p)) =
                        (info.iter().position(|t| t.id == r.id), r.predicted_m)
                    {
                        errors[k].push(100.0 * (r.entered_m / p - 1.0));
                    }
                }
                continue;
            }
            clean_flagged += rows.iter().any(|r| r.flagged) as usize;
            // One entry 10-20 % off, either way, kept inside its plausible range.
            let mut rng = Rng::new(seed * 31 + keep.len() as u64);
            let taken: Vec<usize> = (0..info.len()).filter(|&k| sheet[k].is_some()).collect();
            let k = taken[(rng.next_u64() % taken.len() as u64) as usize];
            let off = rng.uniform(0.10, 0.20)
                * if rng.next_u64().is_multiple_of(2) {
                    1.0
                } else {
                    -1.0
                };
            let mut bad = sheet.clone();
            let range =
                canter::input::TapeSheet::plausible_range(&info[k].id).unwrap_or((0.0, 9.0));
            bad[k] = sheet[k].map(|v| (v * (1.0 + off)).clamp(range.0, range.1));
            // A sheet no horse has is refused, naming its two rows: caught when one is this.
            let (culprit, others) = match fits(&bad) {
                Ok(rows) => (
                    rows.iter().any(|r| r.id == info[k].id && r.flagged),
                    rows.iter()
                        .filter(|r| r.flagged && r.id != info[k].id)
                        .count(),
                ),
                Err(e) => {
                    refused += 1;
                    (e.to_string().contains(info[k].id.as_str()), 0)
                }
            };
            if culprit {
                found += 1;
            } else {
                missed.push(format!("{} {:+.0} %", info[k].id, off * 100.0));
            }
            wrong += (others > 0) as usize;
        }
        if spread {
            println!(
                "{name} measurements: leave-one-out prediction error over {sheets} clean sheets, %"
            );
            for (k, e) in errors.iter().enumerate() {
                if e.is_empty() {
                    continue;
                }
                let mut a: Vec<f64> = e.iter().map(|x| x.abs()).collect();
                a.sort_by(f64::total_cmp);
                let mean = e.iter().sum::<f64>() / e.len() as f64;
                println!(
                    "  {:28} mean {:+6.2}  median |e| {:5.2}  max |e| {:5.2}",
                    info[k].id,
                    mean,
                    a[a.len() / 2],
                    a[a.len() - 1]
                );
            }
            continue;
        }
        println!(
            "{name} measurements, {sheets} sheets: clean sheets flagging anything {clean_flagged}/{sheets}; one entry 10-20 % off flagged as the culprit {found}/{sheets} ({refused} of them refused as a contradiction naming it; another flagged too in {wrong}); missed: {}",
            missed.join(", ")
        );
    }
    Ok(())
}
