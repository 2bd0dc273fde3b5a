//! How well the morphed model fits its input (§5.1), marker by marker and measurement by
//! measurement, so that a misplaced marker or a mistyped measurement is found while the
//! animal is still there.
//!
//! Each marker gets its residual (the morphed marker vertex against the measured point)
//! and its leave-one-out residual: morph again without it, and see how far the model puts
//! it from where it was measured. A marker is flagged when its leave-one-out residual
//! stands out from the others' (median plus [`Flagging::spread`] robust standard
//! deviations, never below [`Flagging::floor_pct`] of body length), and the reason names
//! the likely slip: another landmark digitized, a left/right swap, a unit.

use crate::model::Canonical;
use crate::morph::fit::Similarity;
use crate::morph::skin::{SkinRbf, Targets};
use crate::morph::{self, ComponentMorph};
use anyhow::Context as _;
use glam::DVec3;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// One marker's fit.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct MarkerFit {
    /// Protocol id.
    pub id: String,
    /// Measured position, world frame, metres (the estimate for an estimated marker).
    pub measured: [f64; 3],
    /// The morphed model's marker vertex.
    pub fitted: [f64; 3],
    /// Distance between the two, metres.
    pub residual_m: f64,
    /// Distance between the measured point and where the morph without this marker puts
    /// it, metres; null for estimated markers.
    pub loo_residual_m: Option<f64>,
    /// Whether it was estimated rather than measured.
    pub estimated: bool,
    /// Whether it does not fit the others.
    pub flagged: bool,
    /// Why it is flagged, and what likely happened.
    pub reason: Option<String>,
}

/// One tape measurement's fit.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct MeasurementFit {
    /// Protocol id.
    pub id: String,
    /// As entered, metres.
    pub entered_m: f64,
    /// Taken again on the morphed model (girths on its skin), metres.
    pub remeasured_m: Option<f64>,
    /// (remeasured − entered) / entered, percent.
    pub difference_pct: Option<f64>,
    /// Taken on the morph from all the other measurements, metres.
    pub predicted_m: Option<f64>,
    /// Whether it is inconsistent with the others.
    pub flagged: bool,
    /// Why it is flagged.
    pub reason: Option<String>,
    /// The parameters of the morph it moved to be met on the skin
    /// ([`crate::morph::sheet_fit`]), each with its factor; empty for a measurement the fit
    /// has no lever for (it keeps what the others imply).
    #[serde(default)]
    pub moved: Vec<crate::morph::sheet_fit::MovedParameter>,
}

/// When a leave-one-out residual stands out.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Flagging {
    /// Robust standard deviations (1.4826 × median absolute deviation) above the median.
    pub spread: f64,
    /// Never flag below this, percent of body length.
    pub floor_pct: f64,
    /// Tape: never flag a measurement within this many percent of its prediction.
    pub tape_floor_pct: f64,
}

impl Default for Flagging {
    fn default() -> Self {
        Flagging {
            spread: 6.0,
            floor_pct: 3.0,
            tape_floor_pct: 35.0,
        }
    }
}

/// Median and robust standard deviation (1.4826 × median absolute deviation) of `v`.
pub(crate) fn robust(v: &[f64]) -> (f64, f64) {
    let med = median(v);
    let dev: Vec<f64> = v.iter().map(|x| (x - med).abs()).collect();
    (med, 1.4826 * median(&dev))
}

fn median(v: &[f64]) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let n = s.len();
    if n % 2 == 1 {
        s[n / 2]
    } else {
        0.5 * (s[n / 2 - 1] + s[n / 2])
    }
}

/// The threshold above which a value of `v` stands out.
fn threshold(v: &[f64], spread: f64, floor: f64) -> f64 {
    let (med, sd) = robust(v);
    (med + spread * sd).max(floor)
}

/// Where the model puts each measured marker when it is left out: morph again from the
/// others (same world frame, so the frames compare) and take its marker vertex. `None`
/// for estimated markers.
pub fn leave_one_out(
    canonical: &Canonical,
    rbf: &SkinRbf,
    m: &ComponentMorph,
) -> Vec<Option<DVec3>> {
    let all: Vec<usize> = (0..m.markers.len()).collect();
    leave_out(canonical, rbf, m, &all, &[])
}

/// [`leave_one_out`] for the markers `which`, each also without the markers `exclude`.
fn leave_out(
    canonical: &Canonical,
    rbf: &SkinRbf,
    m: &ComponentMorph,
    which: &[usize],
    exclude: &[usize],
) -> Vec<Option<DVec3>> {
    let mut measured: Vec<Option<DVec3>> = canonical
        .markers
        .iter()
        .zip(&m.markers)
        .map(|(k, p)| (!m.estimated.contains(&k.id)).then_some(*p))
        .collect();
    // An estimated marker has nothing measured to compare a prediction with.
    let was_measured: Vec<bool> = measured.iter().map(Option::is_some).collect();
    for &e in exclude {
        if let Some(x) = measured.get_mut(e) {
            *x = None;
        }
    }
    let n = measured.len();
    (0..n)
        .into_par_iter()
        .map(|i| {
            if !which.contains(&i) || !was_measured[i] {
                return None;
            }
            m.markers.get(i)?;
            let mut target = measured.clone();
            target[i] = None;
            let mi = morph::from_aligned(canonical, &target).ok()?;
            rbf.marker(i, &Targets::of(&mi.model, &mi.markers)).ok()
        })
        .collect()
}

