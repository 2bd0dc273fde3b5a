//! A capture session as state: the fold of its journal ([`super::journal`]). Every
//! operator action becomes an [`Entry`]; the caller journals it and then applies it, so
//! what is on screen is always what is on disk.

use super::journal::{Entry, Line};
use crate::morph::fit::{Similarity, fit};
use glam::{DMat3, DQuat, DVec3};

/// What the session walks.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mode {
    /// The 89 markers of protocols/markers.csv.
    Markers,
    /// The 30 measurements of protocols/tape.csv.
    Tape,
}

impl Mode {
    /// `markers` or `tape`, as journaled.
    pub fn name(self) -> &'static str {
        match self {
            Mode::Markers => "markers",
            Mode::Tape => "tape",
        }
    }
}

/// Re-basing in progress: already-captured markers touched again from the new base.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Rebasing {
    /// (protocol index, raw millimetres at the new base).
    pub points: Vec<(usize, DVec3)>,
    /// The marker to take once the new base is fitted (and after a cancel).
    pub next: usize,
}

/// A capture that failed its check ([`Entry::Check`]), outstanding until the marker is
/// retaken or kept.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CheckNote {
    /// Distance from where the other markers put it, millimetres.
    pub distance_mm: f64,
    /// The limit it exceeded, millimetres.
    pub limit_mm: f64,
}

/// The fit of a re-base: the new base's transform to the first base and how well each
/// re-touched marker agrees with it.
#[derive(Clone, Debug, PartialEq)]
pub struct RebaseFit {
    /// New base to first base, millimetres.
    pub transform: Similarity,
    /// R.m.s. of the re-touched markers after the fit, millimetres.
    pub rms_mm: f64,
    /// Each re-touched marker (protocol index) and its residual after the fit, mm.
    pub residuals: Vec<(usize, f64)>,
    /// The marker the others disagree with most and by how much, millimetres: the median
    /// change of its distances to the other re-touched markers between the two bases
    /// (a rigid move keeps every distance, so this names a bad touch even among three,
    /// where the fit spreads one bad point's error over all of them).
    pub worst: (usize, f64),
}

/// The least a re-basing fit needs.
pub const REBASE_MIN: usize = 3;

/// Farthest a point may lie from the arm's origin, millimetres: a digitizer arm reaches
/// about 1.3 m and a tracker a few metres; this bounds any frame a horse fits in.
pub const REACH_MM: f64 = crate::input::MARKER_REACH_M * 1e3;

/// A session read back from its journal, with the first line resume could not use.
#[derive(Clone, Debug, PartialEq)]
pub struct Resumed {
    /// The state the usable lines describe.
    pub session: Session,
    /// Lines used (the journal's prefix up to the first refused one).
    pub used: usize,
    /// The first line not used and why: not an entry, or an entry that fails
    /// [`Session::check`]. It and every line after it are to be set aside.
    pub refused: Option<(usize, String)>,
}

/// A capture session's state.
#[derive(Clone, Debug, PartialEq)]
pub struct Session {
    /// Markers or tape.
    pub mode: Mode,
    /// Protocol ids, capture order.
    pub ids: Vec<String>,
    /// Captured points, millimetres, first base frame (markers mode).
    pub points: Vec<Option<DVec3>>,
    /// Entered values, metres (tape mode).
    pub values: Vec<Option<f64>>,
    /// Skipped entries.
    pub skipped: Vec<bool>,
    /// Outstanding checks: captures far from where the others put them.
    pub checks: Vec<Option<CheckNote>>,
    /// The marker of the latest check (outstanding or not).
    pub last_check: Option<usize>,
    /// Each base's transform to the first base (millimetres); base 0 is the identity.
    pub bases: Vec<Similarity>,
    /// Re-basing in progress.
    pub rebase: Option<Rebasing>,
    /// The entry the operator is on.
    pub current: usize,
    /// Outputs written.
    pub finished: bool,
}

