//! `canter morph` and `canter synth`: morph the canonical's components to a target given
//! by markers or tape, and make synthetic targets.

use super::paths;
use crate::input::{self, Unit};
use crate::model::Canonical;
use crate::morph::skin::{SkinOptions, SkinRbf};
use crate::rbf::Kernel;
use crate::report::{self, MorphReport};
use anyhow::Context;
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
    /// The canonical model (default: canonical/horse.glb here, else the
    /// built-in horse).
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
    /// Skin interpolation kernel: soliton, multiquadric, inverse-multiquadric or gaussian
    /// (docs/skin-morph.md says when to use which).
    #[arg(long, default_value = "soliton")]
    pub kernel: String,
    /// Kernel shape s in the paper's units: the horse is 300 long, and s = 50 is the
    /// paper's choice (§4).
    #[arg(long, default_value_t = 50.0)]
    pub rbf_shape: f64,
    /// Interpolate without the affine part L of §4 equation 1.
    #[arg(long)]
    pub no_affine: bool,
    /// Pin the skin's marker vertices to the measured markers (§5.1: better with accurate
    /// markers, worse with a misplaced one).
    #[arg(long)]
    pub include_markers: bool,
    /// How much the skin smooths the soft tissue's and muscles' feature points, 0 (the
    /// paper's exact interpolation) to 1.
    #[arg(
        long,
        default_value_t = crate::morph::skin::MORPH_SMOOTHING,
        value_parser = super::args::within(0.0, 1.0, "")
    )]
    pub smoothing: f64,
    /// Reflect the markers (x negated) before the morph: for a digitizer whose frame is
    /// left-handed, which the morph refuses as a mirror image.
    #[arg(long, requires = "markers")]
    pub mirror: bool,
    /// Exchange every l_ and r_ marker before the morph: for a set taken with left and
    /// right swapped throughout, which the morph refuses as a mirror image.
    #[arg(long, requires = "markers")]
    pub swap_sides: bool,
}

impl MorphArgs {
    /// Arguments for a morph of `markers` or `tape` into `out`, the rest at defaults.
    pub fn new(markers: Option<PathBuf>, tape: Option<PathBuf>, out: PathBuf) -> MorphArgs {
        MorphArgs {
            markers,
            tape,
            canonical: None,
            out,
            truth: None,
            json: false,
            kernel: "soliton".into(),
            rbf_shape: 50.0,
            no_affine: false,
            include_markers: false,
            smoothing: crate::morph::skin::MORPH_SMOOTHING,
            mirror: false,
            swap_sides: false,
        }
    }

    /// The skin options these arguments ask for, on `canonical`.
    pub fn skin_options(&self, canonical: &Canonical) -> anyhow::Result<SkinOptions> {
        anyhow::ensure!(
            self.rbf_shape > 0.0 && self.rbf_shape.is_finite(),
            "--rbf-shape must be a positive number, got {}",
            self.rbf_shape
        );
        let s = self.rbf_shape / 300.0 * canonical.body_length();
        let kernel = Kernel::named(&self.kernel, s).ok_or_else(|| {
            anyhow::anyhow!(
                "--kernel {}: unknown; use one of {}",
                self.kernel,
                crate::rbf::KERNEL_NAMES.join(", ")
            )
        })?;
        Ok(SkinOptions {
            kernel,
            affine: !self.no_affine,
            include_markers: self.include_markers,
            smoothing: self.smoothing,
        })
    }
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
    /// The canonical model (default: canonical/horse.glb here, else the
    /// built-in horse).
    #[arg(long)]
    pub canonical: Option<PathBuf>,
    /// Directory for markers.csv, tape.csv and truth.glb.
    #[arg(long)]
    pub out: PathBuf,
    /// Stand the horse in a posture: a name (head-left, head-right, head-up, head-down,
    /// grazing, fore-forward, fore-back, resting-hind, weight-shift, barn, knee-flexed,
    /// hock-flexed), walk:PHASE (0 to 1), random (drawn from the seed), or
    /// segment:flex|yaw|roll=degrees,… Its skin is then built anew from the posed
    /// components, and pose.json records the turns and the true joint angles.
    #[arg(long)]
    pub pose: Option<String>,
    /// The spec the canonical was built from, for a posed target's skin (default:
    /// canonical/horse).
    #[arg(long)]
    pub spec: Option<PathBuf>,
}

