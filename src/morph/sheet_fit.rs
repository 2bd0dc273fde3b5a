//! The morph fitted to a tape sheet: the markers a sheet implies ([`super::tape`]) place the
//! components, but the skin interpolated over them does not measure what was entered (a
//! girth is the skin's section, which no marker distance sets; a head length is taken
//! between skin vertices the hierarchy does not put exactly on the estimated markers). So
//! every entered measurement is taken again on the interpolated skin as a person takes it
//! ([`crate::measure`]: a stick's height, a straight length, the convex outline of a
//! section for a girth), and the morph's parameters are moved until each is met: a few
//! steps of the whole morph, one parameter per measurement.
//!
//! A height, length or width moves the landmarks it spans as the estimate places them
//! (the value the estimate is given). These move each other (a thigh length moves the
//! stifle that a stifle height also sets), so they take Gauss-Newton steps together, with
//! the Jacobian of the component morph's markers (milliseconds a column, no skin) and
//! Broyden's update from each step's skin after. A girth moves the conformational scale
//! rules (morph.toml) that shape its section: the heart girth the barrel's width and,
//! when no chest depth was entered, the chest's depth alike; the neck's circumference the
//! neck's width; a cannon's circumference the cannon's bone and tendons. Each girth takes
//! a secant step on its own response. Measurements the sheet does not have keep what the
//! others imply.

use super::{ComponentMorph, MorphError, RuleFactor};
use crate::model::Canonical;
use crate::morph::skin::{SkinError, SkinRbf};

/// The rules each girth moves, with the share of its (logarithmic) correction each takes.
/// `chest depth` takes half the heart girth's only when the sheet has no chest depth.
const GIRTH_RULES: [(&str, &[&str]); 4] = [
    ("heart_girth", &["barrel width", "chest depth"]),
    ("neck_circumference", &["neck width"]),
    ("fore_cannon_circumference", &["fore cannon"]),
    ("hind_cannon_circumference", &["hind limb width"]),
];

/// At most this many morphs of the whole model, the first included.
pub const MAX_STEPS: usize = 8;

/// A step meets a measurement when the skin measures it within this fraction.
pub const TOLERANCE: f64 = 0.002;

/// No parameter moves by more than this factor either way.
const MAX_FACTOR: f64 = 1.6;

/// What one parameter of the morph was moved by, to meet one measurement.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MovedParameter {
    /// The parameter: `placement` (the landmarks the measurement spans, as the estimate
    /// places them) or a conformational scale rule of morph.toml (`barrel width`).
    pub parameter: String,
    /// Its factor on what the sheet's other measurements imply (1 = not moved).
    pub factor: f64,
}

/// The component morph fitted to a sheet; its skin is [`super::morph_skin`]'s to make.
#[derive(Clone, Debug)]
pub struct SheetFit {
    /// The component morph of the step that came closest (no skin yet).
    pub morph: ComponentMorph,
    /// Every measurement as that step's interpolated skin measures it at the stations
    /// ([`Stations`]), protocol order, metres (girths: the entered ones only).
    pub remeasured: Vec<Option<f64>>,
    /// For each measurement (protocol order) the parameters it moved; empty where it was
    /// not entered or has no lever (a girth without a rule, a length the estimate places
    /// no landmark by): not fitted.
    pub moved: Vec<Vec<MovedParameter>>,
    /// How many morphs were run.
    pub steps: usize,
}

/// How one entered measurement acts on the morph.
#[derive(Clone, Debug)]
enum Lever {
    /// Through the value the marker estimate is given.
    Placement,
    /// Through these rules, each taking this share of the correction.
    Rules(Vec<(String, f64)>),
}

