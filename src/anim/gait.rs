//! The walk's joint-angle curves (reference/horse-anatomy.md §5.2): a keyframe table per
//! limb joint, interpolated by periodic cubic splines, the footfall order and duty
//! factors of §5.1, and the stride time scaled by dynamic similarity.
//!
//! The curves are [R]/[D] in the reference: reconstructed to match published peaks and
//! ranges, not digitised from one study.

use crate::morph::limbs::MIDDLE_CARPAL_SHARE;
use faer::Mat;
use faer::linalg::solvers::Solve;

/// A periodic interpolating cubic spline on [0, 1): C² everywhere, including across the
/// wrap from 1 back to 0.
#[derive(Clone, Debug, PartialEq)]
pub struct PeriodicSpline {
    x: Vec<f64>,
    y: Vec<f64>,
    /// Second derivatives at the knots.
    m: Vec<f64>,
}

impl PeriodicSpline {
    /// The spline through `(x, y)` knots with 0 ≤ x < 1 strictly increasing (the value at 1
    /// is the value at 0). `None` with fewer than 3 knots or knots out of order.
    pub fn new(knots: &[(f64, f64)]) -> Option<PeriodicSpline> {
        let n = knots.len();
        if n < 3
            || knots.windows(2).any(|w| w[1].0 <= w[0].0)
            || knots[0].0 < 0.0
            || knots[n - 1].0 >= 1.0
            || knots.iter().any(|k| !k.0.is_finite() || !k.1.is_finite())
        {
            return None;
        }
        let x: Vec<f64> = knots.iter().map(|k| k.0).collect();
        let y: Vec<f64> = knots.iter().map(|k| k.1).collect();
        let h = |i: usize| {
            if i + 1 < n {
                x[i + 1] - x[i]
            } else {
                1.0 + x[0] - x[n - 1]
            }
        };
        // Cyclic tridiagonal system for the second derivatives (n ≤ a few dozen: dense LU).
        let mut a = Mat::<f64>::zeros(n, n);
        let mut b = Mat::<f64>::zeros(n, 1);
        for i in 0..n {
            let (prev, next) = ((i + n - 1) % n, (i + 1) % n);
            let (hp, hi) = (h(prev), h(i));
            a[(i, prev)] += hp;
            a[(i, i)] += 2.0 * (hp + hi);
            a[(i, next)] += hi;
            b[(i, 0)] = 6.0 * ((y[next] - y[i]) / hi - (y[i] - y[prev]) / hp);
        }
        let sol = a.partial_piv_lu().solve(&b);
        crate::rbf::clear_upper();
        let m: Vec<f64> = (0..n).map(|i| sol[(i, 0)]).collect();
        m.iter()
            .all(|v| v.is_finite())
            .then_some(PeriodicSpline { x, y, m })
    }

    /// The value at phase `t` (any real: taken modulo 1).
    pub fn at(&self, t: f64) -> f64 {
        let t = t.rem_euclid(1.0);
        let n = self.x.len();
        let i = match self.x.iter().rposition(|&x| x <= t) {
            Some(i) => i,
            None => n - 1,
        };
        let j = (i + 1) % n;
        let x0 = self.x[i];
        let x1 = if j == 0 { 1.0 + self.x[0] } else { self.x[j] };
        let t = if t < x0 { t + 1.0 } else { t };
        let h = x1 - x0;
        let (a, b) = (x1 - t, t - x0);
        self.m[i] * a.powi(3) / (6.0 * h)
            + self.m[j] * b.powi(3) / (6.0 * h)
            + (self.y[i] / h - self.m[i] * h / 6.0) * a
            + (self.y[j] / h - self.m[j] * h / 6.0) * b
    }
}

/// The four limbs, in the walk's footfall order.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Limb {
    /// Left hind: contact at 0 % of the stride.
    LeftHind,
    /// Left fore: 25 %.
    LeftFore,
    /// Right hind: 50 %.
    RightHind,
    /// Right fore: 75 %.
    RightFore,
}

