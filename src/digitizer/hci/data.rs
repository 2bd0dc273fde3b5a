//! Data requests (bit 6 clear) and their packets, and the streaming [`PacketReader`]
//! (microscribe-hci.md §2.1, §2.2, §2.3, §6 pitfall 4).

use super::{HciError, Request};
use serde::{Deserialize, Serialize};

/// A standard data request: which fields the reply carries (§2.1 bit table).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct DataRequest {
    /// Bit 5: a 14-bit timestamp (~1.111 ms ticks).
    pub timer: bool,
    /// Analog channels: 0, 2, 4 or 8 (bits 3–2).
    pub analog: u8,
    /// Joint angles: 0, 5, 6 or 7 (bits 1–0: 00, 01, 11, 10).
    pub joints: u8,
}

impl DataRequest {
    /// 0x03: all six joints, no timer. The request canter polls with (§2.1, §3.2).
    pub const JOINTS: Self = Self {
        timer: false,
        analog: 0,
        joints: 6,
    };
    /// 0x23: timer and six joints.
    pub const TIMED_JOINTS: Self = Self {
        timer: true,
        analog: 0,
        joints: 6,
    };
    /// 0x00: buttons only, a cheap ping (§2.1).
    pub const BUTTONS: Self = Self {
        timer: false,
        analog: 0,
        joints: 0,
    };

    /// Decodes a command byte (bit 7 ignored). Bit 6 (configuration) and bit 4 (unused) are
    /// refused.
    pub fn from_byte(byte: u8) -> Result<Self, HciError> {
        if byte & 0x50 != 0 {
            return Err(HciError::NotDataRequest { command: byte });
        }
        let analog = [0, 2, 4, 8][usize::from((byte >> 2) & 3)];
        let joints = [0, 5, 7, 6][usize::from(byte & 3)];
        Ok(Self {
            timer: byte & 0x20 != 0,
            analog,
            joints,
        })
    }

    /// Total packet length including the header (§2.2: 1 + 1 + timer 2 + analog {0,3,5,9} +
    /// encoders {0,10,12,14}).
    pub fn packet_len(&self) -> usize {
        let analog = if self.analog == 0 {
            0
        } else {
            usize::from(self.analog) + 1
        };
        2 + if self.timer { 2 } else { 0 } + analog + 2 * usize::from(self.joints)
    }

    /// The header byte of its reply (command | 0x80).
    pub fn header(&self) -> u8 {
        self.command() | 0x80
    }
}

impl Request for DataRequest {
    type Response = Packet;

    fn command(&self) -> u8 {
        let analog = match self.analog {
            0 => 0,
            2 => 1,
            4 => 2,
            _ => 3,
        };
        let joints = match self.joints {
            0 => 0,
            5 => 1,
            7 => 2,
            _ => 3,
        };
        (u8::from(self.timer) << 5) | (analog << 2) | joints
    }

    fn reply_len(&self, _reply: &[u8]) -> Result<Option<usize>, HciError> {
        Ok(Some(self.packet_len()))
    }

    fn decode(&self, reply: &[u8]) -> Result<Packet, HciError> {
        Packet::decode(reply)
    }
}

/// A decoded data packet (§2.2).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Packet {
    /// The header: the request echoed with bit 7 set.
    pub header: u8,
    /// Button bits: bit 0 = single or right pedal, bit 1 = left pedal (§4).
    pub buttons: u8,
    /// 14-bit timer, when requested.
    pub timer: Option<u16>,
    /// Analog values (8 bits each; channel 7 has no LSB, §2.2).
    pub analog: Vec<u16>,
    /// Wound 14-bit encoder counts (§2.2, §3.2).
    pub counts: Vec<u16>,
}