impl Session {
    /// A fresh session of `mode`.
    pub fn new(mode: Mode) -> Session {
        let ids: Vec<String> = match mode {
            Mode::Markers => crate::protocol::markers()
                .iter()
                .map(|m| m.id.clone())
                .collect(),
            Mode::Tape => crate::protocol::tape()
                .iter()
                .map(|t| t.id.clone())
                .collect(),
        };
        let n = ids.len();
        Session {
            mode,
            ids,
            points: vec![None; n],
            values: vec![None; n],
            skipped: vec![false; n],
            checks: vec![None; n],
            last_check: None,
            bases: vec![Similarity::IDENTITY],
            rebase: None,
            current: 0,
            finished: false,
        }
    }

    /// The session that a journal's `lines` describe, each entry checked as if it had just
    /// been made ([`Session::check`]); stops at the first line that is not an entry or
    /// fails its check.
    pub fn resume(mode: Mode, lines: &[Line]) -> Resumed {
        let mut session = Session::new(mode);
        for (k, line) in lines.iter().enumerate() {
            let verdict = match &line.entry {
                Ok(e) => session.check(e).map(|()| e),
                Err(why) => Err(format!("not a journal entry ({why})")),
            };
            match verdict {
                Ok(e) => session.apply(e),
                Err(why) => {
                    return Resumed {
                        session,
                        used: k,
                        refused: Some((line.number, why)),
                    };
                }
            }
        }
        Resumed {
            session,
            used: lines.len(),
            refused: None,
        }
    }

    /// Whether `e` can be applied to this state: ids in the protocol of this mode, points
    /// finite and within [`REACH_MM`], values within the measurement's plausible range,
    /// bases in order, a re-base transform rigid. The capture screen checks every entry
    /// it makes, and resume every entry it reads.
    pub fn check(&self, e: &Entry) -> Result<(), String> {
        let known = |id: &str, want: Mode| match self.index(id) {
            Some(_) if self.mode == want => Ok(()),
            _ => Err(format!(
                "`{}` is not one of the {} of this session",
                crate::clip::line(id),
                match self.mode {
                    Mode::Markers => "markers",
                    Mode::Tape => "measurements",
                }
            )),
        };
        let any = |id: &str| known(id, self.mode);
        let point = |what: &str, p: &[f64; 3]| {
            if p.iter().all(|c| c.is_finite() && c.abs() <= REACH_MM) {
                Ok(())
            } else {
                Err(format!(
                    "{what} {p:?} mm is not a point within {} m of the arm",
                    REACH_MM / 1e3
                ))
            }
        };
        match e {
            Entry::Start { mode, .. } if mode != self.mode.name() => Err(format!(
                "a `{}` start in a {} session",
                crate::clip::line(mode),
                self.mode.name()
            )),
            Entry::Start { .. } | Entry::RebaseCancelled | Entry::Finish => Ok(()),
            Entry::RebaseStart { next } => known(next, Mode::Markers),
            Entry::RebaseDrop { id } => known(id, Mode::Markers),
            Entry::Keep { id } => known(id, Mode::Markers),
            Entry::Capture {
                id,
                point_mm,
                raw_mm,
                base,
            } => {
                known(id, Mode::Markers)?;
                point("the point", point_mm)?;
                point("the arm's reading", raw_mm)?;
                if *base > self.base() {
                    return Err(format!(
                        "base {base} before the re-base that makes it (at base {})",
                        self.base()
                    ));
                }
                Ok(())
            }
            Entry::Measurement { id, value_m, .. } => {
                known(id, Mode::Tape)?;
                let (min, max) = crate::input::TapeSheet::plausible_range(id).unwrap_or((0.0, 5.0));
                if value_m.is_finite() && (min..=max).contains(value_m) {
                    Ok(())
                } else {
                    Err(format!("{value_m} m is outside {min}-{max} m for {id}"))
                }
            }
            Entry::Skip { id } | Entry::Retake { id } => any(id),
            Entry::RebasePoint { id, raw_mm } => {
                known(id, Mode::Markers)?;
                point("the arm's reading", raw_mm)
            }
            Entry::Rebase {
                base,
                transform,
                rms_mm,
                markers,
            } => {
                if *base != self.bases.len() {
                    return Err(format!(
                        "re-base to base {base}, expected {}",
                        self.bases.len()
                    ));
                }
                for m in markers {
                    known(m, Mode::Markers)?;
                }
                let m = linear_part(transform);
                let rigid = transform.iter().flatten().all(|v| v.is_finite())
                    && (m.transpose() * m).abs_diff_eq(DMat3::IDENTITY, 1e-6)
                    && m.determinant() > 0.0
                    && transform.iter().all(|r| r[3].abs() <= 2.0 * REACH_MM);
                if !rigid || !rms_mm.is_finite() || *rms_mm < 0.0 {
                    return Err("the re-base transform is not a rigid motion within reach".into());
                }
                Ok(())
            }
            Entry::Check {
                id,
                distance_mm,
                limit_mm,
            } => {
                known(id, Mode::Markers)?;
                if distance_mm.is_finite() && limit_mm.is_finite() {
                    Ok(())
                } else {
                    Err("a check distance that is not a number".into())
                }
            }
        }
    }

