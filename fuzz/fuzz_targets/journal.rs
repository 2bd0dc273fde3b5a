//! Fuzz target for resuming a capture: a journal's text is read into lines and folded into
//! a session, checking every entry; whatever the bytes, neither panics, the lines point at
//! their own text, and the session holds only entries that pass their check.
//! Run: `fuzz/run journal 600`.
#![no_main]

use canter::capture::journal::parse;
use canter::capture::session::{Mode, Session};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let lines = parse(text);
    for l in &lines {
        assert_eq!(&text[l.offset..l.offset + l.raw.len()], l.raw);
    }
    for mode in [Mode::Markers, Mode::Tape] {
        let r = Session::resume(mode, &lines);
        assert!(r.used <= lines.len());
        assert_eq!(r.refused.is_some(), r.used < lines.len());
        for p in r.session.points.iter().flatten() {
            assert!(p.is_finite());
        }
    }
});