impl Limb {
    /// All four in footfall order (LH, LF, RH, RF).
    pub const ALL: [Limb; 4] = [
        Limb::LeftHind,
        Limb::LeftFore,
        Limb::RightHind,
        Limb::RightFore,
    ];

    /// Fraction of the stride after left-hind contact at which this hoof lands (§5.1).
    pub fn footfall(self) -> f64 {
        match self {
            Limb::LeftHind => 0.0,
            Limb::LeftFore => 0.25,
            Limb::RightHind => 0.5,
            Limb::RightFore => 0.75,
        }
    }

    /// Whether it is a forelimb.
    pub fn fore(self) -> bool {
        matches!(self, Limb::LeftFore | Limb::RightFore)
    }

    /// Segment name prefix of its side: `l_` or `r_`.
    pub fn side(self) -> &'static str {
        match self {
            Limb::LeftHind | Limb::LeftFore => "l_",
            Limb::RightHind | Limb::RightFore => "r_",
        }
    }

    /// Fraction of the stride its hoof is on the ground (§5.2: fore stance ends at ~63 %,
    /// hind at ~62 %).
    pub fn duty(self) -> f64 {
        if self.fore() { 0.63 } else { 0.62 }
    }

    /// This limb's own phase (0 = its hoof contact) at stride phase `t` (0 = LH contact).
    pub fn phase(self, t: f64) -> f64 {
        (t - self.footfall()).rem_euclid(1.0)
    }

    /// Whether the hoof is on the ground at stride phase `t`.
    pub fn in_stance(self, t: f64) -> bool {
        self.phase(t) < self.duty()
    }

    /// The segment whose lowest point is the hoof's ground contact.
    pub fn hoof_segment(self) -> String {
        format!(
            "{}{}_p3",
            self.side(),
            if self.fore() { "fore" } else { "hind" }
        )
    }
}

/// A limb joint of the keyframe table, and the segment it turns.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GaitJoint {
    /// Table row name, e.g. `carpus`.
    pub name: &'static str,
    /// Forelimb (true) or hindlimb row.
    pub fore: bool,
    /// Segments turned (name without the side prefix) and the share of the angle each
    /// takes.
    pub segments: &'static [(&'static str, f64)],
    /// +1 when a larger table angle turns the distal segment forward (cranially) relative
    /// to the proximal one, −1 when backward: the conventions of §1.4 differ per joint.
    pub forward: f64,
    /// Standing angle from §1.4 ([R]): the table's angle at which the joint is at rest.
    pub standing: f64,
}

/// The walk table's joints. The carpus bends in its proximal joints mostly (§1.2): two
/// thirds at the carpus segment, one third at the cannon.
pub const JOINTS: [GaitJoint; 12] = [
    GaitJoint {
        name: "shoulder",
        fore: true,
        segments: &[("humerus", 1.0)],
        forward: 1.0,
        standing: 125.0,
    },
    GaitJoint {
        name: "elbow",
        fore: true,
        segments: &[("radius", 1.0)],
        forward: -1.0,
        standing: 145.0,
    },
    GaitJoint {
        name: "carpus",
        fore: true,
        segments: &[
            ("carpus", 1.0 / (1.0 + MIDDLE_CARPAL_SHARE)),
            (
                "fore_cannon",
                MIDDLE_CARPAL_SHARE / (1.0 + MIDDLE_CARPAL_SHARE),
            ),
        ],
        forward: 1.0,
        standing: 180.0,
    },
    GaitJoint {
        name: "fetlock",
        fore: true,
        segments: &[("fore_p1", 1.0)],
        forward: 1.0,
        standing: 200.0,
    },
    GaitJoint {
        name: "pastern",
        fore: true,
        segments: &[("fore_p2", 1.0)],
        forward: 1.0,
        standing: 180.0,
    },
    GaitJoint {
        name: "coffin",
        fore: true,
        segments: &[("fore_p3", 1.0)],
        forward: 1.0,
        standing: 185.0,
    },
    GaitJoint {
        name: "hip",
        fore: false,
        segments: &[("femur", 1.0)],
        forward: -1.0,
        standing: 107.0,
    },
    GaitJoint {
        name: "stifle",
        fore: false,
        segments: &[("tibia", 1.0)],
        forward: 1.0,
        standing: 145.0,
    },
    GaitJoint {
        name: "tarsus",
        fore: false,
        segments: &[("tarsus", 1.0)],
        forward: -1.0,
        standing: 155.0,
    },
    GaitJoint {
        name: "fetlock",
        fore: false,
        segments: &[("hind_p1", 1.0)],
        forward: 1.0,
        standing: 200.0,
    },
    GaitJoint {
        name: "pastern",
        fore: false,
        segments: &[("hind_p2", 1.0)],
        forward: 1.0,
        standing: 180.0,
    },
    GaitJoint {
        name: "coffin",
        fore: false,
        segments: &[("hind_p3", 1.0)],
        forward: 1.0,
        standing: 185.0,
    },
];