/// The per-marker report of a marker morph with its skin: residuals, leave-one-out
/// residuals and flags. A bad marker also spoils its neighbours' predictions, so flags
/// are settled worst first: once the worst is flagged, the other suspects are predicted
/// again without it (and their leave-one-out residuals are those), until none stands out.
pub fn marker_fits(
    canonical: &Canonical,
    rbf: &SkinRbf,
    m: &ComponentMorph,
    flagging: Flagging,
) -> Vec<MarkerFit> {
    let mut loo = leave_one_out(canonical, rbf, m);
    let residual = |loo: &[Option<DVec3>], i: usize| loo[i].map(|q| q.distance(m.markers[i]));
    let values: Vec<f64> = (0..loo.len()).filter_map(|i| residual(&loo, i)).collect();
    let bl = m.model.body_length().abs().max(1e-9);
    let limit = threshold(&values, flagging.spread, flagging.floor_pct * bl / 100.0);
    let over = |loo: &[Option<DVec3>], pool: &[usize]| {
        let mut v: Vec<(usize, f64)> = pool
            .iter()
            .filter_map(|&i| residual(loo, i).filter(|r| *r > limit).map(|r| (i, r)))
            .collect();
        v.sort_by(|a, b| b.1.total_cmp(&a.1));
        v.into_iter().map(|(i, _)| i).collect::<Vec<_>>()
    };
    let all: Vec<usize> = (0..loo.len()).collect();
    let mut suspects = over(&loo, &all);
    let mut flagged: Vec<usize> = Vec::new();
    while let Some((&worst, rest)) = suspects.split_first() {
        flagged.push(worst);
        if rest.is_empty() {
            break;
        }
        let again = leave_out(canonical, rbf, m, rest, &flagged);
        for &i in rest {
            loo[i] = again[i];
        }
        suspects = over(&loo, rest);
    }
    let mut rows = markers(m, &loo);
    let values: Vec<f64> = rows.iter().filter_map(|r| r.loo_residual_m).collect();
    let (med, _) = robust(&values);
    for &i in &flagged {
        rows[i].flagged = true;
        rows[i].reason = Some(explain(i, m, &loo, med, &flagged));
    }
    rows
}

/// The per-marker rows of a morph with its skin (`m.model.markers` on the skin), with
/// the leave-one-out predictions `loo` (empty for none), not yet flagged.
pub fn markers(m: &ComponentMorph, loo: &[Option<DVec3>]) -> Vec<MarkerFit> {
    let rows: Vec<MarkerFit> = m
        .model
        .markers
        .iter()
        .zip(&m.markers)
        .enumerate()
        .map(|(i, (k, p))| {
            let estimated = m.estimated.contains(&k.id);
            MarkerFit {
                id: k.id.clone(),
                measured: p.to_array(),
                fitted: k.position.to_array(),
                residual_m: k.position.distance(*p),
                loo_residual_m: if estimated {
                    None
                } else {
                    loo.get(i).copied().flatten().map(|q| q.distance(*p))
                },
                estimated,
                flagged: false,
                reason: None,
            }
        })
        .collect();
    rows
}

/// The likely cause of marker `i`'s misfit.
fn explain(
    i: usize,
    m: &ComponentMorph,
    loo: &[Option<DVec3>],
    typical: f64,
    flagged: &[usize],
) -> String {
    let ids = crate::protocol::markers();
    let measured = m.markers[i];
    let r = loo[i].map_or(0.0, |q| q.distance(measured));
    let cm = |x: f64| x * 100.0;
    let head = format!(
        "{:.1} cm from where the other markers put it ({:.0}x the typical {:.1} cm)",
        cm(r),
        r / typical.max(1e-6),
        cm(typical)
    );
    // A left/right swap: each point sits where its twin should be.
    if let Some(j) = morph::align::twin(&ids[i].id).and_then(|t| morph::align::index(&t))
        && flagged.contains(&j)
        && let (Some(pi), Some(pj)) = (loo[i], loo[j])
    {
        let crossed = measured.distance(pj).max(m.markers[j].distance(pi));
        if crossed < 0.5 * r {
            return format!("{head}; left/right swap with {}?", ids[j].id);
        }
    }
    // A unit slip: the point read in another unit lands where it should be.
    if let Some(pi) = loo[i]
        && let Some((factor, d)) = unit_slip(m.world_from_input, measured, pi)
        && d < 0.3 * r
    {
        return format!(
            "{head}; a unit slip? scaled by {factor} it would be {:.1} cm off",
            cm(d)
        );
    }
    // Another landmark digitized: the point sits where a different marker should be.
    let nearest = (0..loo.len())
        .filter(|&j| j != i)
        .map(|j| {
            (
                j,
                measured.distance(loo[j].unwrap_or(m.model.markers[j].position)),
            )
        })
        .min_by(|a, b| a.1.total_cmp(&b.1));
    if let Some((j, d)) = nearest
        && d < 0.5 * r
    {
        return format!(
            "{head}; it is {:.1} cm from where {} should be: digitized {} instead?",
            cm(d),
            ids[j].id,
            ids[j].id
        );
    }
    head
}

/// The unit factor (among mm, cm, m, in) that best maps the measured point onto the
/// prediction in the digitizer's frame, and the distance left.
fn unit_slip(
    world_from_input: Similarity,
    measured: DVec3,
    predicted: DVec3,
) -> Option<(f64, f64)> {
    let inv = |q: DVec3| {
        world_from_input.rotation.inverse() * (q - world_from_input.translation)
            / world_from_input.scale
    };
    let (mi, pi) = (inv(measured), inv(predicted));
    const FACTORS: [f64; 10] = [
        10.0,
        0.1,
        100.0,
        0.01,
        1000.0,
        0.001,
        25.4,
        1.0 / 25.4,
        2.54,
        1.0 / 2.54,
    ];
    FACTORS
        .iter()
        .map(|&k| (k, (mi * k).distance(pi) * world_from_input.scale))
        .min_by(|a, b| a.1.total_cmp(&b.1))
}

