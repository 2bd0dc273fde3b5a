//! `canter demo`: the main job on the bundled example. For now: load the canonical horse,
//! print its summary, render it.

use super::args::DemoArgs;
use super::paths;
use canter::render::{RenderOptions, View};
use canter::scene::Layer;
use std::io::Write;

/// The renders the demo writes: file stem, view, layers, caption.
pub const RENDERS: &[(&str, View, &[Layer], &str)] = &[
    (
        "skin-side",
        View::Side,
        &[Layer::Skin],
        "canonical horse: skin, side",
    ),
    (
        "skin-three-quarter",
        View::ThreeQuarter,
        &[Layer::Skin],
        "canonical horse: skin",
    ),
    (
        "components-side",
        View::Side,
        &[Layer::Bones, Layer::Muscles, Layer::Tissue],
        "bones, muscles (both sides) and tissue",
    ),
    (
        "skeleton-side",
        View::Side,
        &[Layer::Bones, Layer::Segments],
        "bones and segment hierarchy",
    ),
    (
        "zones-three-quarter",
        View::ThreeQuarter,
        &[Layer::Zones],
        "geodesic zones",
    ),
    (
        "features-side",
        View::Side,
        &[Layer::Skin, Layer::Features, Layer::Markers],
        "feature vertices (yellow) and marker vertices (blue)",
    ),
];

/// Runs the demo.
pub fn run(a: &DemoArgs, out: &mut dyn Write) -> anyhow::Result<()> {
    let started = std::time::Instant::now();
    let path = a
        .model
        .clone()
        .unwrap_or_else(|| paths::bundled("canonical/horse.glb"));
    let model = paths::load_model(&path)?;
    writeln!(
        out,
        "loaded {} in {:.0} ms",
        path.display(),
        started.elapsed().as_secs_f64() * 1e3
    )?;
    super::canonical::print_info(&model.info(), out)?;
    std::fs::create_dir_all(&a.out)?;
    for (stem, view, layers, caption) in RENDERS {
        let opts = RenderOptions {
            view: *view,
            caption: Some(caption.to_string()),
            ..Default::default()
        };
        let png = canter::render::render(&canter::scene::scene(&model, layers), &opts).to_png()?;
        let file = a.out.join(format!("{stem}.png"));
        paths::write_atomic(&file, &png)?;
        writeln!(out, "wrote {}", file.display())?;
    }
    writeln!(
        out,
        "demo finished in {:.1} s",
        started.elapsed().as_secs_f64()
    )?;
    Ok(())
}
