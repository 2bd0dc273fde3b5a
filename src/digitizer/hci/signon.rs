//! Session start and end: the `IMMC` auto-baud handshake, `BEGIN` and END_SESSION
//! (microscribe-hci.md §1.4, §1.5, §6 pitfalls 2, 5 and 6).

use super::{HciError, MAX_STRING, PRODUCT_ID, Request, check_echo};

/// One sign-on attempt: 0xC5 (closes a session left open, §6 pitfall 5) then `IMMC` (§1.4
/// step 2). The host repeats it every 15 ms for up to 3 s, feeding replies to one
/// [`SignOnMatcher`]. It does not implement [`Request`]: its reply is not framed per attempt
/// but found by a matcher that persists across attempts.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SignOn;

impl SignOn {
    /// The bytes of one attempt: `C5 49 4D 4D 43`.
    pub const BYTES: [u8; 5] = [0xC5, b'I', b'M', b'M', b'C'];

    /// The bytes to write for one attempt.
    pub fn encode(&self) -> Vec<u8> {
        Self::BYTES.to_vec()
    }
}

/// Looks for the `IMMC` echo in a byte stream. Its state carries across reads and retries, so
/// an echo split by a slow USB adapter is still found (§1.4 step 2, §6 pitfall 2).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SignOnMatcher {
    matched: usize,
}

impl SignOnMatcher {
    const WORD: [u8; 4] = *b"IMMC";

    /// A matcher that has seen nothing.
    pub fn new() -> Self {
        Self::default()
    }

    /// Feeds received bytes; true once a whole `IMMC` has been seen. A mismatch resets the
    /// match, as the SDK's matcher does.
    pub fn push(&mut self, bytes: &[u8]) -> bool {
        for &b in bytes {
            if self.matched == Self::WORD.len() {
                return true;
            }
            if b == Self::WORD[self.matched] {
                self.matched += 1;
            } else {
                self.matched = usize::from(b == Self::WORD[0]);
            }
        }
        self.matched == Self::WORD.len()
    }

    /// True once `IMMC` has been seen.
    pub fn found(&self) -> bool {
        self.matched == Self::WORD.len()
    }
}

/// `BEGIN`, sent exactly once after a successful sign-on and a flush (§1.4 step 4); the arm
/// answers its product id, NUL-terminated (step 5). Decoding refuses anything but `MSCR`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Begin;

impl Begin {
    /// Strips `IMMC` echoes that arrived after the flush (late USB adapters, §6 pitfall 2).
    fn strip_late_echoes(mut reply: &[u8]) -> &[u8] {
        while let Some(rest) = reply.strip_prefix(b"IMMC") {
            reply = rest;
        }
        reply
    }
}

impl Request for Begin {
    type Response = String;

    fn command(&self) -> u8 {
        b'B'
    }

    fn encode(&self) -> Vec<u8> {
        b"BEGIN".to_vec()
    }

    fn echo(&self) -> Option<u8> {
        None
    }

    fn reply_len(&self, reply: &[u8]) -> Result<Option<usize>, HciError> {
        let echoes = reply.len() - Self::strip_late_echoes(reply).len();
        let body = &reply[echoes..];
        match body.iter().position(|&b| b == 0) {
            Some(nul) => Ok(Some(echoes + nul + 1)),
            None if body.len() >= MAX_STRING => Err(HciError::BadString {
                command: self.command(),
                offset: echoes + MAX_STRING - 1,
                byte: body[MAX_STRING - 1],
            }),
            None => Ok(None),
        }
    }

    fn decode(&self, reply: &[u8]) -> Result<String, HciError> {
        let echoes = reply.len() - Self::strip_late_echoes(reply).len();
        let id = super::identity::decode_string(self.command(), &reply[echoes..], echoes)?;
        if id == PRODUCT_ID {
            Ok(id)
        } else {
            Err(HciError::WrongProduct { got: id })
        }
    }
}

/// END_SESSION, 0xC5: the arm echoes it and returns to auto-baud (§1.5).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct EndSession;

impl Request for EndSession {
    type Response = ();

    fn command(&self) -> u8 {
        0xC5
    }

    fn reply_len(&self, _reply: &[u8]) -> Result<Option<usize>, HciError> {
        Ok(Some(1))
    }

    fn decode(&self, reply: &[u8]) -> Result<(), HciError> {
        check_echo(reply, 0xC5)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::digitizer::hci::find_reply;

    #[test]
    fn matcher_keeps_state_across_pushes() {
        let mut m = SignOnMatcher::new();
        assert!(!m.push(b"xxIM"));
        assert!(!m.push(b"M"));
        assert!(m.push(b"CIMMC"));
        assert!(m.found());
    }

    #[test]
    fn matcher_resets_on_mismatch_but_restarts_on_i() {
        let mut m = SignOnMatcher::new();
        assert!(!m.push(b"IMXIMM"));
        assert!(m.push(b"C"));
        let mut m = SignOnMatcher::new();
        assert!(!m.push(b"IMIMC"));
    }

    #[test]
    fn begin_accepts_mscr_after_late_echoes() {
        let buf = b"IMMCIMMCMSCR\0rest";
        let span = find_reply(&Begin, buf).unwrap().unwrap();
        assert_eq!(span.len, 13);
        assert_eq!(Begin.decode(&buf[..span.len]).unwrap(), "MSCR");
    }

    #[test]
    fn begin_refuses_other_products() {
        let err = Begin.decode(b"PROB\0").unwrap_err();
        assert_eq!(err, HciError::WrongProduct { got: "PROB".into() });
    }

    #[test]
    fn begin_waits_for_nul_then_gives_up_at_32() {
        assert_eq!(Begin.reply_len(b"MSC").unwrap(), None);
        assert!(Begin.reply_len(&[b'A'; 40]).is_err());
    }
}
