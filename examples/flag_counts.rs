//! The flag counts of docs/skin-morph.md: on 4 presets × 5 seeds, clean sets, one marker
//! moved 8 cm (each one not flagged is named), and a left/right pair swapped. Run:
//! `cargo run --release --example flag_counts`.

use canter::morph::skin::{SkinOptions, SkinRbf};
use canter::report::{self, Flagging, MarkerFit};
use canter::synth::{Preset, Rng, SynthOptions, synth};
use glam::DVec3;

fn main() -> anyhow::Result<()> {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/canonical/horse.glb");
    let canonical = canter::glb::read(&std::fs::read(path)?)?;
    let rbf = SkinRbf::new(&canonical, SkinOptions::paper(&canonical))?;
    let run = |pts: &[DVec3]| -> anyhow::Result<Vec<MarkerFit>> {
        let markers: Vec<Option<DVec3>> = pts.iter().map(|p| Some(*p)).collect();
        let mut m = canter::morph::from_markers(&canonical, &markers)?;
        canter::morph::morph_skin(&rbf, &mut m)?;
        Ok(report::marker_fits(
            &canonical,
            &rbf,
            &m,
            Flagging::default(),
        ))
    };
    let ids = canter::protocol::markers();
    let (mut clean, mut sets, mut hit, mut extra, mut swaps) = (0, 0, 0, 0, 0);
    for preset in [Preset::Pony, Preset::Riding, Preset::Draft, Preset::Random] {
        for seed in 1..=5u64 {
            let s = synth(
                &canonical,
                &SynthOptions {
                    preset,
                    seed,
                    noise: 0.001,
                    scale: 1.0,
                },
            );
            sets += 1;
            if run(&s.markers)?.iter().any(|r| r.flagged) {
                clean += 1;
            }
            let mut rng = Rng::new(seed * 77 + preset as u64);
            let i = (rng.next_u64() % 89) as usize;
            let dir = DVec3::new(rng.normal(), rng.normal(), rng.normal()).normalize();
            let mut p = s.markers.clone();
            p[i] += dir * 0.08;
            let rows = run(&p)?;
            let others = rows
                .iter()
                .enumerate()
                .filter(|(k, r)| *k != i && r.flagged)
                .count();
            hit += rows[i].flagged as usize;
            if !rows[i].flagged {
                let loo = rows[i].loo_residual_m.unwrap_or(f64::NAN);
                println!(
                    "  {preset:?} seed {seed}: {} moved 8 cm, not flagged (left out, {:.1} cm from the others' prediction)",
                    ids[i].id,
                    100.0 * loo
                );
            }
            extra += (others > 1) as usize;
            let lefts: Vec<usize> = (0..89).filter(|&k| ids[k].id.starts_with("l_")).collect();
            let a = lefts[(rng.next_u64() % lefts.len() as u64) as usize];
            let twin = canter::morph::align::twin(&ids[a].id)
                .and_then(|t| canter::morph::align::index(&t));
            if let Some(b) = twin {
                let mut p = s.markers.clone();
                p.swap(a, b);
                let rows = run(&p)?;
                swaps += (rows[a].flagged && rows[b].flagged) as usize;
            }
        }
    }
    println!(
        "clean sets flagged {clean}/{sets}; moved 8 cm flagged {hit}/{sets}, with more than one other flagged {extra}; swaps with both flagged {swaps}/{sets}"
    );
    Ok(())
}
