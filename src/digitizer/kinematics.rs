//! Encoder counts → joint angles → stylus tip and direction, exactly as the SDK computes it
//! (microscribe-hci.md §3.2, §3.3): modified (Craig) Denavit–Hartenberg with an extra RotY(β)
//! at joint 2, tip offsets for point, ball and custom tips, inches or millimetres.

use super::hci::ArmParams;
use glam::{DMat4, DVec3};
use serde::{Deserialize, Serialize};

/// Inches to millimetres.
pub const MM_PER_INCH: f64 = 25.4;
/// The standard ball tip is this much shorter than the point tip (§3.3).
pub const BALL_TIP_IN: f64 = 0.242;

/// Which tip is on the stylus (§3.3, §3.4). The arm is calibrated with the point tip; other
/// tips are host-side corrections of D[5], D[4] and A[5].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub enum Tip {
    /// The standard point tip (no correction).
    #[default]
    Point,
    /// The standard ball tip: D[5] += 0.242 in.
    Ball,
    /// A custom tip, with `mstip.dat`'s deltas in inches: D5Delta (positive = shorter),
    /// D4Delta (subtracted from D[4]), A5Delta (added to A[5]).
    Custom {
        /// Added to D[5].
        d5_delta_in: f64,
        /// Subtracted from D[4].
        d4_delta_in: f64,
        /// Added to A[5].
        a5_delta_in: f64,
    },
}

/// The stylus as seen from the base frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StylusPose {
    /// Base-from-stylus transform, inches.
    pub base_from_stylus: DMat4,
}

impl StylusPose {
    /// Tip position in inches (T's translation column, §3.3).
    pub fn tip_in(&self) -> DVec3 {
        self.base_from_stylus.w_axis.truncate()
    }

    /// Tip position in millimetres.
    pub fn tip_mm(&self) -> DVec3 {
        self.tip_in() * MM_PER_INCH
    }

    /// Stylus axis: column 2 of T, a unit vector (§3.3).
    pub fn stylus_dir(&self) -> DVec3 {
        self.base_from_stylus.z_axis.truncate().normalize_or_zero()
    }
}

/// An arm's kinematic model: calibration plus counts per revolution.
///
/// # Units and frames
/// Inches internally (the parameter block's unit, §3.1); [`StylusPose::tip_mm`] converts.
/// The base frame has Z up and its origin at the base (§3.3).
///
/// # Example
/// ```
/// use canter::digitizer::{DeviceInfo, kinematics::Tip};
/// let arm = DeviceInfo::reference_3dx().arm();
/// let tip = arm.pose_from_counts(&[13903, 6238, 6868, 4098, 3193, 8416], Tip::Point).tip_mm();
/// assert!((tip.z - 212.20).abs() < 0.01); // the reference's test vector, §3.3
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Arm {
    /// The decoded DH block (and β).
    pub params: ArmParams,
    /// Counts per revolution per joint; 1 = joint absent (θ = 0).
    pub counts_per_rev: [u32; 6],
}

impl Arm {
    /// A model from the arm's parameter block and GET_MAXES.
    pub fn new(params: ArmParams, counts_per_rev: [u32; 6]) -> Self {
        Self {
            params,
            counts_per_rev,
        }
    }

    /// Joint angles in radians from wound counts: θ = 2π (count mod cpr) / cpr (§3.2).
    /// Missing counts (a 5-joint packet) read as 0.
    pub fn joint_angles(&self, counts: &[u16]) -> [f64; 6] {
        std::array::from_fn(|i| {
            let cpr = self.counts_per_rev[i].max(1);
            let c = counts.get(i).copied().map_or(0, u32::from) % cpr;
            std::f64::consts::TAU * f64::from(c) / f64::from(cpr)
        })
    }