/// Morphs `canonical` to the sheet `entered` (metres, protocol order) and moves the morph's
/// parameters until its skin, interpolated by `rbf`, measures every entry within
/// [`TOLERANCE`] or [`MAX_STEPS`] morphs were run; the step that came closest is kept.
///
/// # Errors
/// As [`super::from_tape`] for a sheet that cannot size the animal, and the skin's errors.
pub fn fit_sheet(
    canonical: &Canonical,
    rbf: &SkinRbf,
    entered: &[Option<f64>],
) -> Result<SheetFit, SheetFitError> {
    let info = crate::protocol::tape();
    let rules: Vec<&str> = canonical
        .morph
        .scale
        .iter()
        .map(|r| r.name.as_str())
        .collect();
    let has = |id: &str| {
        info.iter()
            .position(|t| t.id == id)
            .and_then(|k| entered.get(k).copied().flatten())
            .is_some()
    };
    let mut levers: Vec<Option<Lever>> = info
        .iter()
        .enumerate()
        .map(|(k, t)| {
            entered.get(k).copied().flatten()?;
            if t.kind != "girth" {
                return Some(Lever::Placement);
            }
            let (_, names) = GIRTH_RULES.iter().find(|(id, _)| *id == t.id)?;
            let names: Vec<&str> = names
                .iter()
                .copied()
                .filter(|n| rules.contains(n))
                .filter(|n| *n != "chest depth" || !has("chest_depth"))
                .collect();
            let share = 1.0 / names.len().max(1) as f64;
            (!names.is_empty())
                .then(|| Lever::Rules(names.iter().map(|n| (n.to_string(), share)).collect()))
        })
        .collect();
    let n = info.len();
    let girths: Vec<bool> = levers
        .iter()
        .map(|l| matches!(l, Some(Lever::Rules(_))))
        .collect();
    let stations = Stations::new(canonical, &girths);
    let mut placed: Vec<usize> = (0..n)
        .filter(|&k| matches!(levers[k], Some(Lever::Placement)))
        .collect();
    let mut jacobian = component_jacobian(canonical, entered, &levers, &vec![0.0; n], &placed);
    // A measurement the estimate places no landmark by (a croup, back or shoulder length)
    // moves nothing; as a row of the least squares it would pull the levers that do (a
    // croup length shortening the body), so it is left as the others imply, unfitted.
    if let Some(j) = jacobian.take() {
        let live: Vec<usize> = (0..placed.len())
            .filter(|&c| j.column(c).amax() > 1e-3)
            .collect();
        for (c, &k) in placed.iter().enumerate() {
            if !live.contains(&c) {
                levers[k] = None;
            }
        }
        placed = live.iter().map(|&c| placed[c]).collect();
        jacobian = (!live.is_empty()).then(|| j.select_rows(&live).select_columns(&live));
    }
    // Log factor of each lever; for a girth's rules, the last step's (log factor, log
    // measured) for the secant.
    let mut x = vec![0.0f64; n];
    let mut last: Vec<Option<(f64, f64)>> = vec![None; n];
    let mut best: Option<(f64, SheetFit)> = None;
    let limit = MAX_FACTOR.ln();
    let mut previous: Option<(Vec<f64>, Vec<f64>)> = None;
    let (mut steps, mut stalled) = (0, 0);
    for step in 1..=MAX_STEPS {
        steps = step;
        let (sheet, factors) = lever_settings(entered, &levers, &x);
        let morph = super::from_tape_scaled(canonical, &sheet, &factors)?;
        let remeasured = stations.measure(rbf, &morph)?;
        // Log misses, entered over measured.
        let miss: Vec<Option<f64>> = (0..n)
            .map(|k| {
                levers[k].as_ref()?;
                let (e, r) = (entered.get(k).copied().flatten()?, remeasured[k]?);
                (e > 0.0 && r > 0.0).then(|| (e / r).ln())
            })
            .collect();
        let worst = miss.iter().flatten().fold(0.0f64, |w, m| w.max(m.abs()));
        let mut next = x.clone();
        // Heights, lengths and widths move each other (a thigh length moves the stifle a
        // stifle height also sets): one Gauss-Newton step on them together, with the
        // Jacobian of the component morph's markers, which the skin's marker vertices
        // follow only so far (a vertex interpolated between anchors lags them), so it
        // learns each step's response on the skin (Broyden's update).
        let y: Vec<f64> = placed
            .iter()
            .map(|&k| miss[k].map_or(0.0, |m| -m))
            .collect();
        if let (Some(j), Some((x0, y0))) = (jacobian.as_mut(), previous.as_ref()) {
            let dx = nalgebra::DVector::from_iterator(
                placed.len(),
                placed.iter().zip(x0).map(|(&k, a)| x[k] - a),
            );
            let dy = nalgebra::DVector::from_iterator(
                placed.len(),
                y.iter().zip(y0).map(|(a, b)| a - b),
            );
            let norm = dx.norm_squared();
            if norm > 1e-12 {
                let err = &dy - &*j * &dx;
                *j += err * dx.transpose() / norm;
            }
        }
        previous = Some((placed.iter().map(|&k| x[k]).collect(), y.clone()));
        if let Some(j) = &jacobian {
            let r: Vec<f64> = placed.iter().map(|&k| miss[k].unwrap_or(0.0)).collect();
            for (d, &k) in damped_step(j, &r).iter().zip(&placed) {
                next[k] = (x[k] + d.clamp(-STEP, STEP)).clamp(-limit, limit);
            }
        }
        // A girth's rules act on its section alone: a secant on its own response, which
        // the first step takes as one for one.
        for k in 0..n {
            let (Some(Lever::Rules(_)), Some(m)) = (&levers[k], miss[k]) else {
                continue;
            };
            let Some(r) = remeasured[k] else { continue };
            let slope = match last[k] {
                Some((x0, m0)) if (x[k] - x0).abs() > 1e-6 => {
                    ((r.ln() - m0) / (x[k] - x0)).clamp(0.25, 4.0)
                }
                _ => 1.0,
            };
            last[k] = Some((x[k], r.ln()));
            next[k] = (x[k] + (m / slope).clamp(-STEP, STEP)).clamp(-limit, limit);
        }
        let fit = SheetFit {
            morph,
            remeasured,
            moved: moved_parameters(&levers, &x),
            steps: step,
        };
        let done = worst < TOLERANCE;
        if best.as_ref().is_none_or(|(w, _)| worst < *w) {
            best = Some((worst, fit));
            stalled = 0;
        } else {
            stalled += 1;
        }
        // A sheet the morph cannot meet exactly (more measurements along a leg than its
        // bones have lengths) stops when two steps have not come closer.
        if done || stalled >= 2 {
            break;
        }
        x = next;
    }
    let (_, mut fit) = best.ok_or(SheetFitError::Morph(MorphError::Degenerate))?;
    fit.steps = steps;
    Ok(fit)
}

