//! The Immersion HCI codec: bytes in, typed requests and replies out.
//!
//! This is the pure half of the MicroScribe host (microscribe-hci.md §2): no serial port, no
//! clock, no threads. Each command is one type implementing [`Request`] (its command byte, how
//! it encodes, how long its reply is, how the reply decodes). The data-packet stream is read by
//! [`PacketReader`], which resynchronises on the header byte (§2.2, §6 pitfall 4) and never
//! treats "need more bytes" as an error. [`SignOnMatcher`] finds the `IMMC` echo across
//! reads (§1.4). [`crate::digitizer::serial::Host`] drives these over a transport.

mod config;
mod data;
mod identity;
mod signon;

pub use config::{ArmParams, GetExtParams, GetMaxes, GetParams, InsertMarker, Maxes, ReportMotion};
pub use data::{DataRequest, Packet, PacketReader};
pub use identity::{
    GetComment, GetModelName, GetParamFormat, GetProductId, GetProductName, GetSerialNumber,
    GetVersion, IdentityString,
};
pub use signon::{Begin, EndSession, SignOn, SignOnMatcher};

/// The product id a MicroScribe answers to `BEGIN` and 0xC9 (§1.4 step 5, §2.4).
pub const PRODUCT_ID: &str = "MSCR";
/// The only parameter format canter (and the SDK) decodes (§2.4 0xCD, §3.1).
pub const PARAM_FORMAT: &str = "Format DH0.5";
/// Longest identity string including its NUL (§2.4, MAX_STRING_SIZE).
pub const MAX_STRING: usize = 32;
/// Commands behind the serial-number password; canter never sends them (§2.4).
pub const PASSWORD_PROTECTED: [u8; 4] = [0xC3, 0xC7, 0xD0, 0xD1];

