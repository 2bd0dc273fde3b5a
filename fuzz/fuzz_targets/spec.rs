//! Fuzz target for the creature spec: one of the horse's seven files replaced by the
//! input (the first byte picks which), then parsed, range-checked and resolved. Any text
//! must give a spec or an error, never a panic or an allocation past the build's budget.
//! Run: `fuzz/run spec 600`.
#![no_main]

use canter::bundled::SPEC_FILES;
use canter::spec::Spec;
use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    let Some((&pick, rest)) = data.split_first() else {
        return;
    };
    let Ok(text) = std::str::from_utf8(rest) else {
        return;
    };
    let which = usize::from(pick) % SPEC_FILES.len();
    let sources = SPEC_FILES
        .iter()
        .enumerate()
        .map(|(k, (name, t))| {
            let t = if k == which { text } else { t };
            (name.to_string(), t.to_string())
        })
        .collect();
    if let Ok(spec) = Spec::parse(Path::new("spec"), sources) {
        let _ = spec.resolve();
    }
});