/// The part of the skin a sheet is measured on: the marker vertices, and a band of the
/// canonical's skin about each girth's section (wide enough for the section of any morph:
/// 6 % of the withers height either side), with the triangles among them.
#[derive(Clone, Debug)]
pub struct Stations {
    keep: Vec<bool>,
    triangles: Vec<[u32; 3]>,
    girths: Vec<bool>,
}

impl Stations {
    /// The stations of `canonical` for the girths `girths` marks (protocol order).
    pub fn new(canonical: &Canonical, girths: &[bool]) -> Stations {
        let info = crate::protocol::tape();
        let skin = &canonical.skin.mesh;
        let mut keep = vec![false; skin.positions.len()];
        for m in &canonical.markers {
            if let Some(k) = keep.get_mut(m.vertex as usize) {
                *k = true;
            }
        }
        let band = 0.06 * canonical.withers_height().abs();
        let girths: Vec<bool> = info
            .iter()
            .enumerate()
            .map(|(k, t)| t.kind == "girth" && girths.get(k).copied().unwrap_or(false))
            .collect();
        for (t, _) in info.iter().zip(&girths).filter(|(_, g)| **g) {
            let Some((point, normal, radius)) = crate::measure::girth_station(canonical, &t.id)
            else {
                continue;
            };
            for (k, p) in keep.iter_mut().zip(&skin.positions) {
                let q = *p - point;
                if q.dot(normal).abs() < band && q.length() < radius + band {
                    *k = true;
                }
            }
        }
        let triangles = skin
            .triangles
            .iter()
            .filter(|t| t.iter().all(|&v| keep[v as usize]))
            .copied()
            .collect();
        Stations {
            keep,
            triangles,
            girths,
        }
    }

