//! `canter morph` and `canter synth`: morph the canonical's components to a target given
//! by markers or tape, and make synthetic targets.

use super::paths;
use crate::input::{self, Unit};
use crate::morph::{self, ComponentMorph};
use anyhow::Context;
use serde::Serialize;
use std::io::Write;
use std::path::{Path, PathBuf};

/// `canter morph`.
#[derive(clap::Args, Debug)]
#[command(group(clap::ArgGroup::new("source").required(true).args(["markers", "tape"])))]
pub struct MorphArgs {
    /// Markers CSV (`id,x,y,z,unit`), in any digitizer frame.
    #[arg(long)]
    pub markers: Option<PathBuf>,
    /// Tape sheet CSV (`id,value,unit`).
    #[arg(long)]
    pub tape: Option<PathBuf>,
    /// The canonical model (default: canonical/horse.glb).
    #[arg(long)]
    pub canonical: Option<PathBuf>,
    /// Directory for morphed.glb and report.json.
    #[arg(long)]
    pub out: PathBuf,
    /// A synthetic target's truth.glb: the report then compares the morphed joint centres
    /// with the true ones.
    #[arg(long)]
    pub truth: Option<PathBuf>,
    /// Print the report as JSON.
    #[arg(long)]
    pub json: bool,
}

/// How far the morphed joint centres are from a synthetic target's true ones, after the
/// best rigid fit (the two world frames may differ by one), in % of the true body length.
#[derive(Serialize, Debug)]
pub struct TruthComparison {
    /// R.m.s. over all segments.
    pub joint_rms_pct: f64,
    /// R.m.s. over the segments whose joint has markers of its own (a joint rule).
    pub ruled_joint_rms_pct: f64,
    /// The worst segment and its error.
    pub worst: (String, f64),
}

/// Compares joint centres of `got` with `truth` (same hierarchy).
pub fn compare_joints(
    got: &crate::model::Canonical,
    truth: &crate::model::Canonical,
) -> Option<TruthComparison> {
    if got.segments.len() != truth.segments.len() {
        return None;
    }
    let a: Vec<glam::DVec3> = got
        .segments
        .iter()
        .map(|s| s.world_from_segment.translation)
        .collect();
    let b: Vec<glam::DVec3> = truth
        .segments
        .iter()
        .map(|s| s.world_from_segment.translation)
        .collect();
    let f = crate::morph::fit::fit(&a, &b, false)?;
    let rules = crate::morph::hierarchy::rule_markers(got);
    let bl = truth.body_length().max(1e-9);
    let (mut all, mut ruled, mut nr) = (0.0, 0.0, 0usize);
    let mut worst = (String::new(), 0.0);
    for (i, (p, q)) in a.iter().zip(&b).enumerate() {
        let e = f.apply(*p).distance(*q);
        all += e * e;
        if rules[i].is_some() {
            ruled += e * e;
            nr += 1;
        }
        if e > worst.1 {
            worst = (got.segments[i].name.clone(), e);
        }
    }
    Some(TruthComparison {
        joint_rms_pct: 100.0 * (all / a.len() as f64).sqrt() / bl,
        ruled_joint_rms_pct: 100.0 * (ruled / nr.max(1) as f64).sqrt() / bl,
        worst: (worst.0, 100.0 * worst.1 / bl),
    })
}

/// `canter synth`.
#[derive(clap::Args, Debug)]
pub struct SynthArgs {
    /// pony, riding, draft or random.
    #[arg(long, default_value = "riding")]
    pub preset: String,
    /// Seed of the digitizer frame, the noise and (for random) the proportions.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Marker noise, standard deviation per coordinate, millimetres (at full size).
    #[arg(long, default_value_t = 1.0)]
    pub noise_mm: f64,
    /// Model scale: 1 for a live animal, 0.111 for a 1:9 scale model.
    #[arg(long, default_value_t = 1.0)]
    pub scale: f64,
    /// The canonical model (default: canonical/horse.glb).
    #[arg(long)]
    pub canonical: Option<PathBuf>,
    /// Directory for markers.csv, tape.csv and truth.glb.
    #[arg(long)]
    pub out: PathBuf,
}

/// A marker of the report: where it was measured (world frame), where the morphed model
/// puts it, and the distance.
#[derive(Serialize, Debug)]
pub struct MarkerRow {
    /// Protocol id.
    pub id: String,
    /// Measured (or estimated) position, world frame, metres.
    pub measured: [f64; 3],
    /// The morphed model's marker vertex.
    pub fitted: [f64; 3],
    /// Distance between them, metres.
    pub residual_m: f64,
    /// Whether the position was estimated rather than measured.
    pub estimated: bool,
}