/// The per-measurement report of a tape morph: `entered` in protocol order (metres),
/// `remeasured` on the morphed model with its skin, `predicted` from the morphs without
/// each measurement ([`tape_fits`] computes them).
pub fn measurements(
    entered: &[Option<f64>],
    remeasured: &[Option<f64>],
    predicted: &[Option<f64>],
    flagging: Flagging,
) -> Vec<MeasurementFit> {
    let info = crate::protocol::tape();
    let mut rows: Vec<MeasurementFit> = Vec::new();
    for (k, t) in info.iter().enumerate() {
        let Some(e) = entered.get(k).copied().flatten() else {
            continue;
        };
        let r = remeasured.get(k).copied().flatten();
        rows.push(MeasurementFit {
            id: t.id.clone(),
            entered_m: e,
            remeasured_m: r,
            difference_pct: r.map(|r| 100.0 * (r - e) / e),
            predicted_m: predicted.get(k).copied().flatten(),
            flagged: false,
            reason: None,
            moved: Vec::new(),
        });
    }
    let off = |r: &MeasurementFit| r.predicted_m.map(|p| 100.0 * (r.entered_m - p).abs() / p);
    let values: Vec<f64> = rows.iter().filter_map(off).collect();
    let (med, _) = robust(&values);
    let limit = threshold(&values, flagging.spread, flagging.tape_floor_pct);
    for r in &mut rows {
        let (Some(d), Some(p)) = (off(r), r.predicted_m) else {
            continue;
        };
        if d > limit {
            r.flagged = true;
            let ratio = r.entered_m / p;
            let slip = [
                (2.54, "in entered as cm?"),
                (1.0 / 2.54, "cm entered as in?"),
                (10.0, "mm/cm slip?"),
                (0.1, "cm/mm slip?"),
            ]
            .iter()
            .find(|(k, _)| (ratio / k - 1.0).abs() < 0.08)
            .map(|(_, s)| format!("; {s}"))
            .unwrap_or_default();
            r.reason = Some(format!(
                "entered {:.1} cm, the other measurements give {:.1} cm ({:+.0} %, typical {:.0} %){slip}",
                r.entered_m * 100.0,
                p * 100.0,
                100.0 * (r.entered_m - p) / p,
                med
            ));
        }
    }
    rows
}

/// The per-measurement report of a tape morph, flags settled worst first as for markers
/// ([`marker_fits`]): a wrong head length also spoils the head width predicted from it.
pub fn tape_fits(
    canonical: &Canonical,
    rbf: &SkinRbf,
    entered: &[Option<f64>],
    remeasured: &[Option<f64>],
    flagging: Flagging,
) -> Vec<MeasurementFit> {
    let all: Vec<usize> = (0..entered.len()).collect();
    let mut predicted = tape_leave_out(canonical, rbf, entered, &all, &[]);
    let mut excluded: Vec<usize> = Vec::new();
    loop {
        let rows = measurements(entered, remeasured, &predicted, flagging);
        let info = crate::protocol::tape();
        let index = |id: &str| info.iter().position(|t| t.id == id);
        let mut suspects: Vec<(usize, f64)> = rows
            .iter()
            .filter(|r| r.flagged)
            .filter_map(|r| Some((index(&r.id)?, r.predicted_m?)))
            .filter(|(k, _)| !excluded.contains(k))
            .map(|(k, p)| (k, (entered[k].unwrap_or(p) - p).abs() / p))
            .collect();
        suspects.sort_by(|a, b| b.1.total_cmp(&a.1));
        if suspects.len() < 2 {
            return rows;
        }
        // The culprit is the suspect whose removal clears the most of the others (the
        // largest deviation is not: a head width predicted from a wrong head length can be
        // further off than the head length itself).
        let keys: Vec<usize> = suspects.iter().map(|s| s.0).collect();
        let mut best: Option<(usize, usize, Vec<Option<f64>>)> = None;
        for &c in &keys {
            let rest: Vec<usize> = keys.iter().copied().filter(|&k| k != c).collect();
            let mut ex = excluded.clone();
            ex.push(c);
            let again = tape_leave_out(canonical, rbf, entered, &rest, &ex);
            let mut trial = predicted.clone();
            for &k in &rest {
                trial[k] = again[k];
            }
            let left = measurements(entered, remeasured, &trial, flagging)
                .iter()
                .filter(|r| r.flagged && index(&r.id).is_some_and(|k| rest.contains(&k)))
                .count();
            if best.as_ref().is_none_or(|b| left < b.1) {
                best = Some((c, left, trial));
            }
        }
        let Some((c, _, trial)) = best else {
            return rows;
        };
        excluded.push(c);
        predicted = trial;
    }
}

/// Each measurement of `which` as the morph from all the others (and without `exclude`)
/// measures it, girths on the morphed skin: what it should have been if it is the odd one
/// out.
fn tape_leave_out(
    canonical: &Canonical,
    rbf: &SkinRbf,
    entered: &[Option<f64>],
    which: &[usize],
    exclude: &[usize],
) -> Vec<Option<f64>> {
    let info = crate::protocol::tape();
    let mut base = entered.to_vec();
    for &e in exclude {
        if let Some(x) = base.get_mut(e) {
            *x = None;
        }
    }
    // A girth is taken on the skin, interpolated where the girths are taken.
    let girths: Vec<bool> = (0..entered.len()).map(|k| which.contains(&k)).collect();
    let stations = morph::sheet_fit::Stations::new(canonical, &girths);
    (0..entered.len())
        .into_par_iter()
        .map(|k| {
            if !which.contains(&k) {
                return None;
            }
            entered[k]?;
            let mut t = base.clone();
            t[k] = None;
            let mk = morph::from_tape(canonical, &t).ok()?;
            if info.get(k).is_some_and(|i| i.kind == "girth") {
                stations.measure(rbf, &mk).ok()?.get(k).copied().flatten()
            } else {
                crate::measure::linear(&mk.model).get(k).copied().flatten()
            }
        })
        .collect()
}

/// The largest magnitude of any number a morph report holds (metres, percent, milliseconds).
pub const REPORT_NUMBER_MAX: f64 = 1e9;

