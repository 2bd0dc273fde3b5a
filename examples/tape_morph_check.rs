//! Tape morph on synthetic targets: joint error and re-measured tape error.
use canter::morph::fit::fit;
use canter::synth::{Preset, SynthOptions, synth};
use glam::DVec3;
fn joint_rms(a: &canter::model::Canonical, b: &canter::model::Canonical) -> f64 {
    let got: Vec<DVec3> = a
        .segments
        .iter()
        .map(|x| x.world_from_segment.translation)
        .collect();
    let want: Vec<DVec3> = b
        .segments
        .iter()
        .map(|x| x.world_from_segment.translation)
        .collect();
    let f = fit(&got, &want, false).unwrap();
    (got.iter()
        .zip(&want)
        .map(|(g, w)| f.apply(*g).distance_squared(*w))
        .sum::<f64>()
        / got.len() as f64)
        .sqrt()
        / b.body_length()
}
fn main() -> Result<(), Box<dyn std::error::Error>> {
    let bytes = std::fs::read(concat!(env!("CARGO_MANIFEST_DIR"), "/canonical/horse.glb"))?;
    let c = canter::glb::read(&bytes)?;
    let ids: Vec<String> = canter::protocol::tape()
        .iter()
        .map(|t| t.id.clone())
        .collect();
    for preset in [Preset::Pony, Preset::Riding, Preset::Draft, Preset::Random] {
        let s = synth(
            &c,
            &SynthOptions {
                preset,
                seed: 1,
                noise: 0.001,
                scale: 1.0,
            },
        );
        let truth_tape = canter::measure::tape(&s.truth);
        let vet: Vec<Option<f64>> = ids
            .iter()
            .zip(&truth_tape)
            .map(|(id, v)| {
                if ["withers_height", "heart_girth", "body_length"].contains(&id.as_str()) {
                    *v
                } else {
                    None
                }
            })
            .collect();
        for (name, tape) in [("vet3", vet), ("all", truth_tape.clone())] {
            let m = canter::morph::from_tape(&c, &tape)?;
            let re = canter::measure::tape(&m.model);
            let mut worst = (0.0, String::new());
            for ((id, e), r) in ids.iter().zip(&tape).zip(&re) {
                let kind = &canter::protocol::tape()
                    .iter()
                    .find(|t| &t.id == id)
                    .unwrap()
                    .kind;
                if let (Some(e), Some(r)) = (e, r) {
                    if kind != "girth" {
                        let d = (r - e).abs() / e;
                        if d > worst.0 {
                            worst = (d, id.clone());
                        }
                    }
                }
            }
            println!(
                "{preset:?} {name}: joints {:.2}% BL, worst remeasure {:.1}% {}",
                100.0 * joint_rms(&m.model, &s.truth),
                100.0 * worst.0,
                worst.1
            );
        }
    }
    Ok(())
}
