//! Morphs the canonical to synthetic targets and prints the joint-centre errors.
use canter::morph::fit::fit;
use canter::synth::{Preset, SynthOptions, synth};
use glam::DVec3;
fn main() -> Result<(), Box<dyn std::error::Error>> {
    let bytes = std::fs::read(concat!(env!("CARGO_MANIFEST_DIR"), "/canonical/horse.glb"))?;
    let c = canter::glb::read(&bytes)?;
    for preset in [Preset::Pony, Preset::Riding, Preset::Draft, Preset::Random] {
        for seed in 1..4 {
            let s = synth(
                &c,
                &SynthOptions {
                    preset,
                    seed,
                    noise: 0.001,
                    scale: 1.0,
                },
            );
            let markers: Vec<Option<DVec3>> = s.markers.iter().map(|p| Some(*p)).collect();
            let t = std::time::Instant::now();
            let m = canter::morph::from_markers(&c, &markers)?;
            let dt = t.elapsed();
            let got: Vec<DVec3> = m
                .model
                .segments
                .iter()
                .map(|x| x.world_from_segment.translation)
                .collect();
            let want: Vec<DVec3> = s
                .truth
                .segments
                .iter()
                .map(|x| x.world_from_segment.translation)
                .collect();
            let f = fit(&got, &want, false).ok_or("fit")?;
            let bl = s.truth.body_length();
            let errs: Vec<(f64, &str)> = got
                .iter()
                .zip(&want)
                .zip(&c.segments)
                .map(|((g, w), seg)| (f.apply(*g).distance(*w), seg.name.as_str()))
                .collect();
            let rms = (errs.iter().map(|e| e.0 * e.0).sum::<f64>() / errs.len() as f64).sqrt();
            let mut worst = errs.clone();
            worst.sort_by(|a, b| b.0.total_cmp(&a.0));
            if std::env::var("DBG").is_ok() && seed == 1 {
                for (e, n) in &errs {
                    if n.starts_with('t')
                        || n.starts_with('c')
                        || n.starts_with('l') && n.len() < 4
                        || n.starts_with("s")
                    {
                        print!("{n}:{:.1} ", 100.0 * e / bl);
                    }
                }
                println!();
            }
            println!(
                "{preset:?} seed {seed}: rms {:.2}% of BL, worst {:?} ({:.1} us)",
                100.0 * rms / bl,
                &worst[..4]
                    .iter()
                    .map(|(e, n)| format!("{n} {:.1}%", 100.0 * e / bl))
                    .collect::<Vec<_>>(),
                dt.as_secs_f64() * 1e6
            );
        }
    }
    Ok(())
}
