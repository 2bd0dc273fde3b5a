//! Command-line syntax. These structs only say what may be typed; `run` functions turn
//! them into typed settings.

use clap::{Args, Parser, Subcommand};
use std::path::PathBuf;

/// A parser for a number argument: finite and from `lo` to `hi` (`unit` names it in the
/// error), for clap's `value_parser`.
pub fn within(
    lo: f64,
    hi: f64,
    unit: &'static str,
) -> impl Fn(&str) -> Result<f64, String> + Clone + Send + Sync + 'static {
    move |s| {
        let v: f64 = s
            .trim()
            .parse()
            .map_err(|_| format!("`{}` is not a number", crate::clip::line(s)))?;
        if v.is_finite() && (lo..=hi).contains(&v) {
            Ok(v)
        } else {
            Err(format!("{v} is outside {lo} to {hi}{unit}"))
        }
    }
}

/// canter: anatomically layered, animatable 3D horses from a handful of measurements.
#[derive(Parser, Debug)]
#[command(name = "canter", version, about, long_about = None)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// The subcommands.
#[derive(Subcommand, Debug)]
pub enum Command {
    /// Run the main job on the bundled example: load the canonical horse, print its
    /// summary, write renders.
    Demo(DemoArgs),
    /// Build or inspect the canonical model.
    #[command(subcommand)]
    Canonical(CanonicalCommand),
    /// Render a model to a PNG with the built-in software renderer.
    Render(RenderArgs),
    /// List serial ports.
    Ports(super::digitizer::PortsArgs),
    /// Talk to, emulate or record a MicroScribe-style digitizer arm.
    #[command(subcommand)]
    Digitizer(super::digitizer::DigitizerCommand),
    /// Replay a recorded serial session and print the points it captures.
    Replay(super::digitizer::ReplayArgs),
    /// Print the marker protocol: the 89 landmarks to digitize, in capture order.
    Markers(super::protocols::ProtocolArgs),
    /// Print the tape protocol: the 30 stick, tape and caliper measurements.
    Measurements(super::protocols::ProtocolArgs),
    /// Morph the canonical to a target given by markers or tape: components (§3), then the
    /// skin (§4), with the fit report (§5.1).
    Morph(super::morph::MorphArgs),
    /// Print the fit report of a morph: markers sorted by leave-one-out residual, flagged
    /// first, and the tape measurements.
    Report(super::morph::ReportArgs),
    /// The capture terminal UI: walk the marker or tape protocol with an arm, the keyboard
    /// or a recorded session; each point checked at once, morphed in the background,
    /// everything journaled (resume with `--session DIR`).
    Capture(super::capture::CaptureArgs),
    /// Make a synthetic target horse: markers, tape sheet and the true model.
    Synth(super::morph::SynthArgs),
    /// Animate a morphed model (§5.2): a walk through the same skin interpolation, written
    /// as an animated GLB.
    Animate(super::animate::AnimateArgs),
    /// Export a model for other tools: glTF with every layer, OBJ, or CSV of markers and
    /// joint centres.
    Export(super::export::ExportArgs),
}

/// `canter demo`.
#[derive(Args, Debug)]
pub struct DemoArgs {
    /// Directory for the renders and files the demo writes.
    #[arg(long, default_value = "out/demo")]
    pub out: PathBuf,
    /// The canonical model to use (default: canonical/horse.glb here, else the
    /// built-in horse).
    #[arg(long)]
    pub model: Option<PathBuf>,
}

/// `canter canonical ...`.
#[derive(Subcommand, Debug)]
pub enum CanonicalCommand {
    /// Build the canonical model from its spec into a GLB file.
    Build(BuildArgs),
    /// Print the model's counts and checks.
    Info(InfoArgs),
    /// Write the model's 89 marker positions (rest pose) as a markers CSV.
    Markers(MarkersArgs),
}

/// `canter canonical markers`.
#[derive(Args, Debug)]
pub struct MarkersArgs {
    /// The model (default: canonical/horse.glb here, else the
    /// built-in horse).
    pub model: Option<PathBuf>,
    /// The CSV to write (`id,x,y,z,unit`); standard output when absent.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Unit of the coordinates written: mm, cm, m or in.
    #[arg(long, default_value = "m")]
    pub unit: String,
}

/// `canter canonical build`.
#[derive(Args, Debug)]
pub struct BuildArgs {
    /// Spec directory (default: canonical/horse here, else the built-in spec).
    #[arg(long)]
    pub spec: Option<PathBuf>,
    /// Output GLB (default: canonical/horse.glb).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Print the summary as JSON.
    #[arg(long)]
    pub json: bool,
    /// No progress bar.
    #[arg(long, short)]
    pub quiet: bool,
}

/// `canter canonical info`.
#[derive(Args, Debug)]
pub struct InfoArgs {
    /// The model (default: canonical/horse.glb here, else the
    /// built-in horse).
    pub model: Option<PathBuf>,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
}

/// `canter render`.
#[derive(Args, Debug)]
pub struct RenderArgs {
    /// The model, a GLB written by canter.
    pub model: PathBuf,
    /// side (the horse's left), right, front, top or three-quarter.
    #[arg(long, default_value = "side")]
    pub view: String,
    /// Comma-separated layers: skin, bones, muscles, tissue, markers, features, zones, segments.
    #[arg(long, default_value = "skin")]
    pub layers: String,
    /// The PNG to write.
    #[arg(long)]
    pub out: PathBuf,
    /// Image width, pixels.
    #[arg(long, default_value_t = 1600)]
    pub width: u32,
    /// Image height, pixels.
    #[arg(long, default_value_t = 1000)]
    pub height: u32,
    /// A caption drawn in the corner.
    #[arg(long)]
    pub caption: Option<String>,
    /// Comma-separated marker ids to highlight: only these markers are drawn, larger, in
    /// yellow, over the model and labelled with their ids (instead of the markers layer).
    #[arg(long)]
    pub markers: Option<String>,
    /// Frame the highlighted markers instead of the whole model.
    #[arg(long, requires = "markers")]
    pub zoom: bool,
}
