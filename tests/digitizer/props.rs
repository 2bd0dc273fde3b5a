//! Property tests: the packet and ASCII parsers never panic on any bytes, still find a valid
//! item after garbage, and decode the same items however the bytes are chunked.

use canter::digitizer::LengthUnit;
use canter::digitizer::ascii::{FastrakReader, MusReader};
use canter::digitizer::hci::{Packet, PacketReader, reference::PACKET_3DX};
use proptest::prelude::*;

fn packets(chunks: &[&[u8]]) -> Vec<Result<Packet, String>> {
    let mut r = PacketReader::new();
    let mut out = Vec::new();
    for c in chunks {
        r.push(c);
        while let Some(item) = r.next() {
            out.push(item.map_err(|e| e.to_string()));
        }
    }
    out
}

fn mus(chunks: &[&[u8]]) -> Vec<String> {
    let mut r = MusReader::new(LengthUnit::Mm);
    let mut out = Vec::new();
    for c in chunks {
        r.push(c);
        while let Some(item) = r.next() {
            out.push(format!("{item:?}"));
        }
    }
    r.finish();
    while let Some(item) = r.next() {
        out.push(format!("{item:?}"));
    }
    out
}

fn fastrak(chunks: &[&[u8]]) -> Vec<String> {
    let mut r = FastrakReader::new();
    let mut out = Vec::new();
    for c in chunks {
        r.push(c);
        while let Some(item) = r.next() {
            out.push(format!("{item:?}"));
        }
    }
    out
}

/// Splits `bytes` at the given cut points.
fn split<'a>(bytes: &'a [u8], cuts: &[usize]) -> Vec<&'a [u8]> {
    let mut cuts: Vec<usize> = cuts.iter().map(|c| c % (bytes.len() + 1)).collect();
    cuts.sort_unstable();
    let mut out = Vec::new();
    let mut last = 0;
    for c in cuts {
        out.push(&bytes[last..c]);
        last = c;
    }
    out.push(&bytes[last..]);
    out
}

/// The same items whole, one byte at a time and in random chunks (style-anchors item 5).
fn same_every_way<T: PartialEq + std::fmt::Debug>(
    bytes: &[u8],
    cuts: &[usize],
    f: impl Fn(&[&[u8]]) -> T,
) {
    let whole = f(&[bytes]);
    let ones: Vec<&[u8]> = bytes.chunks(1).collect();
    assert_eq!(f(&ones), whole);
    assert_eq!(f(&split(bytes, cuts)), whole);
}

fn valid_packet() -> impl Strategy<Value = Packet> {
    (0u8..4, proptest::collection::vec(0u16..16384, 6)).prop_map(|(buttons, counts)| Packet {
        header: 0x83,
        buttons,
        timer: None,
        analog: vec![],
        counts,
    })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 400, ..ProptestConfig::default() })]

    #[test]
    fn packet_reader_never_panics_and_is_chunk_invariant(bytes in proptest::collection::vec(any::<u8>(), 0..400), cuts in proptest::collection::vec(any::<usize>(), 0..20)) {
        same_every_way(&bytes, &cuts, packets);
    }

    #[test]
    fn a_valid_packet_after_garbage_is_found(garbage in proptest::collection::vec(any::<u8>(), 0..200), p in valid_packet(), cuts in proptest::collection::vec(any::<usize>(), 0..10)) {
        let mut bytes = garbage.clone();
        bytes.extend(p.encode());
        let items = packets(&split(&bytes, &cuts));
        prop_assert_eq!(items.last().cloned(), Some(Ok(p)));
        same_every_way(&bytes, &cuts, packets);
    }

    #[test]
    fn the_real_packet_survives_interleaved_noise(noise in proptest::collection::vec(0u8..0x80, 0..30)) {
        let mut bytes = noise.clone();
        bytes.extend(PACKET_3DX);
        bytes.extend(&noise);
        bytes.extend(PACKET_3DX);
        let ok: Vec<Packet> = packets(&[&bytes]).into_iter().filter_map(Result::ok).collect();
        prop_assert_eq!(ok.len(), 2);
    }

    #[test]
    fn ascii_readers_never_panic_and_are_chunk_invariant(bytes in proptest::collection::vec(any::<u8>(), 0..600), cuts in proptest::collection::vec(any::<usize>(), 0..20)) {
        same_every_way(&bytes, &cuts, mus);
        same_every_way(&bytes, &cuts, fastrak);
    }

    #[test]
    fn a_valid_mus_line_after_garbage_is_found(garbage in proptest::collection::vec(any::<u8>(), 0..300), x in -1e4f64..1e4, y in -1e4f64..1e4, z in -1e4f64..1e4, cuts in proptest::collection::vec(any::<usize>(), 0..10)) {
        let mut bytes = garbage.clone();
        bytes.extend(format!("\n{x:.4},{y:.4}\t{z:.4}\r\n").bytes());
        let items = mus(&split(&bytes, &cuts));
        let last = items.last().cloned().unwrap_or_default();
        prop_assert!(last.starts_with("Ok(AsciiPoint"), "{}", last);
        same_every_way(&bytes, &cuts, mus);
    }

    #[test]
    fn a_valid_fastrak_record_after_garbage_is_found(garbage in proptest::collection::vec(any::<u8>(), 0..300), v in proptest::collection::vec(-999.0f64..999.0, 6)) {
        let mut bytes = garbage.clone();
        bytes.extend(b"\r\n01 ");
        for x in &v {
            bytes.extend(format!("{x:7.2}").bytes());
        }
        bytes.extend(b"\r\n");
        let items = fastrak(&[&bytes]);
        let last = items.last().cloned().unwrap_or_default();
        prop_assert!(last.starts_with("Ok(FastrakRecord"), "{}", last);
    }
}