/// A tape measurement of the report.
#[derive(Serialize, Debug)]
pub struct MeasurementRow {
    /// Protocol id.
    pub id: String,
    /// As entered, metres.
    pub entered_m: f64,
    /// Taken on the morphed model, metres; null where it needs the skin (girths).
    pub remeasured_m: Option<f64>,
    /// (remeasured - entered) / entered, percent.
    pub difference_pct: Option<f64>,
}

/// Stage timings, milliseconds.
#[derive(Serialize, Debug)]
pub struct Timings {
    /// The component morph (§3).
    pub components: f64,
    /// Everything, reading and writing included.
    pub total: f64,
}

/// report.json.
#[derive(Serialize, Debug)]
pub struct Report {
    /// `markers` or `tape`.
    pub input: String,
    /// The input file.
    pub source: String,
    /// Point of shoulder to point of buttock on the morphed model.
    pub body_length_m: f64,
    /// Overall scale relative to the canonical.
    pub scale: f64,
    /// Marker ids estimated rather than measured.
    pub estimated: Vec<String>,
    /// Timings.
    pub timings_ms: Timings,
    /// Conformational scale values applied.
    pub scales: Vec<morph::AppliedScale>,
    /// R.m.s. distance between measured and morphed markers, metres.
    pub rms_marker_error_m: f64,
    /// Per marker.
    pub markers: Vec<MarkerRow>,
    /// For tape input: per measurement.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub measurements: Vec<MeasurementRow>,
    /// With `--truth`: the morphed joint centres against the true ones.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub truth: Option<TruthComparison>,
}

fn report(
    m: &ComponentMorph,
    input: &str,
    source: &Path,
    tape: Option<&[Option<f64>]>,
    comp_ms: f64,
) -> Report {
    let markers: Vec<MarkerRow> = m
        .model
        .markers
        .iter()
        .zip(&m.markers)
        .map(|(k, p)| MarkerRow {
            id: k.id.clone(),
            measured: p.to_array(),
            fitted: k.position.to_array(),
            residual_m: k.position.distance(*p),
            estimated: m.estimated.contains(&k.id),
        })
        .collect();
    let measured: Vec<&MarkerRow> = markers.iter().filter(|r| !r.estimated).collect();
    let pool: Vec<&MarkerRow> = if measured.is_empty() {
        markers.iter().collect()
    } else {
        measured
    };
    let rms =
        (pool.iter().map(|r| r.residual_m.powi(2)).sum::<f64>() / pool.len().max(1) as f64).sqrt();
    let measurements = match tape {
        Some(t) => {
            let re = crate::measure::tape(&m.model);
            crate::protocol::tape()
                .iter()
                .zip(t)
                .zip(re)
                .filter_map(|((info, e), r)| {
                    let e = (*e)?;
                    Some(MeasurementRow {
                        id: info.id.clone(),
                        entered_m: e,
                        remeasured_m: r,
                        difference_pct: r.map(|r| 100.0 * (r - e) / e),
                    })
                })
                .collect()
        }
        None => Vec::new(),
    };
    Report {
        input: input.to_string(),
        source: source.display().to_string(),
        body_length_m: m.model.body_length(),
        scale: m.scale,
        estimated: m.estimated.clone(),
        timings_ms: Timings {
            components: comp_ms,
            total: 0.0,
        },
        scales: m.scales.clone(),
        rms_marker_error_m: rms,
        markers,
        measurements,
        truth: None,
    }
}

/// Runs `canter morph`.
pub fn run_morph(a: &MorphArgs, out: &mut dyn Write) -> anyhow::Result<()> {
    let started = std::time::Instant::now();
    let canonical_path = paths::canonical_model(a.canonical.as_deref());
    let canonical = paths::load_model(&canonical_path)?;
    let (m, mut rep) = if let Some(file) = &a.markers {
        let set = input::load_markers(file)?;
        let pts: Vec<_> = set.iter().map(|(_, p)| p).collect();
        let t = std::time::Instant::now();
        let m = morph::from_markers(&canonical, &pts)
            .with_context(|| format!("cannot morph to {}", file.display()))?;
        let ms = t.elapsed().as_secs_f64() * 1e3;
        let rep = report(&m, "markers", file, None, ms);
        (m, rep)
    } else if let Some(file) = &a.tape {
        let sheet = input::load_tape(file)?;
        let values: Vec<Option<f64>> = sheet.iter().map(|(_, v)| v).collect();
        let t = std::time::Instant::now();
        let m = morph::from_tape(&canonical, &values)
            .with_context(|| format!("cannot morph to {}", file.display()))?;
        let ms = t.elapsed().as_secs_f64() * 1e3;
        let rep = report(&m, "tape", file, Some(&values), ms);
        (m, rep)
    } else {
        anyhow::bail!("give --markers FILE or --tape FILE");
    };
    if let Some(t) = &a.truth {
        rep.truth = compare_joints(&m.model, &paths::load_model(t)?);
    }
    std::fs::create_dir_all(&a.out)
        .with_context(|| format!("cannot create {}", a.out.display()))?;
    paths::write_atomic(&a.out.join("morphed.glb"), &crate::glb::write(&m.model)?)?;
    rep.timings_ms.total = started.elapsed().as_secs_f64() * 1e3;
    let json = serde_json::to_string_pretty(&rep)?;
    paths::write_atomic(&a.out.join("report.json"), json.as_bytes())?;
    if a.json {
        writeln!(out, "{json}")?;
    } else {
        print_summary(&rep, &a.out, out)?;
    }
    Ok(())
}