/// Checks the numbers of a report read back from disk: each finite and within
/// [`REPORT_NUMBER_MAX`], and every r.m.s. non-negative, so an edited file fails with the
/// field's path instead of printing `-inf`.
pub fn check_numbers(v: &serde_json::Value) -> Result<(), String> {
    fn walk(v: &serde_json::Value, path: &mut String) -> Result<(), String> {
        match v {
            serde_json::Value::Number(n) => {
                let x = n.as_f64().unwrap_or(f64::NAN);
                let negative_rms =
                    path.rsplit('.').next().is_some_and(|k| k.contains("rms")) && x < 0.0;
                if !x.is_finite() || x.abs() > REPORT_NUMBER_MAX || negative_rms {
                    return Err(format!(
                        "field `{path}`: {x:e} is not a value a morph reports"
                    ));
                }
                Ok(())
            }
            serde_json::Value::Array(a) => a.iter().enumerate().try_for_each(|(k, x)| {
                let len = path.len();
                path.push_str(&format!("[{k}]"));
                let r = walk(x, path);
                path.truncate(len);
                r
            }),
            serde_json::Value::Object(o) => o.iter().try_for_each(|(k, x)| {
                let len = path.len();
                if !path.is_empty() {
                    path.push('.');
                }
                path.push_str(&crate::clip::line(k));
                let r = walk(x, path);
                path.truncate(len);
                r
            }),
            _ => Ok(()),
        }
    }
    walk(v, &mut String::new())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn robust_statistics_ignore_one_outlier() {
        let mut v: Vec<f64> = (0..40).map(|i| 1.0 + 0.01 * i as f64).collect();
        let (m0, s0) = robust(&v);
        v.push(1000.0);
        let (m1, s1) = robust(&v);
        assert!((m0 - m1).abs() < 0.01 && (s0 - s1).abs() < 0.02);
        assert!(threshold(&v, 6.0, 0.0) < 10.0);
        assert_eq!(threshold(&v, 6.0, 50.0), 50.0);
        assert_eq!(median(&[]), 0.0);
        assert_eq!(median(&[3.0, 1.0]), 2.0);
    }

    #[test]
    fn unit_slip_finds_the_factor() {
        let w = Similarity::IDENTITY;
        let p = DVec3::new(0.3, 0.5, -0.2);
        let (k, d) = unit_slip(w, p / 10.0, p).unwrap();
        assert_eq!(k, 10.0);
        assert!(d < 1e-12);
        let (k, _) = unit_slip(w, p * 25.4, p).unwrap();
        assert!((k - 1.0 / 25.4).abs() < 1e-12);
    }

    /// A pastern (one marker on P1) turned off the truth counts among the segments with a
    /// joint rule, not among those whose own markers fix their turn; a hoof (two) in both.
    #[test]
    fn the_angles_of_segments_carrying_two_markers_are_compared_apart() {
        use crate::anim::pose::{Pose, baked};
        let c = crate::glb::test_canonical();
        let turned = |name: &str| {
            let mut pose = Pose::rest(c);
            pose.flex(c, c.segment(name).expect("segment"), 0.1);
            baked(c, &pose.world(c), c.skin.mesh.positions.clone())
        };
        for (name, carried) in [("r_fore_p1", false), ("r_fore_p3", true)] {
            let t = super::compare_to_truth(&turned(name), c, c).expect("comparison");
            let (all, own) = (
                t.joint_angle_deg.expect("all"),
                t.carried_angle_deg.expect("own"),
            );
            assert_eq!(all.worst.0, name);
            assert!((all.worst.1 - 0.1f64.to_degrees()).abs() < 1e-6, "{all:?}");
            assert_eq!(own.worst.0 == name, carried, "{own:?}");
            assert_eq!(own.worst.1 > 1.0, carried, "{own:?}");
        }
    }

    #[test]
    fn a_mistyped_measurement_is_flagged_with_its_prediction() {
        let n = crate::protocol::tape().len();
        let entered: Vec<Option<f64>> = (0..n).map(|k| Some(0.5 + 0.03 * k as f64)).collect();
        let mut predicted: Vec<Option<f64>> = entered
            .iter()
            .enumerate()
            .map(|(k, e)| e.map(|e| e * (1.0 + 0.02 * ((k % 5) as f64 - 2.0))))
            .collect();
        let mut typo = entered.clone();
        typo[3] = Some(entered[3].unwrap() * 24.0 / 42.0);
        predicted[3] = entered[3];
        let rows = measurements(&typo, &vec![None; n], &predicted, Flagging::default());
        let flagged: Vec<&str> = rows
            .iter()
            .filter(|r| r.flagged)
            .map(|r| r.id.as_str())
            .collect();
        assert_eq!(flagged, [crate::protocol::tape()[3].id.as_str()]);
        let rows = measurements(&entered, &vec![None; n], &predicted, Flagging::default());
        assert!(rows.iter().all(|r| !r.flagged));
    }
}

/// Stage timings of a morph, milliseconds.
#[derive(Clone, Debug, Default, Serialize, Deserialize, PartialEq)]
pub struct Timings {
    /// The component morph (§3); for a tape sheet, every step of its fit
    /// ([`crate::morph::sheet_fit`]), the stations' skin interpolations included.
    pub components: f64,
    /// The skin morph (§4): zone systems factorised, solved and evaluated.
    pub skin: f64,
    /// The components settled inside the skin ([`crate::model::containment::settle`]).
    #[serde(default)]
    pub settle: f64,
    /// This report: residuals, leave-one-out morphs, re-measurement.
    pub report: f64,
    /// The rest state (§7): the horse stood as the canonical stands, skin included.
    #[serde(default)]
    pub rest: f64,
    /// Everything, reading and writing included.
    pub total: f64,
}

/// How the skin was interpolated, as recorded in the report.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct SkinSettings {
    /// Kernel name.
    pub kernel: String,
    /// Its shape s, metres (canonical space).
    pub shape_m: f64,
    /// Whether the interpolants have an affine part.
    pub affine: bool,
    /// Whether the markers were in the feature set.
    pub include_markers: bool,
    /// How much the soft tissue's and muscles' feature points were smoothed (0: met
    /// exactly, the paper's way); absent in reports written before it was recorded.
    #[serde(default)]
    pub smoothing: f64,
}

/// A synthetic target's truth against the morph.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct TruthComparison {
    /// Joint centres, r.m.s. over all segments, % of the true body length.
    pub joint_rms_pct: f64,
    /// Joint centres with markers of their own (a joint rule), r.m.s., %.
    pub ruled_joint_rms_pct: f64,
    /// The worst segment and its error, %.
    pub worst: (String, f64),
    /// Skin vertices against the truth's (same topology), r.m.s., %; null without skin
    /// or when the truth's skin has its own topology (a posed target).
    pub skin_rms_pct: Option<f64>,
    /// The skin against the truth's skin by surface distance both ways, % of the true
    /// body length (mean, 99th percentile, max), the tail left out (no marker says where
    /// it hangs); null without skin or with the same topology.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub skin_distance_pct: Option<crate::geometry::distance::SurfaceDistance>,
    /// Joint turns against the truth's, degrees, over the segments with markers of their
    /// own (a joint rule): the worst segment and its error, and the r.m.s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub joint_angle_deg: Option<AngleError>,
    /// The same over the segments that carry two or more markers themselves (the digits
    /// and cannons carry one each and are left out; the atlas and the neck's links with a
    /// left-right pair are in, though a pair cannot see a flexion about the line between
    /// its markers).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub carried_angle_deg: Option<AngleError>,
}