/// Morphs `canonical` to the input of `a` (markers or tape) with the skin interpolants
/// `rbf` (built in `skin_setup_ms`), and reports on the fit: what `canter morph` does,
/// minus the files.
pub fn morph_and_report(
    a: &MorphArgs,
    canonical: &Canonical,
    rbf: &SkinRbf,
    skin_setup_ms: f64,
) -> anyhow::Result<report::MorphRun> {
    if let Some(file) = &a.markers {
        let set = input::load_markers(file)?;
        let mut pts: Vec<_> = set.iter().map(|(_, p)| p).collect();
        if a.mirror {
            pts = crate::morph::set_shape::mirror(&pts);
        }
        if a.swap_sides {
            pts = crate::morph::set_shape::swap_sides(&pts);
        }
        report::morph_input(
            canonical,
            rbf,
            &report::Input::Markers(pts),
            &file.display().to_string(),
            skin_setup_ms,
        )
        .with_context(|| format!("cannot morph to {}", file.display()))
    } else if let Some(file) = &a.tape {
        let sheet = input::load_tape(file)?;
        let values: Vec<Option<f64>> = sheet.iter().map(|(_, v)| v).collect();
        report::morph_input(
            canonical,
            rbf,
            &report::Input::Tape(values),
            &file.display().to_string(),
            skin_setup_ms,
        )
        .with_context(|| format!("cannot morph to {}", file.display()))
    } else {
        anyhow::bail!("give --markers FILE or --tape FILE");
    }
}

/// Runs `canter morph`.
pub fn run_morph(a: &MorphArgs, out: &mut dyn Write) -> anyhow::Result<()> {
    paths::refuse_stdout(&a.out)?;
    let started = std::time::Instant::now();
    let canonical = paths::canonical_model(a.canonical.as_deref()).load_model()?;
    let t = std::time::Instant::now();
    let rbf = SkinRbf::new(&canonical, a.skin_options(&canonical)?)
        .context("cannot build the skin interpolants")?;
    let setup = t.elapsed().as_secs_f64() * 1e3;
    let report::MorphRun {
        morph: m,
        mut report,
    } = morph_and_report(a, &canonical, &rbf, setup)?;
    report.measure_components(&m.model);
    if let Some(t) = &a.truth {
        report.truth = report::compare_to_truth(&m.model, &paths::load_model(t)?, &canonical);
    }
    let t = std::time::Instant::now();
    let rest = crate::morph::rest::rest_state(&canonical, &rbf, &m)
        .context("cannot stand the morphed horse in the canonical's posture")?;
    report.timings_ms.rest = t.elapsed().as_secs_f64() * 1e3;
    let morphed = crate::glb::write(&m.model)?;
    let rest = crate::glb::write(&rest)?;
    report.timings_ms.total = started.elapsed().as_secs_f64() * 1e3;
    let json = serde_json::to_string_pretty(&report)?;
    let text = report.text();
    paths::write_set(&[
        (&a.out.join("morphed.glb"), &morphed),
        (&a.out.join("rest.glb"), &rest),
        (&a.out.join("report.json"), json.as_bytes()),
        (&a.out.join("report.txt"), text.as_bytes()),
    ])?;
    if a.json {
        writeln!(out, "{json}")?;
    } else {
        print_summary(&report, &a.out, out)?;
    }
    Ok(())
}

/// The short summary `canter morph` prints; `canter report DIR` prints the whole table.
pub fn print_summary(r: &MorphReport, dir: &Path, out: &mut dyn Write) -> anyhow::Result<()> {
    let text = r.text();
    // The summary lines, then the flagged rows only.
    for line in text.lines().take_while(|l| !l.is_empty()) {
        writeln!(out, "{line}")?;
    }
    for line in text.lines().filter(|l| l.starts_with('!')) {
        writeln!(out, "{line}")?;
    }
    writeln!(
        out,
        "wrote {} (as measured), rest.glb (standing as the canonical stands), report.json and report.txt (canter report {} for the table)",
        dir.join("morphed.glb").display(),
        dir.display()
    )?;
    Ok(())
}

/// `canter report`.
#[derive(clap::Args, Debug)]
pub struct ReportArgs {
    /// A directory written by `canter morph` (its report.json).
    pub dir: PathBuf,
    /// Print the report as JSON.
    #[arg(long)]
    pub json: bool,
}