    /// The protocol index of `id`.
    pub fn index(&self, id: &str) -> Option<usize> {
        self.ids.iter().position(|x| x == id)
    }

    /// Whether entry `i` is taken.
    pub fn taken(&self, i: usize) -> bool {
        match self.mode {
            Mode::Markers => self.points.get(i).is_some_and(|p| p.is_some()),
            Mode::Tape => self.values.get(i).is_some_and(|v| v.is_some()),
        }
    }

    /// Entries taken.
    pub fn taken_count(&self) -> usize {
        (0..self.ids.len()).filter(|&i| self.taken(i)).count()
    }

    /// The first entry after `from` (wrapping) neither taken nor skipped.
    pub fn next_todo(&self, from: usize) -> Option<usize> {
        let n = self.ids.len();
        (1..=n)
            .map(|k| (from + k) % n)
            .find(|&i| !self.taken(i) && !self.skipped[i])
    }

    /// Whether every entry is taken or skipped.
    pub fn complete(&self) -> bool {
        (0..self.ids.len()).all(|i| self.taken(i) || self.skipped[i])
    }

    /// The base the arm is at now.
    pub fn base(&self) -> usize {
        self.bases.len() - 1
    }

    /// Folds one journaled entry into the state. A change to the points after the outputs
    /// were written makes them stale: the session is no longer finished.
    pub fn apply(&mut self, e: &Entry) {
        if matches!(
            e,
            Entry::Capture { .. }
                | Entry::Measurement { .. }
                | Entry::Skip { .. }
                | Entry::Retake { .. }
                | Entry::Rebase { .. }
        ) {
            self.finished = false;
        }
        let after = |s: &mut Session, i: usize| {
            s.current = s.next_todo(i).unwrap_or(i);
        };
        match e {
            Entry::Start { .. } => {}
            Entry::Capture { id, point_mm, .. } => {
                if let Some(i) = self.index(id) {
                    self.points[i] = Some(DVec3::from_array(*point_mm));
                    self.skipped[i] = false;
                    self.checks[i] = None;
                    after(self, i);
                }
            }
            Entry::Measurement { id, value_m, .. } => {
                if let Some(i) = self.index(id) {
                    self.values[i] = Some(*value_m);
                    self.skipped[i] = false;
                    after(self, i);
                }
            }
            Entry::Skip { id } => {
                if let Some(i) = self.index(id) {
                    self.skipped[i] = true;
                    after(self, i);
                }
            }
            Entry::Retake { id } => {
                if let Some(i) = self.index(id) {
                    self.points[i] = None;
                    self.values[i] = None;
                    self.skipped[i] = false;
                    self.checks[i] = None;
                    self.current = i;
                }
            }
            Entry::RebasePoint { id, raw_mm } => {
                if let Some(i) = self.index(id) {
                    let next = self.current;
                    let r = self.rebase.get_or_insert_with(|| Rebasing {
                        points: Vec::new(),
                        next,
                    });
                    r.points.retain(|(k, _)| *k != i);
                    r.points.push((i, DVec3::from_array(*raw_mm)));
                }
            }
            Entry::RebaseStart { next } => {
                let next = self.index(next).unwrap_or(self.current);
                self.rebase = Some(Rebasing {
                    points: Vec::new(),
                    next,
                });
            }
            Entry::Rebase { transform, .. } => {
                self.bases.push(from_rows(transform));
                self.leave_rebase();
            }
            Entry::RebaseCancelled => self.leave_rebase(),
            Entry::RebaseDrop { id } => {
                if let (Some(i), Some(r)) = (self.index(id), self.rebase.as_mut()) {
                    r.points.retain(|(k, _)| *k != i);
                }
            }
            Entry::Check {
                id,
                distance_mm,
                limit_mm,
            } => {
                if let Some(i) = self.index(id) {
                    self.checks[i] = Some(CheckNote {
                        distance_mm: *distance_mm,
                        limit_mm: *limit_mm,
                    });
                    self.last_check = Some(i);
                }
            }
            Entry::Keep { id } => {
                if let Some(i) = self.index(id) {
                    self.checks[i] = None;
                }
            }
            Entry::Finish => self.finished = true,
        }
    }