impl Packet {
    /// Decodes one complete packet, header first. All bytes after the header must be 7-bit.
    pub fn decode(bytes: &[u8]) -> Result<Self, HciError> {
        let header = *bytes.first().ok_or(HciError::BadLength {
            command: 0x80,
            offset: 0,
            expected: 2,
            got: 0,
        })?;
        let req = DataRequest::from_byte(header)?;
        let len = req.packet_len();
        if bytes.len() != len {
            return Err(HciError::BadLength {
                command: header,
                offset: 0,
                expected: len,
                got: bytes.len(),
            });
        }
        if let Some(i) = bytes[1..].iter().position(|&b| b >= 0x80) {
            return Err(HciError::Truncated {
                offset: 0,
                header,
                expected: len,
                got: i + 1,
                byte: bytes[i + 1],
            });
        }
        let pair = |at: usize| (u16::from(bytes[at]) << 7) | u16::from(bytes[at + 1]);
        let mut at = 2;
        let timer = req.timer.then(|| {
            at += 2;
            pair(at - 2)
        });
        let mut analog = Vec::with_capacity(usize::from(req.analog));
        if req.analog > 0 {
            let n = usize::from(req.analog);
            let lsb = bytes[at + n];
            for ch in 0..n {
                let low = if ch < 7 { (lsb >> (6 - ch)) & 1 } else { 0 };
                analog.push((u16::from(bytes[at + ch]) << 1) | u16::from(low));
            }
            at += n + 1;
        }
        let counts = (0..usize::from(req.joints))
            .map(|j| pair(at + 2 * j))
            .collect();
        Ok(Self {
            header,
            buttons: bytes[1],
            timer,
            analog,
            counts,
        })
    }

    /// Encodes the packet as the arm sends it (the emulator's side). Values are masked to
    /// their 7-bit fields.
    pub fn encode(&self) -> Vec<u8> {
        let mut out = vec![self.header | 0x80, self.buttons & 0x7F];
        let pair = |out: &mut Vec<u8>, v: u16| {
            out.push(((v >> 7) & 0x7F) as u8);
            out.push((v & 0x7F) as u8);
        };
        if let Some(t) = self.timer {
            pair(&mut out, t);
        }
        if !self.analog.is_empty() {
            let mut lsb = 0u8;
            for (ch, v) in self.analog.iter().enumerate() {
                out.push(((v >> 1) & 0x7F) as u8);
                if ch < 7 {
                    lsb |= ((v & 1) as u8) << (6 - ch);
                }
            }
            out.push(lsb);
        }
        for &c in &self.counts {
            pair(&mut out, c);
        }
        out
    }
}

/// Streaming reader of data packets: [`PacketReader::push`] bytes as they arrive, then call
/// [`PacketReader::next`] until it returns `None` ("need more bytes", never an error).
///
/// Bytes that cannot start a packet are skipped and reported once, as one
/// [`HciError::Garbage`], when the next header arrives; a header byte inside a packet ends
/// it with [`HciError::Truncated`] and starts the next (§6 pitfall 4). So the same input
/// yields the same items however it is split into pushes.
///
/// # Example
/// ```
/// use canter::digitizer::hci::{DataRequest, PacketReader, reference::PACKET_3DX};
/// let mut r = PacketReader::expecting(DataRequest::JOINTS);
/// r.push(&[0x05, 0x7F]); // line noise
/// r.push(&PACKET_3DX[..9]);
/// assert!(r.next().unwrap().is_err()); // the two noise bytes, reported once
/// assert!(r.next().is_none()); // half a packet: wait for more
/// r.push(&PACKET_3DX[9..]);
/// assert_eq!(r.next().unwrap().unwrap().counts[0], 13903);
/// ```
#[derive(Debug, Clone, Default)]
pub struct PacketReader {
    buf: Vec<u8>,
    /// Stream offset of `buf[0]`.
    base: u64,
    expected: Option<u8>,
    garbage: Option<(u64, usize)>,
}

impl PacketReader {
    /// A reader accepting any standard data header (bit 7 set, bits 6 and 4 clear).
    pub fn new() -> Self {
        Self::default()
    }

    /// A reader that only anchors on the reply to `req` (§6 pitfall 4: "the byte equals the
    /// expected echo").
    pub fn expecting(req: DataRequest) -> Self {
        Self {
            expected: Some(req.header()),
            ..Self::default()
        }
    }

    /// Appends received bytes.
    pub fn push(&mut self, bytes: &[u8]) {
        self.buf.extend_from_slice(bytes);
    }

    /// Stream offset of the next byte to be examined.
    pub fn offset(&self) -> u64 {
        self.base
    }

    /// Forgets buffered bytes (after the host flushed its port); offsets keep counting.
    pub fn clear(&mut self) {
        self.base += self.buf.len() as u64;
        self.buf.clear();
        self.garbage = None;
    }

    fn is_header(&self, b: u8) -> bool {
        match self.expected {
            Some(h) => b == h,
            None => b >= 0x80 && b & 0x50 == 0,
        }
    }

    fn drain(&mut self, n: usize) {
        self.buf.drain(..n);
        self.base += n as u64;
    }

