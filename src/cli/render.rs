//! `canter render`.

use super::args::RenderArgs;
use super::paths;
use crate::render::{RenderOptions, View};
use crate::scene::Layer;
use anyhow::Context;
use std::io::Write;

/// Renders one view of a model file to a PNG.
pub fn run(a: &RenderArgs, out: &mut dyn Write) -> anyhow::Result<()> {
    paths::refuse_stdout(&a.out)?;
    let max = crate::render::MAX_DIMENSION;
    for (name, v) in [("--width", a.width), ("--height", a.height)] {
        anyhow::ensure!(
            (16..=max).contains(&v),
            "{name} {v}: give 16 to {max} pixels"
        );
    }
    let view: View = a.view.parse().context("--view")?;
    let mut layers = crate::scene::parse_layers(&a.layers)
        .map_err(anyhow::Error::msg)
        .context("--layers")?;
    let model = paths::load_model(&a.model)?;
    let highlight = match &a.markers {
        Some(list) => {
            let ids: Vec<&str> = list
                .split(',')
                .map(str::trim)
                .filter(|id| !id.is_empty())
                .collect();
            if ids.is_empty() {
                anyhow::bail!("--markers: no marker ids given");
            }
            // The highlighted markers replace the markers layer.
            layers.retain(|l| *l != Layer::Markers);
            crate::scene::find_markers(&model, &ids)
                .map_err(anyhow::Error::msg)
                .context("--markers")?
        }
        None => Vec::new(),
    };
    let mut scene = crate::scene::scene(&model, &layers);
    crate::scene::highlight_markers(&mut scene, &highlight);
    let opts = RenderOptions {
        width: a.width,
        height: a.height,
        view,
        caption: a.caption.clone(),
        focus: if a.zoom {
            highlight.iter().map(|m| m.position).collect()
        } else {
            Vec::new()
        },
        ..Default::default()
    };
    let png = crate::render::render(&scene, &opts).to_png()?;
    paths::write_atomic(&a.out, &png)?;
    writeln!(out, "wrote {}", a.out.display())?;
    Ok(())
}