    /// Ends re-basing: back to the marker it was started before, or the next one to do
    /// when that one is taken meanwhile.
    fn leave_rebase(&mut self) {
        if let Some(r) = self.rebase.take() {
            self.current = if self.taken(r.next) || self.skipped.get(r.next) == Some(&true) {
                self.next_todo(r.next).unwrap_or(r.next)
            } else {
                r.next
            };
        }
    }

    /// Markers whose capture failed its check and is neither retaken nor kept: left out of
    /// the predictions of the others.
    pub fn suspects(&self) -> Vec<usize> {
        (0..self.checks.len())
            .filter(|&i| self.checks[i].is_some())
            .collect()
    }

    /// The entry for a point read from the arm, `raw` millimetres at the current base: a
    /// capture of the current marker, or while re-basing a re-touch of the current
    /// (already captured) marker.
    pub fn capture(&self, raw: DVec3) -> Option<Entry> {
        let id = self.ids.get(self.current)?.clone();
        if self.rebase.is_some() {
            if !self.taken(self.current) {
                return None;
            }
            return Some(Entry::RebasePoint {
                id,
                raw_mm: raw.to_array(),
            });
        }
        let b = self.bases[self.base()];
        Some(Entry::Capture {
            id,
            point_mm: b.apply(raw).to_array(),
            raw_mm: raw.to_array(),
            base: self.base(),
        })
    }

    /// The rigid transform from the new base to the first one, fitted to the re-touched
    /// markers, with each one's residual; `None` below [`REBASE_MIN`] points.
    pub fn rebase_fit(&self) -> Option<RebaseFit> {
        let r = self.rebase.as_ref()?;
        if r.points.len() < REBASE_MIN {
            return None;
        }
        let src: Vec<DVec3> = r.points.iter().map(|(_, p)| *p).collect();
        let dst: Vec<DVec3> = r
            .points
            .iter()
            .filter_map(|(i, _)| self.points.get(*i).copied().flatten())
            .collect();
        if dst.len() != src.len() {
            return None;
        }
        let transform = fit(&src, &dst, false)?;
        let residuals: Vec<(usize, f64)> = r
            .points
            .iter()
            .zip(src.iter().zip(&dst))
            .map(|((i, _), (a, b))| (*i, transform.apply(*a).distance(*b)))
            .collect();
        let rms_mm =
            (residuals.iter().map(|(_, d)| d * d).sum::<f64>() / residuals.len() as f64).sqrt();
        let n = src.len();
        let worst = (0..n)
            .map(|k| {
                let mut change: Vec<f64> = (0..n)
                    .filter(|&j| j != k)
                    .map(|j| (src[k].distance(src[j]) - dst[k].distance(dst[j])).abs())
                    .collect();
                change.sort_by(f64::total_cmp);
                let m = change.len();
                let median = if m % 2 == 1 {
                    change[m / 2]
                } else {
                    (change[m / 2 - 1] + change[m / 2]) / 2.0
                };
                (r.points[k].0, median)
            })
            .max_by(|a, b| a.1.total_cmp(&b.1))?;
        Some(RebaseFit {
            transform,
            rms_mm,
            residuals,
            worst,
        })
    }

    /// The entry that accepts the re-basing fit.
    pub fn accept_rebase(&self) -> Option<Entry> {
        let f = self.rebase_fit()?;
        let markers = self
            .rebase
            .as_ref()?
            .points
            .iter()
            .map(|(i, _)| self.ids[*i].clone())
            .collect();
        Some(Entry::Rebase {
            base: self.bases.len(),
            transform: to_rows(&f.transform),
            rms_mm: f.rms_mm,
            markers,
        })
    }

