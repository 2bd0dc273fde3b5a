//! Configuration commands canter sends: GET_MAXES, GET_PARAMS ("Format DH0.5"),
//! GET_EXT_PARAMS, INSERT_MARKER and REPORT_MOTION (microscribe-hci.md §2.3, §2.4, §3.1).
//! Their data bytes are plain 8-bit, so replies are framed by length, never by MSB (§2.4).

use super::{DataRequest, HciError, Request, be_u16, check_echo};
use serde::{Deserialize, Serialize};

/// The GET_MAXES reply (§2.4 0xC6): what the arm supports and each encoder's range.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Maxes {
    /// Bit mask of supported buttons (0x03 = two pedals on a 3DX, §4).
    pub buttons: u8,
    /// Largest timer value (0x3FFF).
    pub timer: u16,
    /// Full-scale value of each analog channel.
    pub analog: [u8; 8],
    /// LSB bits of the analog maxima.
    pub analog_lsb: u8,
    /// Largest encoder count per joint = counts per revolution − 1; 0 = joint absent (§3.2).
    /// Six values, not the SDK's buggy seven (§2.4 "Known SDK bugs").
    pub encoder: [u16; 6],
}

impl Maxes {
    /// Length of the reply after the echo.
    pub const LEN: usize = 24;

    /// Counts per revolution of each joint (max + 1; 1 for an absent joint, so θ = 0, §3.2).
    pub fn counts_per_rev(&self) -> [u32; 6] {
        self.encoder.map(|m| u32::from(m) + 1)
    }

    /// The 24 bytes after the echo, as the arm sends them (used by the emulator).
    pub fn to_bytes(&self) -> [u8; 24] {
        let mut out = [0u8; 24];
        out[0] = self.buttons;
        out[1..3].copy_from_slice(&self.timer.to_be_bytes());
        out[3..11].copy_from_slice(&self.analog);
        out[11] = self.analog_lsb;
        for (i, m) in self.encoder.iter().enumerate() {
            out[12 + 2 * i..14 + 2 * i].copy_from_slice(&m.to_be_bytes());
        }
        out
    }

    /// Parses the 24 bytes after the echo.
    pub fn from_bytes(b: &[u8; 24]) -> Self {
        let mut analog = [0u8; 8];
        analog.copy_from_slice(&b[3..11]);
        Self {
            buttons: b[0],
            timer: be_u16(b, 1),
            analog,
            analog_lsb: b[11],
            encoder: std::array::from_fn(|i| be_u16(b, 12 + 2 * i)),
        }
    }
}

/// 0xC6 GET_MAXES.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct GetMaxes;

impl Request for GetMaxes {
    type Response = Maxes;

    fn command(&self) -> u8 {
        0xC6
    }

    fn reply_len(&self, _reply: &[u8]) -> Result<Option<usize>, HciError> {
        Ok(Some(1 + Maxes::LEN))
    }

    fn decode(&self, reply: &[u8]) -> Result<Maxes, HciError> {
        check_echo(reply, 0xC6)?;
        let body: &[u8; 24] =
            reply
                .get(1..25)
                .and_then(|s| s.try_into().ok())
                .ok_or(HciError::BadLength {
                    command: 0xC6,
                    offset: 0,
                    expected: 25,
                    got: reply.len(),
                })?;
        Ok(Maxes::from_bytes(body))
    }
}

/// The arm's calibration as the "Format DH0.5" block stores it (§3.1): 18 int16 (α, A, D)
/// plus β from GET_EXT_PARAMS. Raw values are kept so the emulator re-sends them exactly.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct ArmParams {
    /// α[0..6] in units of π/32768 rad.
    pub alpha: [i16; 6],
    /// A[0..6] in thousandths of an inch.
    pub a: [i16; 6],
    /// D[0..6] in thousandths of an inch.
    pub d: [i16; 6],
    /// β at joint 2 in units of π/32768 rad (0 when the comment lacks "Beta").
    pub beta: i16,
}

impl ArmParams {
    /// Value of the GET_PARAMS length byte (§3.1).
    pub const BLOCK_LEN: usize = 36;

    /// α in radians.
    pub fn alpha_rad(&self) -> [f64; 6] {
        self.alpha.map(angle_rad)
    }

    /// A in inches.
    pub fn a_in(&self) -> [f64; 6] {
        self.a.map(|v| f64::from(v) / 1000.0)
    }

    /// D in inches.
    pub fn d_in(&self) -> [f64; 6] {
        self.d.map(|v| f64::from(v) / 1000.0)
    }

    /// β in radians.
    pub fn beta_rad(&self) -> f64 {
        angle_rad(self.beta)
    }

    /// The GET_PARAMS reply after the echo: length byte, then α, A, D big-endian.
    pub fn to_block(&self) -> Vec<u8> {
        let mut out = vec![Self::BLOCK_LEN as u8];
        for v in self.alpha.iter().chain(&self.a).chain(&self.d) {
            out.extend(v.to_be_bytes());
        }
        out
    }

