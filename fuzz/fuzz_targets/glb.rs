//! Fuzz target for the model reader: any bytes must load as a valid model or fail with an
//! error; a model that loads has passed validation (finite, in range, a tree).
//! Run: `fuzz/run glb 600`.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(m) = canter::glb::read(data) {
        assert_eq!(canter::model::validate(&m), Ok(()));
    }
});