/// Phases of the keyframe columns (fractions of the limb's stride, 0 = hoof contact).
const PHASES: [f64; 14] = [
    0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.65, 0.7, 0.75, 0.8, 0.85, 0.9, 0.95,
];

/// The table of §5.2, degrees, in the order of [`JOINTS`] (the 100 % column equals 0 %).
#[rustfmt::skip]
const TABLE: [[f64; 14]; 12] = [
    [122.0, 120.0, 117.0, 114.0, 111.0, 107.0, 102.0, 100.0, 100.0, 102.0, 106.0, 112.0, 118.0, 121.0], // fore shoulder
    [142.0, 145.0, 148.0, 151.0, 153.0, 152.0, 145.0, 136.0, 123.0, 111.0, 108.0, 115.0, 128.0, 138.0], // fore elbow
    [180.0, 181.0, 182.0, 183.0, 184.0, 183.0, 170.0, 150.0, 125.0, 108.0, 112.0, 135.0, 165.0, 178.0], // fore carpus
    [195.0, 208.0, 215.0, 216.0, 214.0, 205.0, 185.0, 165.0, 150.0, 148.0, 155.0, 170.0, 185.0, 193.0], // fore fetlock
    [180.0, 182.0, 184.0, 185.0, 185.0, 183.0, 178.0, 174.0, 172.0, 172.0, 174.0, 177.0, 179.0, 180.0], // fore pastern
    [185.0, 188.0, 190.0, 192.0, 195.0, 200.0, 190.0, 170.0, 155.0, 152.0, 158.0, 168.0, 178.0, 183.0], // fore coffin
    [ 90.0,  94.0,  98.0, 102.0, 106.0, 110.0, 113.0, 112.0, 108.0, 102.0,  96.0,  91.0,  88.0,  88.0], // hind hip
    [145.0, 142.0, 143.0, 147.0, 151.0, 155.0, 152.0, 142.0, 130.0, 122.0, 120.0, 125.0, 135.0, 142.0], // hind stifle
    [158.0, 152.0, 150.0, 152.0, 156.0, 160.0, 158.0, 148.0, 135.0, 125.0, 122.0, 128.0, 142.0, 153.0], // hind tarsus
    [195.0, 205.0, 210.0, 211.0, 208.0, 200.0, 182.0, 165.0, 152.0, 150.0, 156.0, 170.0, 185.0, 192.0], // hind fetlock
    [180.0, 181.0, 183.0, 184.0, 184.0, 182.0, 178.0, 175.0, 173.0, 173.0, 175.0, 177.0, 179.0, 180.0], // hind pastern
    [185.0, 187.0, 189.0, 191.0, 194.0, 198.0, 188.0, 170.0, 158.0, 155.0, 160.0, 170.0, 178.0, 183.0], // hind coffin
];

/// The walk's joint curves: one periodic spline per row of the table.
#[derive(Clone, Debug)]
pub struct WalkCurves {
    splines: Vec<Option<PeriodicSpline>>,
}