/// Runs `canter report DIR`.
pub fn run_report(a: &ReportArgs, out: &mut dyn Write) -> anyhow::Result<()> {
    let file = a.dir.join("report.json");
    let bytes = crate::bounded::read(&file, crate::bounded::REPORT)
        .with_context(|| format!("cannot read {}", file.display()))?;
    let r: MorphReport = serde_json::from_slice::<serde_json::Value>(&bytes)
        .map_err(anyhow::Error::from)
        .and_then(|v| {
            crate::report::check_numbers(&v).map_err(anyhow::Error::msg)?;
            Ok(serde_json::from_value(v)?)
        })
        .with_context(|| format!("{} is not a canter morph report", file.display()))?;
    if a.json {
        writeln!(out, "{}", serde_json::to_string_pretty(&r)?)?;
    } else {
        write!(out, "{}", r.text())?;
    }
    Ok(())
}

/// Runs `canter synth`.
pub fn run_synth(a: &SynthArgs, out: &mut dyn Write) -> anyhow::Result<()> {
    paths::refuse_stdout(&a.out)?;
    let preset: crate::synth::Preset = a
        .preset
        .parse()
        .map_err(anyhow::Error::msg)
        .context("--preset")?;
    anyhow::ensure!(
        a.scale.is_finite() && (0.02..=5.0).contains(&a.scale),
        "--scale {}: give a model scale from 0.02 (1:50) to 5",
        a.scale
    );
    anyhow::ensure!(
        a.noise_mm.is_finite() && (0.0..=500.0).contains(&a.noise_mm),
        "--noise-mm {}: give 0 to 500 mm",
        a.noise_mm
    );
    let canonical = paths::canonical_model(a.canonical.as_deref()).load_model()?;
    let options = crate::synth::SynthOptions {
        preset,
        seed: a.seed,
        noise: a.noise_mm * 1e-3 * a.scale,
        scale: a.scale,
    };
    let posture = match a.pose.as_deref() {
        None => None,
        Some("random") => Some(crate::synth::posture::Posture::random(
            &mut crate::synth::Rng::new(a.seed.wrapping_mul(31).wrapping_add(17)),
        )),
        Some(name) => Some(
            crate::synth::posture::Posture::named(name, &canonical)
                .map_err(anyhow::Error::msg)
                .context("--pose")?,
        ),
    };
    let s = match &posture {
        None => crate::synth::synth(&canonical, &options),
        Some(posture) => {
            let spec_source = paths::canonical_spec(a.spec.as_deref());
            let spec = spec_source.load_spec()?;
            let resolved = spec.resolve()?;
            let source = crate::synth::SkinSource::new(&resolved, &spec.creature.skin);
            crate::synth::synth_posed(&canonical, source, &options, posture)
                .map_err(anyhow::Error::msg)
                .with_context(|| format!("spec {}", spec_source.describe()))?
        }
    };
    let pose = match &posture {
        Some(posture) => Some(serde_json::to_string_pretty(&serde_json::json!({
            "posture": posture,
            "joints": crate::morph::posture::joint_angles(&s.truth, &canonical),
        }))?),
        None => None,
    };
    let mut set = input::MarkerSet::new();
    for (info, p) in crate::protocol::markers().iter().zip(&s.markers) {
        set.set(&info.id, Some(*p))?;
    }
    let mut sheet = input::TapeSheet::new();
    for (info, v) in crate::protocol::tape()
        .iter()
        .zip(crate::measure::tape(&s.truth))
    {
        sheet.set(&info.id, v)?;
    }
    let (markers, tape) = (set.to_csv(Unit::Mm), sheet.to_csv(Unit::Cm));
    let truth = crate::glb::write(&s.truth)?;
    let pose_file = a.out.join("pose.json");
    let mut files: Vec<(&Path, &[u8])> = Vec::new();
    if let Some(p) = &pose {
        files.push((&pose_file, p.as_bytes()));
    }
    let (m_file, t_file, g_file) = (
        a.out.join("markers.csv"),
        a.out.join("tape.csv"),
        a.out.join("truth.glb"),
    );
    files.extend([
        (m_file.as_path(), markers.as_bytes()),
        (t_file.as_path(), tape.as_bytes()),
        (g_file.as_path(), truth.as_slice()),
    ]);
    paths::write_set(&files)?;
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