/// Joint angle errors against a truth.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct AngleError {
    /// R.m.s. over the segments compared, degrees.
    pub rms: f64,
    /// The worst segment and its error, degrees.
    pub worst: (String, f64),
}

/// report.json: everything about one morph.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct MorphReport {
    /// `markers` or `tape`.
    pub input: String,
    /// The input file.
    pub source: String,
    /// Point of shoulder to point of buttock on the morphed model.
    pub body_length_m: f64,
    /// Overall scale relative to the canonical.
    pub scale: f64,
    /// R.m.s. residual over the measured markers, metres.
    pub rms_marker_error_m: f64,
    /// The same, % of body length.
    pub rms_marker_error_pct: f64,
    /// Largest residual of a measured marker, metres.
    pub max_marker_error_m: f64,
    /// Ids of flagged markers and measurements.
    pub flagged: Vec<String>,
    /// Marker ids estimated rather than measured.
    pub estimated: Vec<String>,
    /// Timings.
    pub timings_ms: Timings,
    /// The skin interpolation.
    pub skin: SkinSettings,
    /// Conformational scale values applied.
    pub scales: Vec<crate::morph::AppliedScale>,
    /// Per marker, protocol order.
    pub markers: Vec<MarkerFit>,
    /// For tape input: per measurement entered.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub measurements: Vec<MeasurementFit>,
    /// With a synthetic target's truth.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub truth: Option<TruthComparison>,
    /// How each joint is turned from the canonical's standing angle (§7), parents first.
    #[serde(default)]
    pub posture: Vec<crate::morph::posture::JointAngle>,
    /// Whether the morphed skin is whole: torn edges and new folds against the canonical's.
    #[serde(default)]
    pub skin_quality: crate::morph::skin_quality::SkinQuality,
    /// How far the morphed components reach outside the morphed skin; measured for the
    /// files a morph writes ([`MorphReport::measure_components`]), not for the capture
    /// screen's background morphs, where its third of a second would slow every capture.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub components_outside: Option<crate::model::containment::ComponentsOutside>,
    /// How the components were settled inside the morphed skin before it was measured
    /// ([`crate::model::containment::settle`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub settled: Option<crate::model::containment::Settled>,
    /// For tape input: how many morphs the fit to the sheet ran
    /// ([`crate::morph::sheet_fit`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sheet_fit_steps: Option<usize>,
    /// The horse's weight from the morphed skin's volume and by the girth and length
    /// formula ([`crate::weight`]); the formula takes the heart girth and body length
    /// entered on a tape sheet, else as measured on the skin.
    #[serde(default, rename = "weight_kg", skip_serializing_if = "Option::is_none")]
    pub weight: Option<crate::weight::WeightEstimate>,
}

impl MorphReport {
    /// Measures the components of `model` (the morph reported on) against its skin into
    /// `components_outside`, its time added to the report's.
    pub fn measure_components(&mut self, model: &crate::model::Canonical) {
        let t = std::time::Instant::now();
        self.components_outside = Some(crate::model::containment::components_outside(model));
        self.timings_ms.report += t.elapsed().as_secs_f64() * 1e3;
    }

    /// The residual statistics over the measured markers (all, when none is measured).
    pub fn summarise(&mut self) {
        let measured: Vec<f64> = self
            .markers
            .iter()
            .filter(|r| !r.estimated)
            .map(|r| r.residual_m)
            .collect();
        let pool: Vec<f64> = if measured.is_empty() {
            self.markers.iter().map(|r| r.residual_m).collect()
        } else {
            measured
        };
        let n = pool.len().max(1) as f64;
        self.rms_marker_error_m = (pool.iter().map(|r| r * r).sum::<f64>() / n).sqrt();
        self.rms_marker_error_pct = 100.0 * self.rms_marker_error_m / self.body_length_m.max(1e-9);
        self.max_marker_error_m = pool.iter().copied().fold(0.0, f64::max);
        self.flagged = self
            .markers
            .iter()
            .filter(|r| r.flagged)
            .map(|r| r.id.clone())
            .chain(
                self.measurements
                    .iter()
                    .filter(|r| r.flagged)
                    .map(|r| r.id.clone()),
            )
            .collect();
    }

