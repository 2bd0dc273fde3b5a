//! A finished session's files, made in memory so the caller writes them as one set: the
//! points (markers.csv or tape.csv), the model as measured and standing square, the
//! report, and three renders.

use super::session::{Mode, Session};
use crate::model::Canonical;
use crate::morph::skin::SkinRbf;
use crate::report::MorphRun;

/// The files of a session's outputs, paths relative to the session directory.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SessionOutputs {
    /// (relative path, bytes), in the order they are listed to the operator.
    pub files: Vec<(String, Vec<u8>)>,
}

impl SessionOutputs {
    /// The relative paths, comma-separated, for the status line.
    pub fn names(&self) -> String {
        let mut top: Vec<&str> = self
            .files
            .iter()
            .map(|(p, _)| p.split('/').next().unwrap_or(p))
            .collect();
        top.dedup();
        top.join(", ")
    }
}

/// The outputs of `session` from its final morph `run` (made by
/// [`crate::report::morph_input`] with `rbf`), renders captioned `caption`.
pub fn session_outputs(
    canonical: &Canonical,
    rbf: &SkinRbf,
    session: &Session,
    run: &MorphRun,
    caption: &str,
) -> anyhow::Result<SessionOutputs> {
    use anyhow::Context;
    let mut files = Vec::new();
    match session.mode {
        Mode::Markers => {
            let mut set = crate::input::MarkerSet::new();
            for (id, p) in session.ids.iter().zip(&session.points) {
                set.set(id, p.map(|p| p * 1e-3))?;
            }
            files.push((
                "markers.csv".to_string(),
                set.to_csv(crate::input::Unit::Mm).into_bytes(),
            ));
        }
        Mode::Tape => {
            let mut sheet = crate::input::TapeSheet::new();
            for (id, v) in session.ids.iter().zip(&session.values) {
                sheet.set(id, *v)?;
            }
            files.push((
                "tape.csv".to_string(),
                sheet.to_csv(crate::input::Unit::Cm).into_bytes(),
            ));
        }
    }
    let rest = crate::morph::rest::rest_state(canonical, rbf, &run.morph)
        .context("cannot stand the morphed horse in the canonical's posture")?;
    files.push(("morphed.glb".into(), crate::glb::write(&run.morph.model)?));
    files.push(("rest.glb".into(), crate::glb::write(&rest)?));
    let mut report = run.report.clone();
    report.measure_components(&run.morph.model);
    let t = &report.timings_ms;
    report.timings_ms.total = t.components + t.skin + t.settle + t.report;
    files.push((
        "report.json".into(),
        serde_json::to_string_pretty(&report)?.into_bytes(),
    ));
    files.push(("report.txt".into(), report.text().into_bytes()));
    use crate::render::{RenderOptions, View};
    use crate::scene::Layer;
    for (name, view, layers) in [
        ("skin-side", View::Side, vec![Layer::Skin, Layer::Markers]),
        ("skin-three-quarter", View::ThreeQuarter, vec![Layer::Skin]),
        (
            "components-side",
            View::Side,
            vec![Layer::Bones, Layer::Muscles, Layer::Tissue],
        ),
    ] {
        let opts = RenderOptions {
            view,
            caption: Some(format!("{caption}: {name}")),
            ..Default::default()
        };
        let png = crate::render::render(&crate::scene::scene(&run.morph.model, &layers), &opts)
            .to_png()?;
        files.push((format!("renders/{name}.png"), png));
    }
    Ok(SessionOutputs { files })
}