    /// Forward kinematics: T = M0·…·M5 with M_i = RotX(α)·TransX(a)·[RotY(β) if i = 2]·
    /// RotZ(θ)·TransZ(d) (§3.3), in inches, with the tip correction applied.
    pub fn forward(&self, theta: &[f64; 6], tip: Tip) -> StylusPose {
        let alpha = self.params.alpha_rad();
        let mut a = self.params.a_in();
        let mut d = self.params.d_in();
        match tip {
            Tip::Point => {}
            Tip::Ball => d[5] += BALL_TIP_IN,
            Tip::Custom {
                d5_delta_in,
                d4_delta_in,
                a5_delta_in,
            } => {
                d[5] += d5_delta_in;
                d[4] -= d4_delta_in;
                a[5] += a5_delta_in;
            }
        }
        let beta = self.params.beta_rad();
        let mut t = DMat4::IDENTITY;
        for i in 0..6 {
            let mut m = DMat4::from_rotation_x(alpha[i]) * DMat4::from_translation(DVec3::X * a[i]);
            if i == 2 {
                m *= DMat4::from_rotation_y(beta);
            }
            m = m * DMat4::from_rotation_z(theta[i]) * DMat4::from_translation(DVec3::Z * d[i]);
            t *= m;
        }
        StylusPose {
            base_from_stylus: t,
        }
    }

    /// Counts straight to the stylus pose.
    pub fn pose_from_counts(&self, counts: &[u16], tip: Tip) -> StylusPose {
        self.forward(&self.joint_angles(counts), tip)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::digitizer::DeviceInfo;
    use crate::digitizer::hci::{Packet, reference::PACKET_3DX};

    /// §3.3 "Test vector": the real 3DX block and the packet captured at home.
    #[test]
    fn reproduces_the_reference_3dx_test_vector() {
        let arm = DeviceInfo::reference_3dx().arm();
        let packet = Packet::decode(&PACKET_3DX).unwrap();
        let theta = arm.joint_angles(&packet.counts).map(f64::to_degrees);
        let want = [305.486, 137.065, 301.816, 0.176, 280.635, 0.0];
        for (g, w) in theta.iter().zip(want) {
            assert!((g - w).abs() < 1e-3, "θ = {theta:?}");
        }
        let pose = arm.pose_from_counts(&packet.counts, Tip::Point);
        let tip = pose.tip_in();
        let want_in = DVec3::new(2.1337, -2.0411, 8.3543);
        assert!((tip - want_in).abs().max_element() < 1e-4, "tip = {tip}");
        let mm = pose.tip_mm();
        assert!(
            (mm - DVec3::new(54.20, -51.84, 212.20)).abs().max_element() < 0.01,
            "{mm}"
        );
        let dir = pose.stylus_dir();
        assert!(
            (dir - DVec3::new(0.0025, -0.0086, 1.0)).abs().max_element() < 1e-3,
            "{dir}"
        );
    }

    #[test]
    fn ball_tip_is_shorter_along_the_stylus() {
        let arm = DeviceInfo::reference_3dx().arm();
        let theta = arm.joint_angles(&PACKET_3DX_COUNTS);
        let p = arm.forward(&theta, Tip::Point);
        let b = arm.forward(&theta, Tip::Ball);
        let delta = b.tip_in() - p.tip_in();
        assert!((delta.length() - BALL_TIP_IN).abs() < 1e-9);
        assert!(delta.normalize().dot(p.stylus_dir()) > 0.999_999);
        let c = arm.forward(
            &theta,
            Tip::Custom {
                d5_delta_in: BALL_TIP_IN,
                d4_delta_in: 0.0,
                a5_delta_in: 0.0,
            },
        );
        assert!((c.tip_in() - b.tip_in()).length() < 1e-12);
    }

    #[test]
    fn wound_counts_reduce_modulo_counts_per_rev() {
        let arm = DeviceInfo::reference_3dx().arm();
        let mut wound = PACKET_3DX_COUNTS;
        wound[2] += 8192;
        wound[3] += 2 * 4096;
        assert_eq!(
            arm.joint_angles(&wound),
            arm.joint_angles(&PACKET_3DX_COUNTS)
        );
    }

    const PACKET_3DX_COUNTS: [u16; 6] = [13903, 6238, 6868, 4098, 3193, 8416];
}