    /// The next packet or error, or `None` if more bytes are needed.
    #[allow(clippy::should_implement_trait)]
    pub fn next(&mut self) -> Option<Result<Packet, HciError>> {
        let start = self
            .buf
            .iter()
            .position(|&b| self.is_header(b))
            .unwrap_or(self.buf.len());
        if start > 0 {
            self.garbage.get_or_insert((self.base, 0)).1 += start;
            self.drain(start);
        }
        let header = *self.buf.first()?;
        if let Some((offset, len)) = self.garbage.take() {
            return Some(Err(HciError::Garbage {
                offset,
                len,
                expected: self.expected,
            }));
        }
        let len = match DataRequest::from_byte(header) {
            Ok(req) => req.packet_len(),
            Err(e) => {
                self.drain(1);
                return Some(Err(e));
            }
        };
        let seen = self.buf.len().min(len);
        if let Some(i) = self.buf[1..seen].iter().position(|&b| b >= 0x80) {
            let err = HciError::Truncated {
                offset: self.base,
                header,
                expected: len,
                got: i + 1,
                byte: self.buf[i + 1],
            };
            self.drain(i + 1);
            return Some(Err(err));
        }
        if self.buf.len() < len {
            return None;
        }
        let packet = Packet::decode(&self.buf[..len]);
        self.drain(len);
        Some(packet)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::digitizer::hci::reference::PACKET_3DX;

    #[test]
    fn command_bytes_match_the_reference() {
        assert_eq!(DataRequest::JOINTS.command(), 0x03);
        assert_eq!(DataRequest::TIMED_JOINTS.command(), 0x23);
        assert_eq!(
            DataRequest::from_byte(0x0F).unwrap(),
            DataRequest {
                timer: false,
                analog: 8,
                joints: 6
            }
        );
        assert_eq!(
            DataRequest::from_byte(0xA2).unwrap(),
            DataRequest {
                timer: true,
                analog: 0,
                joints: 7
            }
        );
        assert_eq!(DataRequest::JOINTS.packet_len(), 14);
        assert_eq!(DataRequest::TIMED_JOINTS.packet_len(), 16);
        assert_eq!(DataRequest::BUTTONS.packet_len(), 2);
        assert!(DataRequest::from_byte(0xC0).is_err());
    }

    #[test]
    fn real_3dx_packet() {
        let p = Packet::decode(&PACKET_3DX).unwrap();
        assert_eq!(p.buttons, 0);
        assert_eq!(p.counts, vec![13903, 6238, 6868, 4098, 3193, 8416]);
        assert_eq!(p.encode(), PACKET_3DX.to_vec());
    }

    #[test]
    fn timer_and_analog_round_trip() {
        let p = Packet {
            header: 0xAF,
            buttons: 2,
            timer: Some(0x3ABC),
            analog: vec![255, 0, 17, 128, 3, 9, 200, 254],
            counts: vec![1, 2, 3, 4, 5, 16383],
        };
        let bytes = p.encode();
        assert_eq!(
            bytes.len(),
            DataRequest::from_byte(0x2F).unwrap().packet_len()
        );
        assert_eq!(Packet::decode(&bytes).unwrap(), p);
    }

    #[test]
    fn good_split_frame() {
        let mut r = PacketReader::new();
        r.push(&PACKET_3DX[..5]);
        assert!(r.next().is_none());
        r.push(&PACKET_3DX[5..]);
        assert_eq!(r.next().unwrap().unwrap().counts[0], 13903);
        assert!(r.next().is_none());
    }

    #[test]
    fn recover_from_garbage_and_truncation() {
        let mut r = PacketReader::expecting(DataRequest::JOINTS);
        r.push(&[0x01, 0x02, 0x91]);
        r.push(&PACKET_3DX[..6]);
        r.push(&PACKET_3DX);
        assert_eq!(
            r.next(),
            Some(Err(HciError::Garbage {
                offset: 0,
                len: 3,
                expected: Some(0x83)
            }))
        );
        let trunc = r.next().unwrap().unwrap_err();
        assert_eq!(
            trunc,
            HciError::Truncated {
                offset: 3,
                header: 0x83,
                expected: 14,
                got: 6,
                byte: 0x83
            }
        );
        assert_eq!(r.next().unwrap().unwrap().counts[5], 8416);
        assert_eq!(r.offset(), 23);
    }
}