/// What can go wrong decoding HCI bytes. Offsets are counted from the first byte of the reply
/// (for [`Request::decode`]) or from the first byte pushed (for [`PacketReader`]).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum HciError {
    /// Bytes that cannot start a packet were skipped. Line noise or a reply to an earlier
    /// request; the reader carries on at the next header byte.
    #[error("skipped {len} byte(s) at offset {offset}: expected a packet header (a byte >= 0x80{})",
        match .expected { Some(h) => format!(", 0x{h:02X}"), None => String::new() })]
    Garbage {
        /// Stream offset of the first skipped byte.
        offset: u64,
        /// How many bytes were skipped.
        len: usize,
        /// The header the reader was waiting for, if it expects one in particular.
        expected: Option<u8>,
    },
    /// A byte with its top bit set arrived inside a packet, so the packet was cut short
    /// (dropped bytes). The reader restarts at that byte (§6 pitfall 4).
    #[error(
        "packet 0x{header:02X} at offset {offset} cut short after {got} of {expected} bytes by \
         byte 0x{byte:02X}: expected 7-bit data"
    )]
    Truncated {
        /// Stream offset of the packet's header.
        offset: u64,
        /// The header byte.
        header: u8,
        /// Bytes the packet should have had.
        expected: usize,
        /// Bytes it had when the intruding header arrived.
        got: usize,
        /// The intruding byte.
        byte: u8,
    },
    /// The reply did not start with the expected echo of the command byte.
    #[error("reply byte 0x{got:02X} at offset {offset}: expected echo 0x{expected:02X}")]
    BadEcho {
        /// Offset within the reply.
        offset: usize,
        /// The echo byte required.
        expected: u8,
        /// The byte found.
        got: u8,
    },
    /// A length byte or fixed-size reply had the wrong size.
    #[error("command 0x{command:02X}: length {got} at offset {offset}, expected {expected}")]
    BadLength {
        /// The command whose reply it was.
        command: u8,
        /// Offset within the reply.
        offset: usize,
        /// The length required.
        expected: usize,
        /// The length found.
        got: usize,
    },
    /// An identity string ran past 32 bytes without its NUL, or held non-ASCII bytes.
    #[error(
        "command 0x{command:02X}: bad string byte 0x{byte:02X} at offset {offset}: expected \
             printable ASCII or NUL within {MAX_STRING} bytes"
    )]
    BadString {
        /// The command whose reply it was.
        command: u8,
        /// Offset within the reply.
        offset: usize,
        /// The offending byte.
        byte: u8,
    },
    /// The device is not a MicroScribe: another Immersion product answered. canter refuses it
    /// rather than guess its packet layout (§2.1 warning). How to fix: use a MicroScribe arm.
    #[error("device answered product id {got:?}: expected {PRODUCT_ID:?} (a MicroScribe)")]
    WrongProduct {
        /// The id received.
        got: String,
    },
    /// The calibration block holds no arm: every one of its 18 words the same (0xFFFF from
    /// a floating line or an erased memory, 0x0000 from a dead one). How to fix: check the
    /// cable and power, then sign on again; an arm that keeps sending it needs service.
    #[error(
        "command 0x{command:02X}: every calibration word is 0x{word:04X}: no arm's calibration (a line fault or an erased arm?)"
    )]
    BlankParams {
        /// The command whose reply it was.
        command: u8,
        /// The word repeated.
        word: u16,
    },
    /// The arm reports a parameter format canter cannot decode (§7). How to fix: none in the
    /// field; report the format string so a decoder can be added.
    #[error("device reports parameter format {got:?}: expected {PARAM_FORMAT:?}")]
    UnknownFormat {
        /// The format string received.
        got: String,
    },
    /// A request would have sent a password-protected command (§2.4). This is a bug in the
    /// caller, never something the device did.
    #[error("refusing to send password-protected command 0x{command:02X}")]
    Forbidden {
        /// The command byte refused.
        command: u8,
    },
    /// `BEGIN` was about to be sent inside a session, where `B` is HOME and `E` is END
    /// (§6 pitfall 6). A bug in the caller; sign on again (0xC5 first) instead.
    #[error("refusing to send BEGIN inside a session (B = HOME, E = END)")]
    BeginInSession,
    /// A data request asked for a field layout canter cannot decode (bit 4 set, or a
    /// configuration byte passed as a data request).
    #[error(
        "command byte 0x{command:02X} is not a standard data request (expected bit 6 and bit 4 clear)"
    )]
    NotDataRequest {
        /// The byte given.
        command: u8,
    },
}

/// One HCI command and its reply (probe-rs's cmsisdap `Request`): the host writes
/// [`Request::encode`], skips input up to [`Request::echo`], asks [`Request::reply_len`] until
/// the reply is complete and then calls [`Request::decode`].
pub trait Request {
    /// The decoded reply.
    type Response;

    /// The command byte (§2.1, §2.4).
    fn command(&self) -> u8;

    /// Every byte to write, command byte first.
    fn encode(&self) -> Vec<u8> {
        vec![self.command()]
    }

    /// The byte that opens the reply: the command echoed with bit 7 set (§2.4), or `None`
    /// when the reply has no echo (BEGIN answers with the product id directly, §1.4).
    fn echo(&self) -> Option<u8> {
        Some(self.command() | 0x80)
    }

    /// The full length of the reply at the start of `reply` (which begins at the echo), or
    /// `Ok(None)` while more bytes are needed. Configuration data may have bit 7 set (§2.4),
    /// so replies are framed by length, never by MSB.
    fn reply_len(&self, reply: &[u8]) -> Result<Option<usize>, HciError>;

    /// Decodes a complete reply (exactly `reply_len` bytes, starting at the echo).
    fn decode(&self, reply: &[u8]) -> Result<Self::Response, HciError>;
}

/// Where a complete reply sits in a receive buffer: `skipped` bytes of noise, then `len`
/// bytes of reply.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ReplySpan {
    /// Bytes before the echo (noise, stale replies).
    pub skipped: usize,
    /// Length of the reply itself.
    pub len: usize,
}