    /// The GET_EXT_PARAMS reply after the echo: length 2, then β.
    pub fn to_ext_block(&self) -> Vec<u8> {
        let mut out = vec![2u8];
        out.extend(self.beta.to_be_bytes());
        out
    }
}

/// int16 angle to radians: v / 32768 × π (§3.1).
fn angle_rad(v: i16) -> f64 {
    f64::from(v) / 32768.0 * std::f64::consts::PI
}

/// Frames echo + length byte + `want` bytes.
fn length_prefixed(command: u8, want: usize, reply: &[u8]) -> Result<Option<usize>, HciError> {
    match reply.get(1) {
        None => Ok(None),
        Some(&len) if usize::from(len) == want => Ok(Some(2 + want)),
        Some(&len) => Err(HciError::BadLength {
            command,
            offset: 1,
            expected: want,
            got: usize::from(len),
        }),
    }
}

fn i16_at(b: &[u8], at: usize) -> i16 {
    i16::from_be_bytes([b[at], b[at + 1]])
}

/// 0xC0 GET_PARAMS: length byte 36, then 18 int16 (§3.1). Decodes to [`ArmParams`] with β = 0;
/// [`GetExtParams`] fills β in.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct GetParams;

impl Request for GetParams {
    type Response = ArmParams;

    fn command(&self) -> u8 {
        0xC0
    }

    fn reply_len(&self, reply: &[u8]) -> Result<Option<usize>, HciError> {
        length_prefixed(0xC0, ArmParams::BLOCK_LEN, reply)
    }

    fn decode(&self, reply: &[u8]) -> Result<ArmParams, HciError> {
        check_echo(reply, 0xC0)?;
        let want = 2 + ArmParams::BLOCK_LEN;
        if length_prefixed(0xC0, ArmParams::BLOCK_LEN, reply)? != Some(want) || reply.len() < want {
            return Err(HciError::BadLength {
                command: 0xC0,
                offset: 0,
                expected: want,
                got: reply.len(),
            });
        }
        let v: [i16; 18] = std::array::from_fn(|i| i16_at(reply, 2 + 2 * i));
        if v.iter().all(|&w| w == v[0]) {
            return Err(HciError::BlankParams {
                command: 0xC0,
                word: v[0] as u16,
            });
        }
        Ok(ArmParams {
            alpha: std::array::from_fn(|i| v[i]),
            a: std::array::from_fn(|i| v[6 + i]),
            d: std::array::from_fn(|i| v[12 + i]),
            beta: 0,
        })
    }
}

/// 0xD3 GET_EXT_PARAMS: length byte 2, then β (§3.1). Send it only when the comment contains
/// "Beta": other arms never answer (§6 pitfall 7).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct GetExtParams;

impl Request for GetExtParams {
    type Response = i16;

    fn command(&self) -> u8 {
        0xD3
    }

    fn reply_len(&self, reply: &[u8]) -> Result<Option<usize>, HciError> {
        length_prefixed(0xD3, 2, reply)
    }

    fn decode(&self, reply: &[u8]) -> Result<i16, HciError> {
        check_echo(reply, 0xD3)?;
        if length_prefixed(0xD3, 2, reply)? != Some(4) || reply.len() < 4 {
            return Err(HciError::BadLength {
                command: 0xD3,
                offset: 0,
                expected: 4,
                got: reply.len(),
            });
        }
        Ok(i16_at(reply, 2))
    }
}

/// 0xD2 INSERT_MARKER: the arm answers `D2 marker`, so a host can tell where a motion stream
/// ends (§2.3).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct InsertMarker(pub u8);

impl Request for InsertMarker {
    type Response = u8;

    fn command(&self) -> u8 {
        0xD2
    }

    fn encode(&self) -> Vec<u8> {
        vec![0xD2, self.0]
    }

    fn reply_len(&self, _reply: &[u8]) -> Result<Option<usize>, HciError> {
        Ok(Some(2))
    }

    fn decode(&self, reply: &[u8]) -> Result<u8, HciError> {
        check_echo(reply, 0xD2)?;
        match reply.get(1) {
            Some(&m) if m == self.0 => Ok(m),
            Some(&m) => Err(HciError::BadEcho {
                offset: 1,
                expected: self.0,
                got: m,
            }),
            None => Err(HciError::BadLength {
                command: 0xD2,
                offset: 1,
                expected: 2,
                got: 1,
            }),
        }
    }
}

