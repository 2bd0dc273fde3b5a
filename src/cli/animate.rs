//! `canter animate`: a walking GLB of a morphed model (§5.2).

use super::paths;
use crate::export::gltf::{Animation, AnimationSummary};
use crate::morph::skin::SkinOptions;
use crate::render::{RenderOptions, View};
use crate::scene::Layer;
use anyhow::Context;
use clap::Args;
use std::io::Write;
use std::path::{Path, PathBuf};

/// `canter animate`.
#[derive(Args, Debug)]
pub struct AnimateArgs {
    /// The model, a GLB written by canter (a morph's `morphed.glb`, or the canonical).
    pub model: PathBuf,
    /// The gait: walk.
    #[arg(long, default_value = "walk")]
    pub gait: String,
    /// Stride cycles to write.
    #[arg(long, default_value_t = 2)]
    pub cycles: u32,
    /// Frames per second of the animation.
    #[arg(long, default_value_t = 30.0)]
    pub fps: f64,
    /// The animated GLB to write.
    #[arg(long)]
    pub out: PathBuf,
    /// Also render four frames of the first stride, side by side, to this PNG.
    #[arg(long)]
    pub render: Option<PathBuf>,
    /// The canonical whose standing pose the model is brought to first (default:
    /// canonical/horse.glb).
    #[arg(long)]
    pub canonical: Option<PathBuf>,
    /// Walk from the pose the model stands in, without bringing it to its rest state.
    #[arg(long)]
    pub no_normalise: bool,
    /// Print the summary as JSON.
    #[arg(long)]
    pub json: bool,
    /// The layers the file carries: `all`, or a comma-separated list of skin, bones,
    /// muscles, tissue and markers (the skin always). canter reads back only files with
    /// every layer.
    #[arg(long, default_value = "all")]
    pub layers: String,
    /// How far the skin may pass beside the soft tissue's and muscles' feature points as
    /// it walks, a fraction of the kernel's value at 0 (0-1; 0, the paper's, meets each
    /// exactly). Met exactly, the chest behind a swinging foreleg folds over the ribs
    /// (docs/morph.md, "The chest behind a stepping foreleg").
    #[arg(long, default_value_t = 0.1, value_parser = super::args::within(0.0, 1.0, ""))]
    pub smoothing: f64,
}

/// Runs `canter animate`.
pub fn run(args: &AnimateArgs, out: &mut dyn Write) -> anyhow::Result<()> {
    paths::refuse_stdout(&args.out)?;
    if args.gait != "walk" {
        anyhow::bail!("--gait {}: the only gait is `walk`", args.gait);
    }
    if !(args.fps.is_finite() && (10.0..=240.0).contains(&args.fps)) {
        anyhow::bail!(
            "--fps {}: give a rate between 10 and 240 frames per second",
            args.fps
        );
    }
    if !(1..=100).contains(&args.cycles) {
        anyhow::bail!("--cycles {}: give 1 to 100 strides", args.cycles);
    }
    let layers = crate::glb::Layers::parse(&args.layers)
        .map_err(|e| anyhow::anyhow!("--layers {}: {e}", args.layers))?;
    let model = paths::load_model(&args.model)?;
    let options = SkinOptions {
        smoothing: args.smoothing,
        ..SkinOptions::paper(&model)
    };
    let cannot = || format!("cannot animate {}", args.model.display());
    let (model, rest) = if args.no_normalise {
        (model, None)
    } else {
        let canonical = paths::canonical_model(args.canonical.as_deref()).load_model()?;
        let (m, change) =
            crate::export::gltf::normalised(&model, &canonical).with_context(cannot)?;
        (m, Some(change))
    };
    let mut animation =
        crate::export::gltf::walk(&model, options, args.cycles, args.fps).with_context(cannot)?;
    animation.summary.rest = rest;
    let bytes = crate::export::gltf::glb(&model, Some(&animation), layers)
        .with_context(|| format!("cannot encode {}", args.out.display()))?;
    paths::write_atomic(&args.out, &bytes)?;
    if let Some(png) = &args.render {
        render_strip(&model, &animation, png)?;
    }
    let s = &animation.summary;
    if args.json {
        writeln!(out, "{}", serde_json::to_string_pretty(s)?)?;
    } else {
        print_summary(s, &args.out, bytes.len(), out)?;
        if let Some(png) = &args.render {
            writeln!(out, "wrote {}", png.display())?;
        }
    }
    Ok(())
}

