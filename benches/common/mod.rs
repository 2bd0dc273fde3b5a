//! What the morph and skin benchmarks share: the bundled canonical and the draft-preset
//! synthetic target they all run on (89 markers, 1 mm noise).

use canter::model::Canonical;
use canter::synth::{Preset, Synth, SynthOptions, synth};

/// The canonical horse and its synthetic draft target.
pub fn canonical_and_draft() -> (Canonical, Synth) {
    let bytes = std::fs::read(concat!(env!("CARGO_MANIFEST_DIR"), "/canonical/horse.glb"))
        .expect("artifact");
    let canonical = canter::glb::read(&bytes).expect("load");
    let s = synth(
        &canonical,
        &SynthOptions {
            preset: Preset::Draft,
            seed: 1,
            noise: 0.001,
            scale: 1.0,
        },
    );
    (canonical, s)
}

/// The riding preset mid-stride (`walk:0.35`, 1 mm noise), its skin built from its posed
/// components: a target whose morphed skin the bends squash.
#[allow(dead_code)]
pub fn walking(canonical: &Canonical) -> Synth {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let spec = canter::spec::Spec::load(&root.join("canonical/horse")).expect("spec");
    let resolved = spec.resolve().expect("spec");
    let source = canter::synth::SkinSource::new(&resolved, &spec.creature.skin);
    let posture = canter::synth::posture::Posture::named("walk:0.35", canonical).expect("pose");
    let o = SynthOptions {
        preset: Preset::Riding,
        seed: 3,
        noise: 0.001,
        scale: 1.0,
    };
    canter::synth::synth_posed(canonical, source, &o, &posture).expect("posed")
}
