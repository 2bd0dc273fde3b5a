//! Fuzz target for the digitizer's byte parsers: the HCI packet reader, the MUS and FASTRAK
//! ASCII readers and the session-log parser. Any input must neither panic nor loop, and the
//! packet reader must find a valid packet appended after the input.
//! Run: `fuzz/run parsers 600`.
#![no_main]

use canter::digitizer::LengthUnit;
use canter::digitizer::ascii::{FastrakReader, MusReader};
use canter::digitizer::hci::{Packet, PacketReader, reference::PACKET_3DX};
use canter::digitizer::session_log::SessionLog;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let mut r = PacketReader::new();
    r.push(data);
    r.push(&PACKET_3DX);
    let mut last = None;
    while let Some(item) = r.next() {
        last = Some(item);
    }
    let want = Packet::decode(&PACKET_3DX).ok();
    assert_eq!(last.and_then(Result::ok), want, "valid packet after garbage not found");

    let mut mus = MusReader::new(LengthUnit::Mm);
    let mut ftk = FastrakReader::new();
    for chunk in data.chunks(7) {
        mus.push(chunk);
        ftk.push(chunk);
        while mus.next().is_some() {}
        while ftk.next().is_some() {}
    }
    mus.finish();
    while mus.next().is_some() {}

    if let Ok(text) = std::str::from_utf8(data) {
        let _ = SessionLog::parse(text);
    }
});