fn print_summary(
    s: &AnimationSummary,
    file: &Path,
    bytes: usize,
    out: &mut dyn Write,
) -> anyhow::Result<()> {
    writeln!(
        out,
        "wrote {} ({:.1} MB): {} {} cycles, {} frames at {} fps, stride {:.3} s and {:.2} m",
        file.display(),
        bytes as f64 / 1e6,
        s.gait,
        s.cycles,
        s.frames,
        s.fps,
        s.stride_s,
        s.stride_m
    )?;
    if let Some(r) = &s.rest {
        let (way, mm) = if r.lowered_m >= 0.0 {
            ("lowered", r.lowered_m * 1e3)
        } else {
            ("raised", -r.lowered_m * 1e3)
        };
        writeln!(
            out,
            "  rest state: {} joints brought to the canonical's standing angles (largest turn {:.1}°), {way} {mm:.0} mm onto the ground, the skin pushed out up to {:.1} mm over the components",
            r.joints.len(),
            r.max_degrees,
            r.skin_pushed_mm,
        )?;
    }
    writeln!(
        out,
        "  skin per frame {:.2} ms (median); weights {:.0} MB, built in {:.2} s",
        s.ms_per_frame, s.weights_mb, s.weights_s
    )?;
    writeln!(
        out,
        "  hooves in stance: slip up to {:.0} mm (mean {:.0} mm), height within {:.0} mm of the ground",
        s.foot_slip.max_mm, s.foot_slip.mean_mm, s.foot_slip.max_lift_mm
    )?;
    writeln!(
        out,
        "  withers rise {} times a stride through {:.0} mm; the poll nods through {:.0} mm",
        s.withers_rises, s.withers_range_mm, s.poll_range_mm
    )?;
    let q = &s.skin_quality;
    writeln!(
        out,
        "  skin: worst frame {} of the stride has {} torn edges and {} new folds (largest edge ratio {:.1})",
        q.frame, q.torn_edges, q.new_folds, q.max_edge_ratio
    )?;
    for (what, o) in [
        ("components outside the skin", &s.components_outside_mm),
        ("skin dipping into components", &s.skin_into_components_mm),
    ] {
        let worst = crate::model::containment::ComponentsOutside {
            max_mm: o.max,
            component: o.component.clone(),
            vertices_beyond_limit: o.vertices_beyond_limit,
            beyond_limit: Vec::new(),
        };
        writeln!(
            out,
            "  {what}: {} in frame {} (vertices counted over the stride's frames)",
            worst.describe(),
            o.frame
        )?;
    }
    Ok(())
}

/// Four frames of the first stride (each foot's touchdown), side view, side by side.
pub fn render_strip(
    model: &crate::model::Canonical,
    a: &Animation,
    png: &Path,
) -> anyhow::Result<()> {
    let per = a.summary.frames_per_stride;
    let mut strip: Option<crate::render::Image> = None;
    for q in 0..4 {
        let k = q * per / 4;
        let Some(m) = a.frame_model(model, k) else {
            continue;
        };
        let opts = RenderOptions {
            view: View::Side,
            width: 800,
            height: 600,
            caption: Some(format!(
                "walk {:.0} %  t = {:.2} s",
                q as f64 * 25.0,
                k as f64 / a.summary.fps
            )),
            ..Default::default()
        };
        let img = crate::render::render(&crate::scene::scene(&m, &[Layer::Skin]), &opts);
        strip = Some(match strip {
            Some(s) => s.beside(&img),
            None => img,
        });
    }
    let img = strip.context("no frames to render")?;
    paths::write_atomic(png, &img.to_png()?)
}
