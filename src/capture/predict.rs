//! Where the next point should be, from the points so far (the marker protocol's
//! canonical layout carried by similarity fits of the captured markers): a captured point
//! far from its prediction shows as `CHECK` while the stylus is still on it.

use crate::model::Canonical;
use glam::DVec3;

/// The fewest captured markers before predictions are made.
pub const MIN_FOR_CHECK: usize = 6;

/// A capture compared with its prediction.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Check {
    /// Where the others put it, same frame and unit as the points.
    pub predicted: DVec3,
    /// Distance from the captured point.
    pub distance: f64,
    /// Above this it is a `CHECK`.
    pub limit: f64,
}

impl Check {
    /// Whether the point is too far from where it should be.
    pub fn failed(&self) -> bool {
        self.distance > self.limit
    }
}

/// Marker `i` at `point` against the prediction from the other captured `points` (protocol
/// order, any frame, any unit), leaving out the `suspects` (points that failed their own
/// check: a bad point must not drag its neighbours' predictions); `None` while fewer than
/// [`MIN_FOR_CHECK`] others are in.
pub fn check(
    canonical: &Canonical,
    points: &[Option<DVec3>],
    suspects: &[usize],
    i: usize,
    point: DVec3,
) -> Option<Check> {
    let mut others = points.to_vec();
    *others.get_mut(i)? = None;
    for &k in suspects {
        if let Some(p) = others.get_mut(k) {
            *p = None;
        }
    }
    let n = others.iter().filter(|p| p.is_some()).count();
    if n < MIN_FOR_CHECK {
        return None;
    }
    let canon: Vec<DVec3> = canonical.markers.iter().map(|m| m.position).collect();
    let full = crate::morph::align::estimate(&canon, &others)?.markers;
    let predicted = *full.get(i)?;
    // The scale of the captured set against the canonical sets the limit: 4 % of body
    // length (a little above the report's floor: a prediction from the markers so far is
    // rougher than one from all the others), and more when the nearest captured marker
    // is far.
    let taken: Vec<usize> = (0..others.len()).filter(|&k| others[k].is_some()).collect();
    let src: Vec<DVec3> = taken.iter().map(|&k| canon[k]).collect();
    let dst: Vec<DVec3> = taken.iter().filter_map(|&k| others[k]).collect();
    let scale = crate::morph::fit::fit(&src, &dst, true)?.scale;
    let near = taken
        .iter()
        .map(|&k| canon[k].distance(canon[i]))
        .fold(f64::INFINITY, f64::min)
        * scale;
    // How well the others predict each other, leaving each out in turn: early in a
    // session, from a few markers, predictions are rougher and the limit is wider.
    let spread: Vec<f64> = taken
        .iter()
        .filter_map(|&k| {
            let mut rest = others.clone();
            let p = rest[k].take()?;
            let full = crate::morph::align::estimate(&canon, &rest)?.markers;
            Some(full.get(k)?.distance(p))
        })
        .collect();
    let (med, sd) = crate::report::robust(&spread);
    let limit = (0.04 * canonical.body_length() * scale)
        .max(0.2 * near)
        .max(med + 6.0 * sd);
    Some(Check {
        predicted,
        distance: predicted.distance(point),
        limit,
    })
}