    /// The captured markers in protocol order, metres, first base frame (`None` where
    /// not taken): what the morph takes.
    pub fn markers_m(&self) -> Vec<Option<DVec3>> {
        self.points.iter().map(|p| p.map(|p| p * 1e-3)).collect()
    }
}

fn to_rows(f: &Similarity) -> [[f64; 4]; 3] {
    let m = DMat3::from_quat(f.rotation) * f.scale;
    let t = f.translation;
    [
        [m.x_axis.x, m.y_axis.x, m.z_axis.x, t.x],
        [m.x_axis.y, m.y_axis.y, m.z_axis.y, t.y],
        [m.x_axis.z, m.y_axis.z, m.z_axis.z, t.z],
    ]
}

/// The 3×3 part of rows [R | t].
fn linear_part(r: &[[f64; 4]; 3]) -> DMat3 {
    DMat3::from_cols(
        DVec3::new(r[0][0], r[1][0], r[2][0]),
        DVec3::new(r[0][1], r[1][1], r[2][1]),
        DVec3::new(r[0][2], r[1][2], r[2][2]),
    )
}

fn from_rows(r: &[[f64; 4]; 3]) -> Similarity {
    let m = linear_part(r);
    let scale = m.determinant().abs().cbrt().max(1e-12);
    Similarity {
        rotation: DQuat::from_mat3(&(m / scale)).normalize(),
        scale,
        translation: DVec3::new(r[0][3], r[1][3], r[2][3]),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn step(s: &mut Session, e: Option<Entry>) -> Entry {
        let e = e.unwrap();
        s.apply(&e);
        e
    }

    #[test]
    fn captures_skips_and_retakes_walk_the_protocol() {
        let mut s = Session::new(Mode::Markers);
        let mut log = Vec::new();
        log.push({
            let e = s.capture(DVec3::new(1.0, 2.0, 3.0));
            step(&mut s, e)
        });
        assert_eq!(s.current, 1);
        let e = Some(Entry::Skip {
            id: s.ids[1].clone(),
        });
        log.push(step(&mut s, e));
        assert_eq!(s.current, 2);
        log.push({
            let e = s.capture(DVec3::ONE);
            step(&mut s, e)
        });
        let e = Some(Entry::Retake {
            id: s.ids[0].clone(),
        });
        log.push(step(&mut s, e));
        assert_eq!(s.current, 0);
        assert!(!s.taken(0));
        log.push({
            let e = s.capture(DVec3::ZERO);
            step(&mut s, e)
        });
        // The next to do after the retaken first is the first never taken (3).
        assert_eq!(s.current, 3);
        // The journal of those entries, written and read back, resumes to the same state.
        let text: String = log
            .iter()
            .map(|e| serde_json::to_string(e).unwrap() + "\n")
            .collect();
        let r = Session::resume(Mode::Markers, &super::super::journal::parse(&text));
        assert_eq!((r.used, r.refused), (log.len(), None));
        assert_eq!(r.session, s);
    }

    #[test]
    fn rebasing_maps_later_points_into_the_first_frame() {
        let mut s = Session::new(Mode::Markers);
        let first: Vec<DVec3> = (0..5)
            .map(|k| {
                DVec3::new(
                    100.0 * k as f64,
                    50.0 * (k % 2) as f64,
                    30.0 * (k * k) as f64,
                )
            })
            .collect();
        for p in &first {
            {
                let e = s.capture(*p);
                step(&mut s, e)
            };
        }
        // The arm moves: new base = rotated 30° about y and shifted 600 mm.
        let moved = Similarity {
            rotation: DQuat::from_rotation_y(0.52),
            scale: 1.0,
            translation: DVec3::new(600.0, -20.0, 40.0),
        };
        let to_new = |p: DVec3| moved.rotation.inverse() * (p - moved.translation);
        let e = Some(Entry::RebaseStart {
            next: s.ids[s.current].clone(),
        });
        step(&mut s, e);
        for k in [1usize, 3, 4] {
            s.current = k;
            {
                let e = s.capture(to_new(first[k]));
                step(&mut s, e)
            };
        }
        let f = s.rebase_fit().unwrap();
        assert!(f.rms_mm < 1e-6, "{f:?}");
        let e = {
            let e = s.accept_rebase();
            step(&mut s, e)
        };
        assert!(matches!(e, Entry::Rebase { base: 1, .. }));
        assert_eq!(s.current, 5);
        let truth = DVec3::new(900.0, 10.0, -300.0);
        let e = {
            let e = s.capture(to_new(truth));
            step(&mut s, e)
        };
        assert!(s.points[5].unwrap().distance(truth) < 1e-6, "{e:?}");
    }

    #[test]
    fn transforms_round_trip_through_their_rows() {
        let f = Similarity {
            rotation: DQuat::from_euler(glam::EulerRot::XYZ, 0.3, -1.2, 2.0),
            scale: 1.0,
            translation: DVec3::new(1.0, -2.0, 3.0),
        };
        let g = from_rows(&to_rows(&f));
        let p = DVec3::new(0.4, 5.0, -7.0);
        assert!(f.apply(p).distance(g.apply(p)) < 1e-9);
    }

    #[test]
    fn every_kind_of_bad_entry_is_refused_with_a_reason() {
        let s = Session::new(Mode::Markers);
        let cap = |id: &str, p: [f64; 3]| Entry::Capture {
            id: id.into(),
            point_mm: p,
            raw_mm: p,
            base: 0,
        };
        assert_eq!(s.check(&cap("withers", [1.0, 2.0, 3.0])), Ok(()));
        for (e, why) in [
            (cap("wihters", [1.0, 2.0, 3.0]), "not one of the markers"),
            (cap("withers", [1e308, 1.0, 1.0]), "within 10 m"),
            (cap("withers", [f64::NAN, 1.0, 1.0]), "within 10 m"),
            (
                Entry::Measurement {
                    id: "heart_girth".into(),
                    value_m: 1.8,
                    text: "180".into(),
                },
                "not one of the markers",
            ),
            (
                Entry::Capture {
                    id: "withers".into(),
                    point_mm: [0.0; 3],
                    raw_mm: [0.0; 3],
                    base: 2,
                },
                "base 2",
            ),
            (
                Entry::Rebase {
                    base: 1,
                    transform: [
                        [2.0, 0.0, 0.0, 0.0],
                        [0.0, 1.0, 0.0, 0.0],
                        [0.0, 0.0, 1.0, 0.0],
                    ],
                    rms_mm: 0.1,
                    markers: vec![],
                },
                "not a rigid motion",
            ),
        ] {
            let got = s.check(&e).unwrap_err();
            assert!(got.contains(why), "{e:?}: {got}");
        }
        let t = Session::new(Mode::Tape);
        let m = |v: f64| Entry::Measurement {
            id: "heart_girth".into(),
            value_m: v,
            text: String::new(),
        };
        assert_eq!(t.check(&m(1.8)), Ok(()));
        assert!(t.check(&m(18.0)).unwrap_err().contains("outside"));
    }

    #[test]
    fn resume_stops_at_the_first_line_it_cannot_use() {
        let text = concat!(
            "{\"event\":\"start\",\"mode\":\"tape\",\"source\":\"t\"}\n",
            "{\"event\":\"measurement\",\"id\":\"heart_girth\",\"value_m\":1.8,\"text\":\"180\"}\n",
            "{\"event\":\"measurement\",\"id\":\"heart_girth\",\"value_m\":1e308,\"text\":\"x\"}\n",
            "{\"event\":\"skip\",\"id\":\"neck_length\"}\n",
        );
        let lines = super::super::journal::parse(text);
        let r = Session::resume(Mode::Tape, &lines);
        assert_eq!(r.used, 2);
        let (line, why) = r.refused.unwrap();
        assert_eq!(line, 3);
        assert!(why.contains("outside"), "{why}");
        assert_eq!(r.session.taken_count(), 1);
        let r = Session::resume(Mode::Tape, &super::super::journal::parse("garbage\n"));
        assert_eq!((r.used, r.refused.unwrap().0), (0, 1));
    }
}