    /// Interpolates `m`'s skin on the stations alone and takes the sheet's measurements
    /// there: every height, length and width, and the girths of the stations.
    ///
    /// # Errors
    /// The skin's, for an interpolant that cannot be solved.
    pub fn measure(
        &self,
        rbf: &SkinRbf,
        m: &ComponentMorph,
    ) -> Result<Vec<Option<f64>>, SkinError> {
        let targets = crate::morph::skin::Targets::of(&m.model, &m.markers);
        let positions = rbf.morph_only(&targets, &self.keep)?;
        let at = |id: &str| {
            let k = m.model.marker(id)?;
            positions.get(k.vertex as usize).copied()
        };
        let part = crate::geometry::TriMesh::new(positions.clone(), self.triangles.clone());
        let mut out = crate::measure::tape_at(&at, None);
        // The skin is settled over the bones and muscles that reach through it
        // (crate::model::containment::settle), so the tape passes over them.
        let (firm, side) = if self.girths.contains(&true) {
            let firm = crate::model::containment::firm_meshes(&m.model);
            (firm, Some(crate::geometry::side::SurfaceSide::new(&part)))
        } else {
            (Vec::new(), None)
        };
        let under = side
            .as_ref()
            .map(|side| crate::measure::Under { side, parts: &firm });
        for ((o, t), g) in out
            .iter_mut()
            .zip(crate::protocol::tape())
            .zip(&self.girths)
        {
            if *g {
                *o = crate::measure::girth_over(&at, &part, under.as_ref(), &t.id);
            }
        }
        Ok(out)
    }
}

/// No lever moves by more than this (log factor) in one step.
const STEP: f64 = 0.15;

/// The sheet the marker estimate is given and the rule factors, for log factors `x`.
fn lever_settings(
    entered: &[Option<f64>],
    levers: &[Option<Lever>],
    x: &[f64],
) -> (Vec<Option<f64>>, Vec<RuleFactor>) {
    let mut sheet = entered.to_vec();
    let mut factors: Vec<RuleFactor> = Vec::new();
    for (k, lever) in levers.iter().enumerate() {
        match lever {
            Some(Lever::Placement) => sheet[k] = sheet[k].map(|v| v * x[k].exp()),
            Some(Lever::Rules(list)) => {
                for (rule, share) in list {
                    let f = (x[k] * share).exp();
                    match factors.iter_mut().find(|r| &r.rule == rule) {
                        Some(r) => r.factor *= f,
                        None => factors.push(RuleFactor {
                            rule: rule.clone(),
                            factor: f,
                        }),
                    }
                }
            }
            None => {}
        }
    }
    (sheet, factors)
}

/// What each lever moved, per measurement.
fn moved_parameters(levers: &[Option<Lever>], x: &[f64]) -> Vec<Vec<MovedParameter>> {
    levers
        .iter()
        .zip(x)
        .map(|(lever, &x)| match lever {
            Some(Lever::Placement) => vec![MovedParameter {
                parameter: "placement".into(),
                factor: x.exp(),
            }],
            Some(Lever::Rules(list)) => list
                .iter()
                .map(|(rule, share)| MovedParameter {
                    parameter: rule.clone(),
                    factor: (x * share).exp(),
                })
                .collect(),
            None => Vec::new(),
        })
        .collect()
}

/// The heights, lengths and widths the component morph's markers measure for log
/// factors `x` (no skin: milliseconds).
fn component_measures(
    canonical: &Canonical,
    entered: &[Option<f64>],
    levers: &[Option<Lever>],
    x: &[f64],
) -> Option<Vec<Option<f64>>> {
    let (sheet, factors) = lever_settings(entered, levers, x);
    let m = super::from_tape_scaled(canonical, &sheet, &factors).ok()?;
    Some(crate::measure::linear(&m.model))
}

