//! The accuracy and seam tables of docs/skin-morph.md: each preset and seed morphed from
//! its 89 markers (1 mm noise), with and without the markers in the feature set.
//! Run: `cargo run --release --example skin_accuracy`.

use canter::morph::skin::{SkinOptions, SkinRbf, seam_stats};
use canter::synth::{Preset, SynthOptions, synth};
use glam::DVec3;

fn main() -> anyhow::Result<()> {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/canonical/horse.glb");
    let canonical = canter::glb::read(&std::fs::read(path)?)?;
    let paper = SkinOptions::paper(&canonical);
    let without = SkinRbf::new(&canonical, paper)?;
    let with = SkinRbf::new(
        &canonical,
        SkinOptions {
            include_markers: true,
            ..paper
        },
    )?;
    println!(
        "| target (seed) | markers % | skin % | skin with markers % | with vs without % | seams: boundary / interior median, p99, degrees |"
    );
    for preset in [Preset::Pony, Preset::Riding, Preset::Draft, Preset::Random] {
        for seed in [1u64, 2, 3] {
            let s = synth(
                &canonical,
                &SynthOptions {
                    preset,
                    seed,
                    noise: 0.001,
                    scale: 1.0,
                },
            );
            let pts: Vec<Option<DVec3>> = s.markers.iter().map(|p| Some(*p)).collect();
            let mut a = canter::morph::from_markers(&canonical, &pts)?;
            let mut b = a.clone();
            canter::morph::morph_skin(&without, &mut a)?;
            canter::morph::morph_skin(&with, &mut b)?;
            let bl = s.truth.body_length();
            let markers = a.marker_rms();
            let skin = |m: &canter::model::Canonical| {
                canter::report::compare_to_truth(m, &s.truth, &canonical)
                    .and_then(|c| c.skin_rms_pct)
                    .unwrap_or(f64::NAN)
            };
            let (pa, pb) = (&a.model.skin.mesh.positions, &b.model.skin.mesh.positions);
            let diff = (pa
                .iter()
                .zip(pb)
                .map(|(x, y)| x.distance_squared(*y))
                .sum::<f64>()
                / pa.len() as f64)
                .sqrt();
            let st = seam_stats(&canonical.skin, pa);
            println!(
                "| {preset:?} {seed} | {:.2} | {:.2} | {:.2} | {:.2} | {:.2} / {:.2}, {:.2} / {:.2} |",
                100.0 * markers / bl,
                skin(&a.model),
                skin(&b.model),
                100.0 * diff / bl,
                st.boundary_median_deg,
                st.interior_median_deg,
                st.boundary_p99_deg,
                st.interior_p99_deg
            );
        }
    }
    Ok(())
}
