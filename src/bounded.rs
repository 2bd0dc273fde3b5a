//! Reading a file with a size cap, so a wrong path (`/dev/zero`, a video, a disk image) is a
//! clear error after a bounded read instead of memory exhausted. Each kind of file canter
//! reads has its cap here, well above the largest real one.

use std::io::Read;
use std::path::Path;

/// Marker and tape sheets (89 rows of a few numbers: a few kB).
pub const SHEET: u64 = 1 << 20;
/// One creature spec file (the horse's largest is 40 kB).
pub const SPEC_FILE: u64 = 4 << 20;
/// A model GLB (the canonical is 6 MB, a morph with its components 12 MB).
pub const MODEL: u64 = 256 << 20;
/// A morph report (report.json: tens of kB).
pub const REPORT: u64 = 16 << 20;
/// A capture journal (89 markers and 30 measurements, retaken many times: kB).
pub const JOURNAL: u64 = 16 << 20;
/// A recorded digitizer session log (a day of capture at full rate: tens of MB).
pub const SESSION_LOG: u64 = 256 << 20;
/// A text file of typed or streamed points.
pub const POINTS: u64 = 64 << 20;

/// Reads `path` whole if it holds at most `cap` bytes; larger is an error of kind
/// `InvalidData` that says so (read no further than `cap` + 1 bytes).
pub fn read(path: &Path, cap: u64) -> std::io::Result<Vec<u8>> {
    read_from(std::fs::File::open(path)?, cap)
}

/// [`read`] from an open reader (a file already locked, a pipe).
pub fn read_from(from: impl Read, cap: u64) -> std::io::Result<Vec<u8>> {
    let mut bytes = Vec::new();
    from.take(cap + 1).read_to_end(&mut bytes)?;
    if bytes.len() as u64 > cap {
        return Err(std::io::Error::new(
            std::io::ErrorKind::InvalidData,
            format!(
                "larger than {} (the most canter reads for this kind of file): is it the right file?",
                size(cap)
            ),
        ));
    }
    Ok(bytes)
}

/// [`read`] as UTF-8 text.
pub fn read_text(path: &Path, cap: u64) -> std::io::Result<String> {
    utf8(read(path, cap)?)
}

/// `bytes` as UTF-8 text, or an error of kind `InvalidData` naming the first bad byte.
pub fn utf8(bytes: Vec<u8>) -> std::io::Result<String> {
    String::from_utf8(bytes).map_err(|e| {
        std::io::Error::new(
            std::io::ErrorKind::InvalidData,
            format!(
                "not UTF-8 text (invalid byte at offset {})",
                e.utf8_error().valid_up_to()
            ),
        )
    })
}

/// `bytes` as a person reads a file size: `16 MB`, `512 kB`.
pub fn size(bytes: u64) -> String {
    if bytes >= 1 << 20 {
        format!("{} MB", bytes >> 20)
    } else {
        format!("{} kB", (bytes >> 10).max(1))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_endless_file_is_refused_after_a_bounded_read() {
        let e = read(Path::new("/dev/zero"), SHEET).expect_err("capped");
        assert_eq!(e.kind(), std::io::ErrorKind::InvalidData);
        assert!(e.to_string().contains("larger than 1 MB"), "{e}");
    }

    #[test]
    fn a_file_at_its_cap_is_read_whole() {
        let dir = tempfile::tempdir().expect("temp dir");
        let p = dir.path().join("f");
        std::fs::write(&p, vec![b'a'; 2048]).expect("write");
        assert_eq!(read(&p, 2048).expect("fits").len(), 2048);
        assert!(read(&p, 2047).is_err());
        assert_eq!(read_text(&p, 4096).expect("text").len(), 2048);
    }
}