    /// The text form (`canter report DIR`, report.txt): the summary, then a table of the
    /// markers sorted by leave-one-out residual, flagged rows first, then the measurements.
    pub fn text(&self) -> String {
        use std::fmt::Write as _;
        let mut s = String::new();
        let cm = |m: f64| m * 100.0;
        let _ = writeln!(
            s,
            "{} ({}): body length {:.3} m, scale {:.3}",
            self.source, self.input, self.body_length_m, self.scale
        );
        match self.sheet_fit_steps {
            // Every marker of a tape morph is estimated: what counts is the sheet.
            Some(steps) => {
                let worst = self
                    .measurements
                    .iter()
                    .filter_map(|r| r.difference_pct)
                    .fold(0.0f64, |w, d| w.max(d.abs()));
                let _ = writeln!(
                    s,
                    "fitted to the sheet in {steps} morphs: {} measurements taken again on the skin, the furthest {worst:.2} % from its entry; {} flagged",
                    self.measurements.len(),
                    self.flagged.len()
                );
            }
            None => {
                let _ = writeln!(
                    s,
                    "marker r.m.s. {:.1} mm ({:.2} % of body length), max {:.1} mm; {} flagged, {} estimated",
                    self.rms_marker_error_m * 1e3,
                    self.rms_marker_error_pct,
                    self.max_marker_error_m * 1e3,
                    self.flagged.len(),
                    self.estimated.len()
                );
            }
        }
        let _ = writeln!(
            s,
            "skin: {} kernel, s = {:.3} m, {}, markers {}in the feature set, {}",
            self.skin.kernel,
            self.skin.shape_m,
            if self.skin.affine {
                "affine part"
            } else {
                "no affine part"
            },
            if self.skin.include_markers {
                ""
            } else {
                "not "
            },
            if self.skin.smoothing > 0.0 {
                format!("soft tissue smoothed by {}", self.skin.smoothing)
            } else {
                "every feature point met exactly".to_string()
            }
        );
        let t = &self.timings_ms;
        let _ = writeln!(
            s,
            "timings: components {:.1} ms, skin {:.1} ms, settle {:.1} ms, report {:.1} ms, rest state {:.1} ms, total {:.0} ms",
            t.components, t.skin, t.settle, t.report, t.rest, t.total
        );
        if self.weight.is_none() && self.body_length_m < crate::weight::MIN_BODY_LENGTH_M {
            let _ = writeln!(
                s,
                "weight: not estimated: a body {:.1} cm long is a scale model, not a horse",
                self.body_length_m * 100.0
            );
        }
        if let Some(w) = &self.weight {
            let _ = writeln!(
                s,
                "weight: {:.0} kg from the skin's volume ({:.3} m³ at {:.0} kg/m³), {:.0} kg by girth² × length / 11880 (girth {:.1} cm, length {:.1} cm); {:+.0} % apart",
                w.from_volume_kg,
                w.volume_m3,
                crate::weight::DENSITY_KG_M3,
                w.from_formula_kg,
                w.girth_m * 100.0,
                w.length_m * 100.0,
                w.difference_pct
            );
        }
        if let Some(o) = &self.components_outside {
            let _ = writeln!(s, "components outside the skin: {}", o.describe());
        }
        if let Some(c) = &self.settled {
            let _ = writeln!(s, "components settled inside the skin: {}", c.describe());
        }
        let q = &self.skin_quality;
        let _ = writeln!(
            s,
            "skin quality: {} torn edges, {} new folds, largest edge ratio {:.1}{}",
            q.torn_edges,
            q.new_folds,
            q.max_edge_ratio,
            if q.whole() {
                ""
            } else {
                " (look at the skin: a seam or a joint is torn or folded)"
            }
        );
        let unmeasured: Vec<&str> = self
            .posture
            .iter()
            .filter(|j| j.estimated)
            .map(|j| j.segment.as_str())
            .collect();
        if !unmeasured.is_empty() {
            let _ = writeln!(
                s,
                "posture NOT MEASURED for {}: no marker they carry was taken, so their turns are guessed from the markers around (the other side's, or the canonical's stance); take their markers to measure them",
                unmeasured.join(", ")
            );
        }
        let mut turned: Vec<&crate::morph::posture::JointAngle> = self
            .posture
            .iter()
            .filter(|j| j.total_deg >= 5.0 && !j.estimated)
            .collect();
        turned.sort_by(|a, b| b.total_deg.total_cmp(&a.total_deg));
        if !turned.is_empty() {
            let list: Vec<String> = turned
                .iter()
                .take(6)
                .map(|j| format!("{} {:.0}°", j.segment, j.total_deg))
                .collect();
            let _ = writeln!(
                s,
                "posture: {} joints turned 5° or more from the canonical's stance: {}",
                turned.len(),
                list.join(", ")
            );
        }
        if let Some(tr) = &self.truth {
            let _ = writeln!(
                s,
                "against the truth: joints {:.2} % r.m.s. ({:.2} % with markers of their own), worst {} {:.2} %{}",
                tr.joint_rms_pct,
                tr.ruled_joint_rms_pct,
                tr.worst.0,
                tr.worst.1,
                tr.skin_rms_pct
                    .map(|v| format!("; skin {v:.2} % r.m.s."))
                    .unwrap_or_default()
            );
            if let Some(d) = &tr.skin_distance_pct {
                let _ = writeln!(
                    s,
                    "against the truth's skin: {:.2} % mean surface distance both ways, {:.2} % at the 99th percentile",
                    d.mean, d.p99
                );
            }
            if let Some(a) = &tr.joint_angle_deg {
                let _ = writeln!(
                    s,
                    "against the truth's joint angles: {:.1}° r.m.s., worst {} {:.1}°",
                    a.rms, a.worst.0, a.worst.1
                );
            }
            if let Some(a) = &tr.carried_angle_deg {
                let _ = writeln!(
                    s,
                    "  of the segments carrying two markers or more: {:.1}° r.m.s., worst {} {:.1}°",
                    a.rms, a.worst.0, a.worst.1
                );
            }
        }
        let measured = self.markers.iter().any(|r| !r.estimated);
        if measured {
            let mut rows: Vec<&MarkerFit> = self.markers.iter().filter(|r| !r.estimated).collect();
            rows.sort_by(|a, b| {
                b.flagged.cmp(&a.flagged).then(
                    b.loo_residual_m
                        .unwrap_or(0.0)
                        .total_cmp(&a.loo_residual_m.unwrap_or(0.0)),
                )
            });
            let _ = writeln!(
                s,
                "\n  {:28} {:>9} {:>9}  note",
                "marker", "fit cm", "l-o-o cm"
            );
            for r in rows {
                let _ = writeln!(
                    s,
                    "{} {:28} {:>9.2} {:>9}  {}",
                    if r.flagged { "!" } else { " " },
                    r.id,
                    cm(r.residual_m),
                    r.loo_residual_m
                        .map(|v| format!("{:.2}", cm(v)))
                        .unwrap_or_else(|| "-".into()),
                    r.reason.as_deref().unwrap_or("")
                );
            }
        }
        if !self.estimated.is_empty() && measured {
            let _ = writeln!(s, "\nestimated: {}", self.estimated.join(", "));
        }
        if !self.measurements.is_empty() {
            let mut rows: Vec<&MeasurementFit> = self.measurements.iter().collect();
            rows.sort_by_key(|r| std::cmp::Reverse(r.flagged));
            let _ = writeln!(
                s,
                "\n  {:28} {:>9} {:>9} {:>7} {:>10}  {:34} note",
                "measurement", "entered", "model", "diff %", "others cm", "fit moved"
            );
            for r in rows {
                let moved: Vec<String> = r
                    .moved
                    .iter()
                    .filter(|p| (p.factor - 1.0).abs() >= 5e-4)
                    .map(|p| format!("{} x{:.3}", p.parameter, p.factor))
                    .collect();
                let _ = writeln!(
                    s,
                    "{} {:28} {:>9.1} {:>9} {:>7} {:>10}  {:34} {}",
                    if r.flagged { "!" } else { " " },
                    r.id,
                    cm(r.entered_m),
                    r.remeasured_m
                        .map(|v| format!("{:.1}", cm(v)))
                        .unwrap_or_else(|| "-".into()),
                    r.difference_pct
                        .map(|v| format!("{v:+.1}"))
                        .unwrap_or_else(|| "-".into()),
                    r.predicted_m
                        .map(|v| format!("{:.1}", cm(v)))
                        .unwrap_or_else(|| "-".into()),
                    if r.moved.is_empty() {
                        "not fitted: no lever".to_string()
                    } else if moved.is_empty() {
                        "-".to_string()
                    } else {
                        moved.join(", ")
                    },
                    r.reason.as_deref().unwrap_or("")
                );
            }
        }
        s
    }
}

