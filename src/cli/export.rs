//! `canter export`: a model for other tools (glTF with every layer, OBJ, CSV).

use super::paths;
use anyhow::Context;
use clap::Args;
use std::io::Write;
use std::path::PathBuf;

/// `canter export`.
#[derive(Args, Debug)]
pub struct ExportArgs {
    /// The model, a GLB written by canter.
    pub model: PathBuf,
    /// obj (skin and components as groups), gltf (GLB with every layer) or csv (markers
    /// and joint centres).
    #[arg(long)]
    pub format: String,
    /// The file to write; `-` for standard output.
    #[arg(long)]
    pub out: PathBuf,
    /// gltf only: the layers the file carries, `all` or a comma-separated list of skin,
    /// bones, muscles, tissue and markers (the skin always). canter reads back only files
    /// with every layer.
    #[arg(long, default_value = "all")]
    pub layers: String,
}

/// The export formats, as `--format` spells them.
const FORMATS: [&str; 3] = ["obj", "gltf", "csv"];

/// Runs `canter export`.
pub fn run(args: &ExportArgs, out: &mut dyn Write) -> anyhow::Result<()> {
    let format = args.format.as_str();
    if !FORMATS.contains(&format) {
        anyhow::bail!(
            "unknown export format `{format}`: expected one of {}",
            FORMATS.join(", ")
        );
    }
    let layers = crate::glb::Layers::parse(&args.layers)
        .map_err(|e| anyhow::anyhow!("--layers {}: {e}", args.layers))?;
    if format != "gltf" && layers != crate::glb::Layers::ALL {
        anyhow::bail!("--layers is for --format gltf; {format} carries every layer");
    }
    let model = paths::load_model(&args.model)?;
    let components = format!(
        "{} skin vertices, {} bones, {} muscles, {} tissues",
        model.skin.mesh.positions.len(),
        model.bones.len(),
        model.muscles.len(),
        model.tissues.len()
    );
    let (bytes, summary) = match format {
        "gltf" => (
            crate::export::gltf::glb(&model, None, layers)
                .with_context(|| format!("cannot encode {}", args.out.display()))?,
            components,
        ),
        "obj" => (
            crate::export::obj::write_obj(&model).into_bytes(),
            components,
        ),
        _ => (
            crate::export::table::write_csv(&model)
                .with_context(|| format!("cannot write {}", args.out.display()))?,
            format!(
                "{} markers, {} joint centres",
                model.markers.len(),
                model.segments.len()
            ),
        ),
    };
    if args.out == std::path::Path::new("-") {
        use std::io::IsTerminal;
        anyhow::ensure!(
            format != "gltf" || !std::io::stdout().is_terminal(),
            "--out -: a GLB is binary; redirect standard output to a file or a pipe"
        );
        out.write_all(&bytes)?;
        out.flush()?;
        eprintln!("wrote standard output: {summary}");
    } else {
        paths::write_atomic(&args.out, &bytes)?;
        writeln!(out, "wrote {}: {summary}", args.out.display())?;
    }
    Ok(())
}
