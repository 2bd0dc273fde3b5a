//! Fuzz target for the marker and tape sheet readers: any text must parse or fail with an
//! error, never panic, and an error's message stays a few lines long however long the
//! input (errors quote at most a line).
//! Run: `fuzz/run sheets 600`.
#![no_main]

use canter::input::{parse_markers, parse_tape};
use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    for e in [
        parse_markers(text, Path::new("m.csv")).err(),
        parse_tape(text, Path::new("t.csv")).err(),
    ]
    .into_iter()
    .flatten()
    {
        let message = e.to_string();
        assert!(message.len() < 2000, "a {} byte message", message.len());
    }
    // With the header in place the rows themselves get exercised.
    let _ = parse_markers(&format!("id,x,y,z,unit\n{text}"), Path::new("m.csv"));
    let _ = parse_tape(&format!("id,value,unit\n{text}"), Path::new("t.csv"));
});