/// A morph and its report, before anything is written.
pub struct MorphRun {
    /// The morphed model, skin included.
    pub morph: ComponentMorph,
    /// Its report.
    pub report: MorphReport,
}

/// What a morph starts from.
#[derive(Clone, Debug, PartialEq)]
pub enum Input {
    /// Markers in protocol order, metres, any rigid frame (`None` where not taken).
    Markers(Vec<Option<glam::DVec3>>),
    /// Tape measurements in protocol order, metres (`None` where not taken).
    Tape(Vec<Option<f64>>),
}

/// How far a morph is taken before it is reported on.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Finish {
    /// For the files: the components settled inside the skin
    /// ([`crate::model::containment::settle`], about half a second).
    Settled,
    /// The capture screen's morph after each point, which only the residuals and the
    /// picture need: the skin as interpolated.
    Preview,
}

/// Morphs `canonical` to `input` (named `source` in the report) with the skin
/// interpolants `rbf`, its components settled inside its skin, and reports on the fit:
/// the library side of `canter morph` ([`morph_input_to`] with [`Finish::Settled`]).
pub fn morph_input(
    canonical: &Canonical,
    rbf: &SkinRbf,
    input: &Input,
    source: &str,
    skin_setup_ms: f64,
) -> anyhow::Result<MorphRun> {
    morph_input_to(
        canonical,
        rbf,
        input,
        source,
        skin_setup_ms,
        Finish::Settled,
    )
}

/// [`morph_input`] taken as far as `finish`: the capture workflow's morph after each
/// point is a [`Finish::Preview`].
pub fn morph_input_to(
    canonical: &Canonical,
    rbf: &SkinRbf,
    input: &Input,
    source: &str,
    skin_setup_ms: f64,
    finish: Finish,
) -> anyhow::Result<MorphRun> {
    let ms = |t: std::time::Instant| t.elapsed().as_secs_f64() * 1e3;
    let flagging = Flagging::default();
    let mut timings = Timings::default();
    let t = std::time::Instant::now();
    let mut steps = None;
    let (mut m, input, tape) = match input {
        Input::Markers(pts) => (morph::from_markers(canonical, pts)?, "markers", None),
        Input::Tape(values) => {
            if let Some(c) = crate::input::proportions::contradiction(values) {
                anyhow::bail!("the sheet contradicts itself: {}", c.message);
            }
            let fit = morph::sheet_fit::fit_sheet(canonical, rbf, values)?;
            steps = Some(fit.steps);
            (fit.morph, "tape", Some((values, fit.moved)))
        }
    };
    timings.components = ms(t);
    let t = std::time::Instant::now();
    let mended = morph::morph_skin(rbf, &mut m).context("cannot morph the skin")?;
    timings.skin = skin_setup_ms + ms(t);
    let t = std::time::Instant::now();
    let settled =
        (finish == Finish::Settled).then(|| crate::model::containment::settle(&mut m.model));
    timings.settle = ms(t);
    let t = std::time::Instant::now();
    let (markers, measurements) = match &tape {
        None => (marker_fits(canonical, rbf, &m, flagging), Vec::new()),
        Some((values, moved)) => {
            let remeasured = crate::measure::tape(&m.model);
            let mut rows = tape_fits(canonical, rbf, values, &remeasured, flagging);
            let info = crate::protocol::tape();
            let misfits = crate::input::proportions::misfits(values);
            for r in &mut rows {
                if let Some(k) = info.iter().position(|t| t.id == r.id) {
                    r.moved = moved.get(k).cloned().unwrap_or_default();
                }
                // A proportion no horse has names its culprit, beside (or without) the
                // others' prediction.
                if let Some(m) = misfits.iter().find(|m| m.id == r.id) {
                    let said = format!("entered {:.1} cm {}", r.entered_m * 100.0, m.reason);
                    r.reason = Some(match r.reason.take() {
                        Some(was) => format!("{was}; {said}"),
                        None => said,
                    });
                    r.flagged = true;
                }
            }
            (markers(&m, &[]), rows)
        }
    };
    timings.report = ms(t);
    let o = rbf.options;
    let mut report = MorphReport {
        input: input.to_string(),
        source: source.to_string(),
        body_length_m: m.model.body_length(),
        scale: m.scale,
        rms_marker_error_m: 0.0,
        rms_marker_error_pct: 0.0,
        max_marker_error_m: 0.0,
        flagged: Vec::new(),
        estimated: m.estimated.clone(),
        timings_ms: timings,
        skin: SkinSettings {
            kernel: o.kernel.name().to_string(),
            shape_m: o.kernel.shape(),
            affine: o.affine,
            include_markers: o.include_markers,
            smoothing: o.smoothing,
        },
        scales: m.scales.clone(),
        markers,
        measurements,
        truth: None,
        posture: posture_of(&m, canonical),
        skin_quality: mended.quality,
        components_outside: None,
        settled,
        sheet_fit_steps: steps,
        weight: weight_of(&m, tape.as_ref().map(|(v, _)| v.as_slice())),
    };
    report.summarise();
    Ok(MorphRun { morph: m, report })
}

