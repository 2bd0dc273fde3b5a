//! The canonical horse, its spec and the demo's examples, built into the binary: every
//! default works from any folder and from an installed binary, with no checkout beside it.

use std::path::Path;

/// canonical/horse.glb as built from [`SPEC_FILES`] (a test holds the two in step).
pub const CANONICAL_GLB: &[u8] = include_bytes!("../canonical/horse.glb");

/// The horse's spec files (canonical/horse/), in the order of [`crate::spec::FILES`].
pub const SPEC_FILES: [(&str, &str); 7] = [
    (
        "creature.toml",
        include_str!("../canonical/horse/creature.toml"),
    ),
    (
        "skeleton.toml",
        include_str!("../canonical/horse/skeleton.toml"),
    ),
    (
        "muscles.toml",
        include_str!("../canonical/horse/muscles.toml"),
    ),
    (
        "tissue.toml",
        include_str!("../canonical/horse/tissue.toml"),
    ),
    (
        "markers.toml",
        include_str!("../canonical/horse/markers.toml"),
    ),
    ("zones.toml", include_str!("../canonical/horse/zones.toml")),
    ("morph.toml", include_str!("../canonical/horse/morph.toml")),
];

/// The demo's tape sheet of a pony (protocols/examples/pony-tape.csv).
pub const PONY_TAPE: &str = include_str!("../protocols/examples/pony-tape.csv");

/// The demo's recorded session: a 1:9 draft horse model digitized on an arm
/// (protocols/sessions/draft-1to9.log).
pub const DRAFT_SESSION: &str = include_str!("../protocols/sessions/draft-1to9.log");

/// The built-in canonical model.
pub fn canonical() -> Result<crate::model::Canonical, crate::glb::GlbError> {
    crate::glb::read(CANONICAL_GLB)
}

/// The built-in spec, its errors located under `canonical/horse`.
pub fn spec() -> Result<crate::spec::Spec, crate::spec::SpecError> {
    let sources = SPEC_FILES
        .iter()
        .map(|(f, t)| (f.to_string(), t.to_string()))
        .collect();
    crate::spec::Spec::parse(Path::new("canonical/horse"), sources)
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_built_in_spec_files_are_the_spec_files_in_order() {
        let names: Vec<&str> = super::SPEC_FILES.iter().map(|(f, _)| *f).collect();
        assert_eq!(names, crate::spec::FILES);
        let spec = super::spec().expect("built-in spec parses");
        assert_eq!(spec.creature.name, "horse");
    }

    #[test]
    fn the_built_in_canonical_loads() {
        let model = super::canonical().expect("built-in canonical loads");
        assert_eq!(model.markers.len(), 89);
    }
}
