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