/// The weight of morph `m` (with its skin), the formula taking the heart girth and body
/// length of `sheet` where entered.
fn weight_of(
    m: &ComponentMorph,
    sheet: Option<&[Option<f64>]>,
) -> Option<crate::weight::WeightEstimate> {
    let entered = |id: &str| {
        let k = crate::protocol::tape().iter().position(|t| t.id == id)?;
        sheet?.get(k).copied().flatten()
    };
    let girth =
        entered("heart_girth").or_else(|| crate::measure::girth(&m.model, "heart_girth"))?;
    let length = entered("body_length").unwrap_or_else(|| m.model.body_length());
    crate::weight::estimate(&m.model.skin.mesh, girth, length)
}

/// The joint angles of morph `m`, each marked estimated where none of the markers its
/// segment carries was measured ([`crate::morph::posture::unmeasured`]). A tape morph estimates every marker and measures no posture: none is marked.
fn posture_of(m: &ComponentMorph, canonical: &Canonical) -> Vec<crate::morph::posture::JointAngle> {
    let mut angles = crate::morph::posture::joint_angles(&m.model, canonical);
    let estimated: Vec<usize> = m
        .estimated
        .iter()
        .filter_map(|id| morph::align::index(id))
        .collect();
    if estimated.len() < m.markers.len() {
        let unmeasured = crate::morph::posture::unmeasured(&m.model, &estimated);
        for (a, u) in angles.iter_mut().zip(unmeasured) {
            a.estimated = u;
        }
    }
    angles
}

/// Compares `got` (a morph with its skin) with a synthetic target's `truth` (same
/// hierarchy and skin topology), after the best rigid fit (the two world frames may differ
/// by one): joint centres and skin vertices, in % of the true body length.
pub fn compare_to_truth(
    got: &Canonical,
    truth: &Canonical,
    canonical: &Canonical,
) -> Option<TruthComparison> {
    if got.segments.len() != truth.segments.len() {
        return None;
    }
    let joints = |m: &Canonical| -> Vec<glam::DVec3> {
        m.segments
            .iter()
            .map(|s| s.world_from_segment.translation)
            .collect()
    };
    let (a, b) = (joints(got), joints(truth));
    let f = crate::morph::fit::fit(&a, &b, false)?;
    let rules = crate::morph::hierarchy::rule_markers(got);
    let bl = truth.body_length().max(1e-9);
    let (mut all, mut ruled, mut nr) = (0.0, 0.0, 0usize);
    let mut worst = (String::new(), 0.0);
    for (i, (p, q)) in a.iter().zip(&b).enumerate() {
        let e = f.apply(*p).distance(*q);
        all += e * e;
        if rules[i].is_some() {
            ruled += e * e;
            nr += 1;
        }
        if e > worst.1 {
            worst = (got.segments[i].name.clone(), e);
        }
    }
    let (sa, sb) = (&got.skin.mesh.positions, &truth.skin.mesh.positions);
    let same_topology = got.skin.mesh.triangles == truth.skin.mesh.triangles;
    let skin_rms_pct = (!sa.is_empty() && sa.len() == sb.len() && same_topology)
        .then(|| {
            let g = crate::morph::fit::fit(sa, sb, false)?;
            let ss: f64 = sa
                .iter()
                .zip(sb)
                .map(|(p, q)| g.apply(*p).distance_squared(*q))
                .sum();
            Some(100.0 * (ss / sa.len() as f64).sqrt() / bl)
        })
        .flatten();
    let skin_distance_pct = (!sa.is_empty() && !sb.is_empty() && !same_topology).then(|| {
        // The tail hangs where no marker says (the tail base is the last one on it): its
        // skin is left out both ways.
        let tail = canonical.zones.iter().position(|z| z.name == "tail");
        fn not_in(zone: &[u16], tail: Option<usize>, i: usize) -> bool {
            tail.is_none_or(|t| zone.get(i).is_none_or(|z| *z as usize != t))
        }
        let d = crate::geometry::distance::surface_distance_of(
            &got.skin.mesh,
            &truth.skin.mesh,
            &|p| f.apply(p),
            &|i| not_in(&got.skin.zone, tail, i),
            &|i| not_in(&truth.skin.zone, tail, i),
        );
        let pct = |x: f64| 100.0 * x / bl;
        crate::geometry::distance::SurfaceDistance {
            mean: pct(d.mean),
            p99: pct(d.p99),
            max: pct(d.max),
        }
    });
    let errors = crate::morph::posture::turn_errors(got, truth, canonical);
    let carried = crate::morph::posture::carried_markers(canonical, |_| true);
    let angle_error = |keep: &dyn Fn(usize) -> bool| {
        let compared: Vec<(usize, f64)> = errors
            .iter()
            .enumerate()
            .filter(|(i, _)| keep(*i))
            .map(|(i, e)| (i, *e))
            .collect();
        (!compared.is_empty()).then(|| {
            let (wi, we) = compared
                .iter()
                .copied()
                .max_by(|a, b| a.1.total_cmp(&b.1))
                .unwrap_or((0, 0.0));
            AngleError {
                rms: (compared.iter().map(|(_, e)| e * e).sum::<f64>() / compared.len() as f64)
                    .sqrt(),
                worst: (got.segments[wi].name.clone(), we),
            }
        })
    };
    let joint_angle_deg = angle_error(&|i| rules[i].as_ref().is_some_and(|r| r.len() >= 2));
    let carried_angle_deg = angle_error(&|i| carried.get(i).is_some_and(|&n| n >= 2));
    Some(TruthComparison {
        joint_rms_pct: 100.0 * (all / a.len() as f64).sqrt() / bl,
        ruled_joint_rms_pct: 100.0 * (ruled / nr.max(1) as f64).sqrt() / bl,
        worst: (worst.0, 100.0 * worst.1 / bl),
        skin_rms_pct,
        skin_distance_pct,
        joint_angle_deg,
        carried_angle_deg,
    })
}