/// Finds the reply to `req` in `buf`: skips to the echo byte (§2.4: "discards every byte until
/// it sees the echo") and frames it. `Ok(None)` means wait for more bytes.
pub fn find_reply<R: Request + ?Sized>(req: &R, buf: &[u8]) -> Result<Option<ReplySpan>, HciError> {
    let skipped = match req.echo() {
        Some(echo) => match buf.iter().position(|&b| b == echo) {
            Some(i) => i,
            None => return Ok(None),
        },
        None => 0,
    };
    Ok(req
        .reply_len(&buf[skipped..])?
        .map(|len| ReplySpan { skipped, len }))
}

/// Checks that `reply` opens with `echo`.
fn check_echo(reply: &[u8], echo: u8) -> Result<(), HciError> {
    match reply.first() {
        Some(&b) if b == echo => Ok(()),
        Some(&b) => Err(HciError::BadEcho {
            offset: 0,
            expected: echo,
            got: b,
        }),
        None => Err(HciError::BadLength {
            command: echo,
            offset: 0,
            expected: 1,
            got: 0,
        }),
    }
}

/// Reads a big-endian u16 at `at`.
fn be_u16(bytes: &[u8], at: usize) -> u16 {
    u16::from_be_bytes([bytes[at], bytes[at + 1]])
}

pub mod reference {
    //! Real bytes and strings from a MicroScribe 3DX, serial 40937 (microscribe-hci.md §2.2,
    //! §2.4, §3.1, §3.2; source CAP `emulator.txt`). The emulator's default calibration and the
    //! codec's test fixtures.

    /// GET_PROD_NAME of the real 3DX (§2.4).
    pub const PRODUCT_NAME: &str = "MicroScribe3D";
    /// GET_MODEL_NAME of the real 3DX (§2.4).
    pub const MODEL: &str = "DX";
    /// GET_SERNUM of the real 3DX (§2.4).
    pub const SERIAL: &str = "40937";
    /// GET_COMMENT of the real 3DX: it has β, so GET_EXT_PARAMS is needed (§6 pitfall 7).
    pub const COMMENT: &str = "Standard+Beta";
    /// GET_VERSION of the real 3DX (§2.4).
    pub const VERSION: &str = "HCI 2.0";

    /// GET_PARAMS reply after the echo 0xC0: length byte then 18 int16 (§3.1).
    pub const PARAMS_3DX: [u8; 37] = [
        0x24, 0x00, 0x00, 0x3F, 0xF5, 0xFF, 0xF9, 0x3F, 0xE5, 0xC0, 0x02, 0xC0, 0x0C, 0x00, 0x00,
        0x03, 0xC0, 0x28, 0x10, 0x02, 0x15, 0xFE, 0x6F, 0x01, 0x8F, 0x20, 0x6C, 0xFC, 0x92, 0xFF,
        0xFD, 0x24, 0x1C, 0x01, 0x40, 0xEB, 0x66,
    ];
    /// GET_EXT_PARAMS reply after the echo 0xD3 (§3.1).
    pub const EXT_PARAMS_3DX: [u8; 3] = [0x02, 0x00, 0x03];
    /// GET_MAXES reply after the echo 0xC6 (§3.2).
    pub const MAXES_3DX: [u8; 24] = [
        0x03, 0x3F, 0xFF, 0, 0, 0, 0, 0, 0, 0, 0, 0x00, 0x3F, 0xFF, 0x3F, 0xFF, 0x1F, 0xFF, 0x0F,
        0xFF, 0x0F, 0xFF, 0x00, 0x00,
    ];
    /// The reply to 0x03 captured at home (§2.2).
    pub const PACKET_3DX: [u8; 14] = [
        0x83, 0x00, 0x6C, 0x4F, 0x30, 0x5E, 0x35, 0x54, 0x20, 0x02, 0x18, 0x79, 0x41, 0x60,
    ];
}
