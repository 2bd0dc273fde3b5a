//! `canter render`.

use super::args::RenderArgs;
use super::paths;
use crate::render::{RenderOptions, View};
use anyhow::Context;
use std::io::Write;

/// Renders one view of a model file to a PNG.
pub fn run(a: &RenderArgs, out: &mut dyn Write) -> anyhow::Result<()> {
    let view: View = a.view.parse().context("--view")?;
    let layers = crate::scene::parse_layers(&a.layers)
        .map_err(anyhow::Error::msg)
        .context("--layers")?;
    let model = paths::load_model(&a.model)?;
    let opts = RenderOptions {
        width: a.width,
        height: a.height,
        view,
        caption: a.caption.clone(),
        ..Default::default()
    };
    let png = crate::render::render(&crate::scene::scene(&model, &layers), &opts).to_png()?;
    paths::write_atomic(&a.out, &png)?;
    writeln!(out, "wrote {}", a.out.display())?;
    Ok(())
}