/// d ln(measure i) / d x_j over `rows` (both ways), by finite differences of the
/// component morph, whose markers the skin's marker vertices follow.
fn component_jacobian(
    canonical: &Canonical,
    entered: &[Option<f64>],
    levers: &[Option<Lever>],
    x: &[f64],
    rows: &[usize],
) -> Option<nalgebra::DMatrix<f64>> {
    use rayon::prelude::*;
    const H: f64 = 0.01;
    if rows.is_empty() {
        return None;
    }
    let ln = |v: &[Option<f64>], k: usize| {
        v.get(k)
            .copied()
            .flatten()
            .filter(|v| *v > 0.0)
            .map(f64::ln)
    };
    let at = component_measures(canonical, entered, levers, x)?;
    let columns: Vec<Option<Vec<Option<f64>>>> = rows
        .par_iter()
        .map(|&k| {
            let mut y = x.to_vec();
            y[k] += H;
            component_measures(canonical, entered, levers, &y)
        })
        .collect();
    let mut j = nalgebra::DMatrix::zeros(rows.len(), rows.len());
    for (c, moved) in columns.iter().enumerate() {
        let moved = moved.as_ref()?;
        for (r, &i) in rows.iter().enumerate() {
            if let (Some(a), Some(b)) = (ln(&at, i), ln(moved, i)) {
                j[(r, c)] = (b - a) / H;
            }
        }
    }
    Some(j)
}

/// The Levenberg-Marquardt step of `j` toward `r`: (JᵀJ + λ diag(JᵀJ) + μ I) d = Jᵀ r.
/// A lever no measurement responds to keeps its value.
fn damped_step(j: &nalgebra::DMatrix<f64>, r: &[f64]) -> Vec<f64> {
    const LAMBDA: f64 = 0.05;
    const MU: f64 = 1e-6;
    let r = nalgebra::DVector::from_column_slice(r);
    let jt = j.transpose();
    let mut a = &jt * j;
    for i in 0..a.nrows() {
        a[(i, i)] += LAMBDA * a[(i, i)] + MU;
    }
    let b = jt * r;
    match a.cholesky() {
        Some(c) => c.solve(&b).iter().copied().collect(),
        None => vec![0.0; b.len()],
    }
}

/// Why a sheet cannot be fitted.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SheetFitError {
    /// The component morph cannot run.
    #[error(transparent)]
    Morph(#[from] MorphError),
    /// The skin cannot be interpolated.
    #[error(transparent)]
    Skin(#[from] SkinError),
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_damped_step_solves_a_coupled_pair_and_leaves_a_dead_lever() {
        // Two levers that move each other, and a third no measurement responds to.
        let j =
            nalgebra::DMatrix::from_row_slice(3, 3, &[1.0, 0.5, 0.0, 0.3, 1.0, 0.0, 0.0, 0.0, 0.0]);
        let truth = [0.02, -0.01, 0.0];
        let mut x = [0.0f64; 3];
        // The damping shortens each step (by 10-20 % here); repeated, as the fit's steps
        // are, they converge, and the third lever never moves.
        for _ in 0..6 {
            let r: Vec<f64> = (0..3)
                .map(|i| (0..3).map(|k| j[(i, k)] * (truth[k] - x[k])).sum())
                .collect();
            let d = damped_step(&j, &r);
            assert_eq!(d[2], 0.0);
            for k in 0..3 {
                x[k] += d[k];
            }
        }
        for k in 0..3 {
            assert!((x[k] - truth[k]).abs() < 1e-6, "{x:?}");
        }
    }

    #[test]
    fn levers_multiply_into_the_sheet_and_the_rules() {
        let n = crate::protocol::tape().len();
        let mut levers: Vec<Option<Lever>> = vec![None; n];
        levers[0] = Some(Lever::Placement);
        levers[10] = Some(Lever::Rules(vec![
            ("barrel width".into(), 0.5),
            ("chest depth".into(), 0.5),
        ]));
        let mut entered = vec![None; n];
        entered[0] = Some(1.5);
        entered[10] = Some(1.9);
        let mut x = vec![0.0; n];
        x[0] = 0.1f64.ln_1p();
        x[10] = 1.21f64.ln();
        let (sheet, rules) = lever_settings(&entered, &levers, &x);
        assert!((sheet[0].unwrap() - 1.65).abs() < 1e-12);
        assert_eq!(sheet[10], Some(1.9));
        assert_eq!(rules.len(), 2);
        assert!(
            rules.iter().all(|r| (r.factor - 1.1).abs() < 1e-12),
            "{rules:?}"
        );
        let moved = moved_parameters(&levers, &x);
        assert_eq!(moved[10].len(), 2);
        assert!(moved[1].is_empty());
    }
}