impl WalkCurves {
    /// The splines of the §5.2 table.
    pub fn new() -> WalkCurves {
        // Every row has 14 increasing knots in [0, 1), so each spline exists; a row that
        // did not would read as NaN rather than shift the rows after it.
        let splines = TABLE
            .iter()
            .map(|row| {
                let knots: Vec<(f64, f64)> =
                    PHASES.iter().copied().zip(row.iter().copied()).collect();
                PeriodicSpline::new(&knots)
            })
            .collect();
        WalkCurves { splines }
    }

    /// The angle of joint `j` (an index into [`JOINTS`]) at limb phase `phase`, degrees.
    pub fn angle(&self, j: usize, phase: f64) -> f64 {
        self.splines
            .get(j)
            .and_then(Option::as_ref)
            .map_or(f64::NAN, |s| s.at(phase))
    }
}

impl Default for WalkCurves {
    fn default() -> Self {
        WalkCurves::new()
    }
}

/// Withers height of the reference horse of §5.1's stride time (160–165 cm), metres.
pub const REFERENCE_HEIGHT: f64 = 1.625;
/// Its walk stride time, seconds (§5.1: 1.1–1.2 s).
pub const REFERENCE_STRIDE: f64 = 1.15;

/// Stride time for a horse of withers height `height` (metres): T ∝ √h at equal Froude
/// number (§5.1, dynamic similarity).
pub fn stride_seconds(height: f64) -> f64 {
    REFERENCE_STRIDE * (height.max(0.05) / REFERENCE_HEIGHT).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn the_splines_pass_through_every_keyframe_and_wrap() {
        let c = WalkCurves::new();
        assert_eq!(c.splines.len(), JOINTS.len());
        for (j, row) in TABLE.iter().enumerate() {
            for (p, v) in PHASES.iter().zip(row) {
                assert!((c.angle(j, *p) - v).abs() < 1e-9, "{j} {p}");
            }
            assert!((c.angle(j, 1.0) - row[0]).abs() < 1e-9);
        }
    }

    #[test]
    fn the_splines_are_smooth_across_the_wrap() {
        let c = WalkCurves::new();
        let h = 1e-4;
        for j in 0..JOINTS.len() {
            let slope = |t: f64| (c.angle(j, t + h) - c.angle(j, t - h)) / (2.0 * h);
            assert!((slope(1.0 - 1e-7) - slope(1e-7)).abs() < 0.5, "row {j}");
        }
    }

    #[test]
    fn stride_time_scales_with_the_square_root_of_height() {
        assert!((stride_seconds(REFERENCE_HEIGHT) - REFERENCE_STRIDE).abs() < 1e-12);
        let shetland = stride_seconds(1.0);
        assert!((0.88..=1.0).contains(&shetland), "{shetland}");
    }

    #[test]
    fn footfalls_follow_the_lateral_sequence() {
        // At 10 % the left hind and (from the previous stride) the right fore and right
        // hind stance overlap: three feet down.
        let down = |t: f64| Limb::ALL.iter().filter(|l| l.in_stance(t)).count();
        assert_eq!(down(0.1), 3);
        for k in 0..100 {
            let n = down(k as f64 / 100.0);
            assert!((2..=3).contains(&n), "{k}: {n} feet down");
        }
    }

    proptest! {
        #[test]
        fn a_spline_reproduces_a_constant_and_stays_near_a_sine(n in 4usize..20, c in -50.0f64..50.0, t in -3.0f64..3.0) {
            let knots: Vec<(f64, f64)> = (0..n).map(|i| (i as f64 / n as f64, c)).collect();
            let s = PeriodicSpline::new(&knots).unwrap();
            prop_assert!((s.at(t) - c).abs() < 1e-9);
            let tau = std::f64::consts::TAU;
            let knots: Vec<(f64, f64)> = (0..n).map(|i| { let x = i as f64 / n as f64; (x, (tau * x).sin()) }).collect();
            let s = PeriodicSpline::new(&knots).unwrap();
            let err = (s.at(t) - (tau * t).sin()).abs();
            prop_assert!(err < 0.6 / (n * n) as f64 + 1e-9, "n {} err {}", n, err);
        }
    }
}
