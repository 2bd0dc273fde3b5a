//! Point sources for digitizing a horse: a MicroScribe-style arm over serial (Immersion HCI),
//! an emulated arm, ASCII point streams and recorded session logs.
//!
//! Reads bytes (a serial port, a pty, a file or stdin) and returns stylus tip points in the
//! digitizer's base frame, in millimetres, each with the time it was captured. Aligning that
//! arbitrary frame to the horse's world frame happens later, from the markers (design.md,
//! "Conventions").
//!
//! - [`hci`]: the pure protocol codec (microscribe-hci.md §1–§2).
//! - [`kinematics`]: counts to joint angles to stylus tip (§3).
//! - [`serial`]: the transport trait, the serialport transport and [`serial::Host`], which
//!   signs on, polls, retries, reconnects and captures points on pedal presses (§1.7, §4).
//! - [`ascii`]: MicroScribe Utility Software lines and Polhemus FASTRAK records (§5.1, §5.3).
//! - [`emulator`]: the device side, with the real 3DX calibration, inverse kinematics, a
//!   scripted pedal and fault injection; public so tests, the capture TUI and
//!   `canter digitizer emulate` share it.
//! - [`session_log`]: the recorded-session format (protocols/session-log.md) and its replay.

pub mod ascii;
pub mod emulator;
pub mod hci;
pub mod kinematics;
pub mod serial;
pub mod session_log;

use serde::{Deserialize, Serialize};
use std::str::FromStr;

/// A length unit named by the user or a file header (design.md: mm, cm, m or inches).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum LengthUnit {
    /// Millimetres.
    Mm,
    /// Centimetres.
    Cm,
    /// Metres.
    M,
    /// Inches (the HCI's native unit, §3.1).
    In,
}

impl LengthUnit {
    /// Millimetres per one of this unit.
    pub fn mm_per_unit(self) -> f64 {
        match self {
            Self::Mm => 1.0,
            Self::Cm => 10.0,
            Self::M => 1000.0,
            Self::In => 25.4,
        }
    }

    /// Converts `v` in this unit to millimetres.
    pub fn to_mm(self, v: f64) -> f64 {
        v * self.mm_per_unit()
    }
}

impl FromStr for LengthUnit {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        match s.trim().to_ascii_lowercase().as_str() {
            "mm" => Ok(Self::Mm),
            "cm" => Ok(Self::Cm),
            "m" => Ok(Self::M),
            "in" | "inch" | "inches" => Ok(Self::In),
            other => Err(format!(
                "unknown length unit {other:?}: expected mm, cm, m or in"
            )),
        }
    }
}

/// Everything the arm told the host at sign-on (§2.4, §3.1, §3.2): identity, encoder ranges
/// and calibration. Serialised as the `device` object of `canter replay --json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DeviceInfo {
    /// GET_PROD_NAME, e.g. "MicroScribe3D".
    pub product_name: String,
    /// GET_PROD_ID, always "MSCR" (others are refused).
    pub product_id: String,
    /// GET_MODEL_NAME, e.g. "DX".
    pub model: String,
    /// GET_SERNUM.
    pub serial: String,
    /// GET_COMMENT, e.g. "Standard+Beta".
    pub comment: String,
    /// GET_PRM_FORMAT, always "Format DH0.5".
    pub format: String,
    /// GET_VERSION, e.g. "HCI 2.0".
    pub version: String,
    /// GET_MAXES.
    pub maxes: hci::Maxes,
    /// GET_PARAMS plus β from GET_EXT_PARAMS.
    pub params: hci::ArmParams,
}

impl DeviceInfo {
    /// The real MicroScribe 3DX of the reference (serial 40937): the emulator's default.
    pub fn reference_3dx() -> Self {
        use hci::reference as r;
        let mut block = [0u8; 24];
        block.copy_from_slice(&r::MAXES_3DX);
        let maxes = hci::Maxes::from_bytes(&block);
        let v: [i16; 18] = std::array::from_fn(|i| {
            i16::from_be_bytes([r::PARAMS_3DX[1 + 2 * i], r::PARAMS_3DX[2 + 2 * i]])
        });
        let params = hci::ArmParams {
            alpha: std::array::from_fn(|i| v[i]),
            a: std::array::from_fn(|i| v[6 + i]),
            d: std::array::from_fn(|i| v[12 + i]),
            beta: i16::from_be_bytes([r::EXT_PARAMS_3DX[1], r::EXT_PARAMS_3DX[2]]),
        };
        Self {
            product_name: r::PRODUCT_NAME.into(),
            product_id: hci::PRODUCT_ID.into(),
            model: r::MODEL.into(),
            serial: r::SERIAL.into(),
            comment: r::COMMENT.into(),
            format: hci::PARAM_FORMAT.into(),
            version: r::VERSION.into(),
            maxes,
            params,
        }
    }

    /// True when the comment asks for GET_EXT_PARAMS (§6 pitfall 7).
    pub fn has_beta(&self) -> bool {
        self.comment.contains("Beta")
    }

    /// The arm's kinematic model.
    pub fn arm(&self) -> kinematics::Arm {
        kinematics::Arm::new(self.params, self.maxes.counts_per_rev())
    }
}

/// One point captured by a pedal press (or read from an ASCII source).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CapturedPoint {
    /// 0-based capture index within the session.
    pub index: usize,
    /// Seconds since the session started.
    pub t_s: f64,
    /// Stylus tip in the base frame, millimetres.
    pub tip_mm: [f64; 3],
    /// Stylus axis (unit vector, base frame).
    pub stylus_dir: [f64; 3],
    /// Buttons held when the point was taken.
    pub buttons: u8,
    /// The raw counts the point came from.
    pub counts: Vec<u16>,
}
