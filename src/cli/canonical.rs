//! `canter canonical build` and `canter canonical info`.

use super::args::{BuildArgs, CanonicalCommand, InfoArgs, MarkersArgs};
use super::paths;
use crate::canonical::Stage;
use crate::model::CanonicalInfo;
use anyhow::Context;
use std::io::Write;

/// Runs a `canonical` subcommand.
pub fn run(cmd: CanonicalCommand, out: &mut dyn Write) -> anyhow::Result<()> {
    match cmd {
        CanonicalCommand::Build(a) => build(&a, out),
        CanonicalCommand::Info(a) => info(&a, out),
        CanonicalCommand::Markers(a) => markers(&a, out),
    }
}

fn markers(a: &MarkersArgs, out: &mut dyn Write) -> anyhow::Result<()> {
    let unit: crate::input::Unit = a.unit.parse().context("--unit")?;
    let model = paths::canonical_model(a.model.as_deref()).load_model()?;
    let mut set = crate::input::MarkerSet::new();
    for m in &model.markers {
        set.set(&m.id, Some(m.position))?;
    }
    let csv = set.to_csv(unit);
    match &a.out {
        Some(file) => {
            paths::write_atomic(file, csv.as_bytes())?;
            writeln!(
                out,
                "wrote {} markers to {}",
                model.markers.len(),
                file.display()
            )?;
        }
        None => out.write_all(csv.as_bytes())?,
    }
    Ok(())
}

fn build(a: &BuildArgs, out: &mut dyn Write) -> anyhow::Result<()> {
    let spec_source = paths::canonical_spec(a.spec.as_deref());
    let target = a
        .out
        .clone()
        .unwrap_or_else(|| std::path::PathBuf::from("canonical/horse.glb"));
    let started = std::time::Instant::now();
    let spec = spec_source.load_spec()?;
    let bar = if a.quiet {
        indicatif::ProgressBar::hidden()
    } else {
        indicatif::ProgressBar::new(1000)
    };
    bar.set_style(
        indicatif::ProgressStyle::with_template("{spinner} {msg:>10} [{bar:40}] {elapsed}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    // Rough shares of the build time per stage, for one smooth bar.
    let span = |s: Stage| match s {
        Stage::Spec => (0.0, 0.01),
        Stage::Components => (0.01, 0.03),
        Stage::Skin => (0.03, 0.35),
        Stage::Relax => (0.35, 0.85),
        Stage::Features => (0.85, 0.95),
        Stage::Zones => (0.95, 1.0),
    };
    let model = crate::canonical::build(&spec, &|s, f| {
        let (a, b) = span(s);
        bar.set_message(s.label());
        bar.set_position(((a + (b - a) * f) * 1000.0) as u64);
    })
    .with_context(|| {
        format!(
            "cannot build the canonical model from {}",
            spec_source.describe()
        )
    })?;
    bar.finish_and_clear();
    let bytes = crate::glb::write(&model)?;
    paths::write_atomic(&target, &bytes)?;
    let info = model.info_with_containment();
    if a.json {
        serde_json::to_writer_pretty(&mut *out, &info)?;
        writeln!(out)?;
    } else {
        writeln!(
            out,
            "built {} in {:.1} s: {} ({:.1} MB)",
            info.name,
            started.elapsed().as_secs_f64(),
            target.display(),
            bytes.len() as f64 / 1e6
        )?;
        print_info(&info, out)?;
    }
    Ok(())
}

fn info(a: &InfoArgs, out: &mut dyn Write) -> anyhow::Result<()> {
    let model = paths::canonical_model(a.model.as_deref()).load_model()?;
    let info = model.info_with_containment();
    if a.json {
        serde_json::to_writer_pretty(&mut *out, &info)?;
        writeln!(out)?;
    } else {
        print_info(&info, out)?;
    }
    Ok(())
}

/// The human form of [`CanonicalInfo`].
pub fn print_info(i: &CanonicalInfo, out: &mut dyn Write) -> anyhow::Result<()> {
    let yes = |b: bool| if b { "yes" } else { "NO" };
    writeln!(out, "canonical {}", i.name)?;
    writeln!(out, "  segments          {:>7}", i.segments)?;
    writeln!(out, "  bones             {:>7}", i.bones)?;
    writeln!(out, "  muscles           {:>7}", i.muscles)?;
    writeln!(out, "  tissues           {:>7}", i.tissues)?;
    writeln!(out, "  skin vertices     {:>7}", i.skin_vertices)?;
    writeln!(out, "  skin triangles    {:>7}", i.skin_triangles)?;
    writeln!(out, "  feature vertices  {:>7}", i.feature_vertices)?;
    writeln!(out, "  marker vertices   {:>7}", i.marker_vertices)?;
    writeln!(out, "  zones             {:>7}", i.zones)?;
    writeln!(out, "  watertight        {:>7}", yes(i.watertight))?;
    writeln!(out, "  manifold          {:>7}", yes(i.manifold))?;
    writeln!(out, "  withers height    {:>7.3} m", i.withers_height_m)?;
    writeln!(out, "  body length       {:>7.3} m", i.body_length_m)?;
    writeln!(out, "  skin volume       {:>7.3} m3", i.skin_volume_m3)?;
    if let Some(o) = &i.components_outside {
        writeln!(out, "  components out    {}", o.describe())?;
    }
    Ok(())
}