/// The human summary of a morph report.
pub fn print_summary(r: &Report, dir: &Path, out: &mut dyn Write) -> anyhow::Result<()> {
    writeln!(
        out,
        "morphed to {} ({}): scale {:.3}, body length {:.3} m, components {:.2} ms",
        r.source, r.input, r.scale, r.body_length_m, r.timings_ms.components
    )?;
    writeln!(
        out,
        "  marker r.m.s. {:.1} mm ({:.2} % of body length); {} estimated",
        r.rms_marker_error_m * 1e3,
        100.0 * r.rms_marker_error_m / r.body_length_m.max(1e-9),
        r.estimated.len()
    )?;
    if let Some(t) = &r.truth {
        writeln!(
            out,
            "  joint centres vs truth: r.m.s. {:.2} % of body length ({:.2} % with markers of their own), worst {} {:.2} %",
            t.joint_rms_pct, t.ruled_joint_rms_pct, t.worst.0, t.worst.1
        )?;
    }
    for m in &r.measurements {
        match (m.remeasured_m, m.difference_pct) {
            (Some(v), Some(d)) => writeln!(
                out,
                "  {:28} entered {:7.1} cm  re-measured {:7.1} cm  {:+5.1} %",
                m.id,
                m.entered_m * 100.0,
                v * 100.0,
                d
            )?,
            _ => writeln!(
                out,
                "  {:28} entered {:7.1} cm  (girths are re-measured once the skin is morphed)",
                m.id,
                m.entered_m * 100.0
            )?,
        }
    }
    writeln!(
        out,
        "wrote {} and {}",
        dir.join("morphed.glb").display(),
        dir.join("report.json").display()
    )?;
    Ok(())
}

/// Runs `canter synth`.
pub fn run_synth(a: &SynthArgs, out: &mut dyn Write) -> anyhow::Result<()> {
    let preset: crate::synth::Preset = a
        .preset
        .parse()
        .map_err(anyhow::Error::msg)
        .context("--preset")?;
    anyhow::ensure!(
        a.scale > 0.0 && a.scale.is_finite(),
        "--scale must be a positive number, got {}",
        a.scale
    );
    anyhow::ensure!(
        a.noise_mm >= 0.0 && a.noise_mm.is_finite(),
        "--noise-mm must be zero or more, got {}",
        a.noise_mm
    );
    let canonical_path = paths::canonical_model(a.canonical.as_deref());
    let canonical = paths::load_model(&canonical_path)?;
    let s = crate::synth::synth(
        &canonical,
        &crate::synth::SynthOptions {
            preset,
            seed: a.seed,
            noise: a.noise_mm * 1e-3 * a.scale,
            scale: a.scale,
        },
    );
    std::fs::create_dir_all(&a.out)
        .with_context(|| format!("cannot create {}", a.out.display()))?;
    let mut set = input::MarkerSet::new();
    for (info, p) in crate::protocol::markers().iter().zip(&s.markers) {
        set.set(&info.id, Some(*p))?;
    }
    paths::write_atomic(&a.out.join("markers.csv"), set.to_csv(Unit::Mm).as_bytes())?;
    let mut sheet = input::TapeSheet::new();
    for (info, v) in crate::protocol::tape()
        .iter()
        .zip(crate::measure::tape(&s.truth))
    {
        sheet.set(&info.id, v)?;
    }
    paths::write_atomic(&a.out.join("tape.csv"), sheet.to_csv(Unit::Cm).as_bytes())?;
    paths::write_atomic(&a.out.join("truth.glb"), &crate::glb::write(&s.truth)?)?;
    writeln!(
        out,
        "synthetic {} (seed {}): withers {:.3} m, body length {:.3} m; wrote markers.csv, tape.csv, truth.glb to {}",
        a.preset,
        a.seed,
        s.truth.withers_height(),
        s.truth.body_length(),
        a.out.display()
    )?;
    Ok(())
}