/// 0xCF REPORT_MOTION and its 24 argument bytes (§2.3 table): the arm echoes 0xCF and then
/// streams `report` packets by itself. Any later command ends the stream.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ReportMotion {
    /// Minimum delay between packets in ~1 ms ticks (0 = no limit).
    pub min_delay: u16,
    /// The data request whose packets are streamed.
    pub report: DataRequest,
    /// Buttons whose click triggers a packet.
    pub button_mask: u8,
    /// Analog thresholds (0 = never triggers).
    pub analog: [u8; 8],
    /// Encoder thresholds in counts (0 = never triggers).
    pub encoder: [u16; 6],
}

impl ReportMotion {
    /// Stream `report` whenever a pedal clicks or any joint moves by `threshold` counts, at
    /// most every `min_delay` ticks (the CAP example, §2.3).
    pub fn on_change(report: DataRequest, min_delay: u16, threshold: u16) -> Self {
        Self {
            min_delay,
            report,
            button_mask: 0x03,
            analog: [0; 8],
            encoder: [threshold; 6],
        }
    }

    /// Parses the 24 argument bytes after 0xCF (the emulator's side).
    pub fn from_args(args: &[u8; 24]) -> Result<Self, HciError> {
        let mut analog = [0u8; 8];
        analog.copy_from_slice(&args[4..12]);
        Ok(Self {
            min_delay: be_u16(args, 0),
            report: DataRequest::from_byte(args[2])?,
            button_mask: args[3],
            analog,
            encoder: std::array::from_fn(|i| be_u16(args, 12 + 2 * i)),
        })
    }
}

impl Request for ReportMotion {
    type Response = ();

    fn command(&self) -> u8 {
        0xCF
    }

    fn encode(&self) -> Vec<u8> {
        let mut out = vec![0xCF];
        out.extend(self.min_delay.to_be_bytes());
        out.push(self.report.command());
        out.push(self.button_mask);
        out.extend(self.analog);
        for t in self.encoder {
            out.extend(t.to_be_bytes());
        }
        out
    }

    fn reply_len(&self, _reply: &[u8]) -> Result<Option<usize>, HciError> {
        Ok(Some(1))
    }

    fn decode(&self, reply: &[u8]) -> Result<(), HciError> {
        check_echo(reply, 0xCF)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::digitizer::hci::reference::{EXT_PARAMS_3DX, MAXES_3DX, PARAMS_3DX};

    fn with_echo(echo: u8, body: &[u8]) -> Vec<u8> {
        let mut v = vec![echo];
        v.extend(body);
        v
    }

    #[test]
    fn real_3dx_params_decode_as_the_reference_says() {
        let reply = with_echo(0xC0, &PARAMS_3DX);
        assert_eq!(GetParams.reply_len(&reply).unwrap(), Some(38));
        let p = GetParams.decode(&reply).unwrap();
        let deg = p.alpha_rad().map(f64::to_degrees);
        let want = [0.0, 89.94, -0.038, 89.85, -89.99, -89.93];
        for (g, w) in deg.iter().zip(want) {
            assert!((g - w).abs() < 0.01, "{deg:?}");
        }
        assert_eq!(p.a_in(), [0.0, 0.960, 10.256, 0.533, -0.401, 0.399]);
        assert_eq!(p.d_in(), [8.300, -0.878, -0.003, 9.244, 0.320, -5.274]);
        assert_eq!(p.to_block(), PARAMS_3DX.to_vec());
        let beta = GetExtParams
            .decode(&with_echo(0xD3, &EXT_PARAMS_3DX))
            .unwrap();
        assert_eq!(beta, 3);
        assert!((ArmParams { beta, ..p }.beta_rad().to_degrees() - 0.0165).abs() < 1e-4);
    }

    #[test]
    fn real_3dx_maxes() {
        let m = GetMaxes.decode(&with_echo(0xC6, &MAXES_3DX)).unwrap();
        assert_eq!(m.counts_per_rev(), [16384, 16384, 8192, 4096, 4096, 1]);
        assert_eq!(m.buttons, 3);
        assert_eq!(m.to_bytes(), MAXES_3DX);
    }

    #[test]
    fn params_length_byte_is_checked() {
        let mut blank = vec![0xC0, 36];
        blank.extend([0xFF; 36]);
        assert_eq!(
            GetParams.decode(&blank).unwrap_err().to_string(),
            "command 0xC0: every calibration word is 0xFFFF: no arm's calibration (a line fault or an erased arm?)"
        );
        let err = GetParams.reply_len(&[0xC0, 0x20]).unwrap_err();
        assert!(matches!(
            err,
            HciError::BadLength {
                expected: 36,
                got: 32,
                offset: 1,
                ..
            }
        ));
        assert_eq!(GetParams.reply_len(&[0xC0]).unwrap(), None);
    }

    #[test]
    fn motion_round_trips() {
        let m = ReportMotion::on_change(DataRequest::JOINTS, 50, 1);
        let bytes = m.encode();
        assert_eq!(bytes.len(), 25);
        let args: [u8; 24] = bytes[1..].try_into().unwrap();
        assert_eq!(ReportMotion::from_args(&args).unwrap(), m);
    }
}
