//! A capture session as state: the fold of its journal ([`super::journal`]). Every
//! operator action becomes an [`Entry`]; the caller journals it and then applies it, so
//! what is on screen is always what is on disk.

use super::journal::Entry;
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
}

/// The least a re-basing fit needs.
pub const REBASE_MIN: usize = 3;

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
            bases: vec![Similarity::IDENTITY],
            rebase: None,
            current: 0,
            finished: false,
        }
    }

    /// The session that `entries` describe.
    pub fn replay(mode: Mode, entries: &[Entry]) -> Session {
        let mut s = Session::new(mode);
        for e in entries {
            s.apply(e);
        }
        s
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

    /// Folds one journaled entry into the state.
    pub fn apply(&mut self, e: &Entry) {
        let after = |s: &mut Session, i: usize| {
            s.current = s.next_todo(i).unwrap_or(i);
        };
        match e {
            Entry::Start { .. } => {}
            Entry::Capture { id, point_mm, .. } => {
                if let Some(i) = self.index(id) {
                    self.points[i] = Some(DVec3::from_array(*point_mm));
                    self.skipped[i] = false;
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
                    self.current = i;
                }
            }
            Entry::RebasePoint { id, raw_mm } => {
                if let Some(i) = self.index(id) {
                    let r = self.rebase.get_or_insert_with(Rebasing::default);
                    r.points.retain(|(k, _)| *k != i);
                    r.points.push((i, DVec3::from_array(*raw_mm)));
                }
            }
            Entry::Rebase { transform, .. } => {
                self.bases.push(from_rows(transform));
                self.rebase = None;
                self.current = self.next_todo(self.current.saturating_sub(1)).unwrap_or(0);
            }
            Entry::RebaseCancelled => self.rebase = None,
            Entry::Check { .. } => {}
            Entry::Finish => self.finished = true,
        }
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
    /// markers, and its r.m.s. (millimetres); `None` below [`REBASE_MIN`] points.
    pub fn rebase_fit(&self) -> Option<(Similarity, f64)> {
        let r = self.rebase.as_ref()?;
        if r.points.len() < REBASE_MIN {
            return None;
        }
        let src: Vec<DVec3> = r.points.iter().map(|(_, p)| *p).collect();
        let dst: Vec<DVec3> = r
            .points
            .iter()
            .filter_map(|(i, _)| self.points[*i])
            .collect();
        if dst.len() != src.len() {
            return None;
        }
        let f = fit(&src, &dst, false)?;
        let rms = (src
            .iter()
            .zip(&dst)
            .map(|(a, b)| f.apply(*a).distance_squared(*b))
            .sum::<f64>()
            / src.len() as f64)
            .sqrt();
        Some((f, rms))
    }

    /// The entry that accepts the re-basing fit.
    pub fn accept_rebase(&self) -> Option<Entry> {
        let (f, rms) = self.rebase_fit()?;
        let markers = self
            .rebase
            .as_ref()?
            .points
            .iter()
            .map(|(i, _)| self.ids[*i].clone())
            .collect();
        Some(Entry::Rebase {
            base: self.bases.len(),
            transform: to_rows(&f),
            rms_mm: rms,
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

fn from_rows(r: &[[f64; 4]; 3]) -> Similarity {
    let m = DMat3::from_cols(
        DVec3::new(r[0][0], r[1][0], r[2][0]),
        DVec3::new(r[0][1], r[1][1], r[2][1]),
        DVec3::new(r[0][2], r[1][2], r[2][2]),
    );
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
        assert_eq!(Session::replay(Mode::Markers, &log), s);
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
        {
            let e = Some(Entry::RebaseCancelled);
            step(&mut s, e)
        };
        s.rebase = Some(Rebasing::default());
        for k in [1usize, 3, 4] {
            s.current = k;
            {
                let e = s.capture(to_new(first[k]));
                step(&mut s, e)
            };
        }
        let (_, rms) = s.rebase_fit().unwrap();
        assert!(rms < 1e-6, "{rms}");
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
}
