//! A deformation stored the way viewers play it: linear blend skinning (each vertex follows
//! a weighted blend of up to four segments' motions, glTF's `JOINTS_0`/`WEIGHTS_0`) plus,
//! per frame, the residual that the blend misses, in the vertex's rest frame (a glTF morph
//! target applied before the skinning). Blend and residual together reproduce the
//! deformation exactly; the better the weights, the smaller and sparser the residuals.
//!
//! The weights are fitted per vertex to the frames themselves: least squares over the
//! frames, constrained to be non-negative and to sum to one, pulled lightly towards a prior
//! (the deformation's own shares) where the frames do not tell segments apart.

use glam::{DAffine3, DMat3, DVec3};
use nalgebra::{DMatrix, DVector};

/// Segments a vertex may blend (glTF's one `JOINTS_0`/`WEIGHTS_0` set).
pub const JOINTS: usize = 4;

/// Every vertex's segments and weights: weights non-negative, summing to one; unused slots
/// have weight 0 (and joint 0).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Binding {
    /// Segment indices per vertex.
    pub joints: Vec<[u16; JOINTS]>,
    /// Their weights.
    pub weights: Vec<[f32; JOINTS]>,
}

/// One frame's displacements, in the rest frame, that a blend misses: per vertex, of the
/// position and of the unit normal. A glTF morph target applied before the skinning.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Residual {
    /// Position displacements, metres.
    pub positions: Vec<DVec3>,
    /// Normal displacements (difference of unit vectors).
    pub normals: Vec<DVec3>,
}

impl Binding {
    /// Every one of `n` vertices on `segment` alone.
    pub fn rigid(segment: u16, n: usize) -> Binding {
        Binding {
            joints: vec![[segment, 0, 0, 0]; n],
            weights: vec![[1.0, 0.0, 0.0, 0.0]; n],
        }
    }

    /// Vertex `v`'s blended motion for the segments' rest-to-pose `motion`s.
    pub fn blend(&self, v: usize, motion: &[DAffine3]) -> DAffine3 {
        let mut m3 = DMat3::ZERO;
        let mut t = DVec3::ZERO;
        for (j, w) in self.joints[v].iter().zip(&self.weights[v]) {
            if *w == 0.0 {
                continue;
            }
            if let Some(m) = motion.get(*j as usize) {
                m3 += m.matrix3 * *w as f64;
                t += m.translation * *w as f64;
            }
        }
        DAffine3 {
            matrix3: m3,
            translation: t,
        }
    }

    /// The residual displacements (rest frame) that carry `rest` to `posed` after the blend
    /// of `motion`; and the residual normal displacements for `rest_normals` to
    /// `posed_normals` (unit vectors; the blend turns normals by its linear part, as the
    /// viewers do).
    pub fn residuals(
        &self,
        rest: &[DVec3],
        posed: &[DVec3],
        rest_normals: &[DVec3],
        posed_normals: &[DVec3],
        motion: &[DAffine3],
    ) -> Residual {
        let mut dp = Vec::with_capacity(rest.len());
        let mut dn = Vec::with_capacity(rest.len());
        for (v, (q, p)) in rest.iter().zip(posed).enumerate() {
            let m = self.blend(v, motion);
            // A blend of rotations is invertible unless they nearly cancel; then the blend
            // carries nothing and the residual takes it all.
            let m = if m.matrix3.determinant().abs() > 1e-6 {
                m
            } else {
                DAffine3::IDENTITY
            };
            let inv = m.inverse();
            dp.push(inv.transform_point3(*p) - *q);
            let n = inv.transform_vector3(posed_normals[v]).normalize_or_zero();
            dn.push(n - rest_normals[v]);
        }
        Residual {
            positions: dp,
            normals: dn,
        }
    }
}

/// Fits each vertex's weights to its positions in the frames. `rest`: the rest positions;
/// `candidates`: per vertex, the segments it may follow with a prior weight each (used where
/// the frames cannot tell them apart); `motion[k]`: every segment's rest-to-pose motion in
/// frame `k`; `frames[k]`: the positions in frame `k`. Keeps the [`JOINTS`] largest weights.
pub fn fit(
    rest: &[DVec3],
    candidates: &[Vec<(u16, f64)>],
    motion: &[Vec<DAffine3>],
    frames: &[Vec<DVec3>],
) -> Binding {
    use rayon::prelude::*;
    let (joints, weights) = candidates
        .par_iter()
        .enumerate()
        .take(rest.len())
        .map(|(v, cand)| fit_vertex(v, rest[v], cand, motion, frames))
        .unzip();
    Binding { joints, weights }
}

/// One vertex's [`fit`].
fn fit_vertex(
    v: usize,
    q: DVec3,
    cand: &[(u16, f64)],
    motion: &[Vec<DAffine3>],
    frames: &[Vec<DVec3>],
) -> ([u16; JOINTS], [f32; JOINTS]) {
    let mut active: Vec<(u16, f64)> = cand.to_vec();
    if active.is_empty() {
        return ([0; JOINTS], [1.0, 0.0, 0.0, 0.0]);
    }
    let prior_sum: f64 = active.iter().map(|c| c.1.max(0.0)).sum();
    for c in &mut active {
        c.1 = if prior_sum > 0.0 {
            c.1.max(0.0) / prior_sum
        } else {
            1.0 / cand.len() as f64
        };
    }
    // (1 mm)² per frame: the prior decides only what the frames leave open.
    let lambda = 1e-6 * frames.len().max(1) as f64;
    let mut w = vec![0.0; active.len()];
    loop {
        w = solve(v, q, &active, motion, frames, lambda);
        let worst = w
            .iter()
            .enumerate()
            .filter(|(_, x)| **x < 0.0)
            .min_by(|a, b| a.1.total_cmp(b.1))
            .map(|(i, _)| i);
        let too_many = active.len() > JOINTS;
        match worst {
            Some(i) if active.len() > 1 => {
                active.remove(i);
            }
            _ if too_many => {
                let i = w
                    .iter()
                    .enumerate()
                    .min_by(|a, b| a.1.total_cmp(b.1))
                    .map_or(0, |(i, _)| i);
                active.remove(i);
            }
            _ => break,
        }
    }
    let mut joints = [0u16; JOINTS];
    let mut weights = [0f32; JOINTS];
    let total: f64 = w.iter().map(|x| x.max(0.0)).sum();
    for (k, ((s, _), x)) in active.iter().zip(&w).enumerate().take(JOINTS) {
        joints[k] = *s;
        weights[k] = if total > 0.0 {
            (x.max(0.0) / total) as f32
        } else {
            1.0 / active.len() as f32
        };
    }
    (joints, weights)
}

/// Least squares over the frames for the weights of `active` (sum one), with the prior
/// pull `lambda`; by the bordered normal equations.
fn solve(
    v: usize,
    q: DVec3,
    active: &[(u16, f64)],
    motion: &[Vec<DAffine3>],
    frames: &[Vec<DVec3>],
    lambda: f64,
) -> Vec<f64> {
    let c = active.len();
    let mut g = DMatrix::<f64>::zeros(c + 1, c + 1);
    let mut h = DVector::<f64>::zeros(c + 1);
    for (m, f) in motion.iter().zip(frames) {
        let Some(p) = f.get(v) else { continue };
        let u: Vec<DVec3> = active
            .iter()
            .map(|(s, _)| m.get(*s as usize).map_or(q, |a| a.transform_point3(q)))
            .collect();
        for a in 0..c {
            for b in 0..c {
                g[(a, b)] += u[a].dot(u[b]);
            }
            h[a] += u[a].dot(*p);
        }
    }
    for (a, (_, prior)) in active.iter().enumerate() {
        g[(a, a)] += lambda;
        h[a] += lambda * prior;
        g[(a, c)] = 1.0;
        g[(c, a)] = 1.0;
    }
    h[c] = 1.0;
    match g.lu().solve(&h) {
        Some(x) => x.iter().take(c).copied().collect(),
        None => active.iter().map(|a| a.1).collect(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DQuat;

    /// Two segments: 0 fixed, 1 turning about the z axis through x = 1.
    fn hinge(angle: f64) -> Vec<DAffine3> {
        let pivot = DVec3::new(1.0, 0.0, 0.0);
        let turn = DAffine3::from_translation(pivot)
            * DAffine3::from_quat(DQuat::from_rotation_z(angle))
            * DAffine3::from_translation(-pivot);
        vec![DAffine3::IDENTITY, turn]
    }

    #[test]
    fn a_blended_deformation_is_fitted_back_with_its_weights() {
        // Vertices along x from 0 to 2, truly blended 1 − s : s across the joint.
        let rest: Vec<DVec3> = (0..=20)
            .map(|i| DVec3::new(i as f64 * 0.1, 0.2, 0.0))
            .collect();
        let share = |x: f64| ((x - 0.5) / 1.0).clamp(0.0, 1.0);
        let truth = Binding {
            joints: rest.iter().map(|_| [0, 1, 0, 0]).collect(),
            weights: rest
                .iter()
                .map(|p| {
                    let s = share(p.x) as f32;
                    [1.0 - s, s, 0.0, 0.0]
                })
                .collect(),
        };
        let motion: Vec<Vec<DAffine3>> = [0.2, 0.5, -0.3, 0.8].iter().map(|a| hinge(*a)).collect();
        let frames: Vec<Vec<DVec3>> = motion
            .iter()
            .map(|m| {
                (0..rest.len())
                    .map(|v| truth.blend(v, m).transform_point3(rest[v]))
                    .collect()
            })
            .collect();
        // A deliberately wrong prior: everything on segment 0.
        let candidates: Vec<Vec<(u16, f64)>> =
            rest.iter().map(|_| vec![(0, 0.9), (1, 0.1)]).collect();
        let fitted = fit(&rest, &candidates, &motion, &frames);
        for (v, q) in rest.iter().enumerate() {
            let want = share(q.x);
            let got: f32 = fitted.joints[v]
                .iter()
                .zip(&fitted.weights[v])
                .filter(|(j, _)| **j == 1)
                .map(|(_, w)| *w)
                .sum();
            assert!(
                (got as f64 - want).abs() < 1e-3,
                "vertex {v}: {got} for {want}"
            );
            let sum: f32 = fitted.weights[v].iter().sum();
            assert!((sum - 1.0).abs() < 1e-6);
        }
        // Residuals vanish for the fitted weights.
        let normals = vec![DVec3::Z; rest.len()];
        let r = fitted.residuals(&rest, &frames[1], &normals, &normals, &motion[1]);
        let worst = r.positions.iter().map(|d| d.length()).fold(0.0, f64::max);
        assert!(worst < 1e-5, "residual {worst} m");
        assert!(r.normals.iter().all(|d| d.length() < 1e-9));
    }

    #[test]
    fn residuals_restore_any_deformation_through_the_blend() {
        let rest = vec![DVec3::new(0.3, 0.1, 0.0), DVec3::new(1.7, -0.2, 0.4)];
        let b = Binding {
            joints: vec![[0, 1, 0, 0]; 2],
            weights: vec![[0.5, 0.5, 0.0, 0.0]; 2],
        };
        let m = hinge(0.7);
        let posed = vec![DVec3::new(0.2, 0.5, -0.1), DVec3::new(1.1, 0.9, 0.3)];
        let normals = vec![DVec3::Y, DVec3::X];
        let r = b.residuals(&rest, &posed, &normals, &normals, &m);
        for v in 0..2 {
            let back = b.blend(v, &m).transform_point3(rest[v] + r.positions[v]);
            assert!(back.distance(posed[v]) < 1e-12);
        }
    }

    #[test]
    fn negative_weights_are_dropped_and_at_most_four_kept() {
        let rest = vec![DVec3::new(0.5, 0.0, 0.0)];
        let motion: Vec<Vec<DAffine3>> = [0.3, -0.4].iter().map(|a| hinge(*a)).collect();
        let frames: Vec<Vec<DVec3>> = motion
            .iter()
            .map(|m| vec![m[0].transform_point3(rest[0])])
            .collect();
        let candidates = vec![vec![
            (0, 0.2),
            (1, 0.2),
            (1, 0.2),
            (0, 0.2),
            (1, 0.2),
            (0, 0.0),
        ]];
        let b = fit(&rest, &candidates, &motion, &frames);
        assert!(b.weights[0].iter().all(|w| *w >= 0.0));
        assert!((b.weights[0].iter().sum::<f32>() - 1.0).abs() < 1e-6);
        let on_fixed: f32 = b.joints[0]
            .iter()
            .zip(&b.weights[0])
            .filter(|(j, _)| **j == 0)
            .map(|(_, w)| *w)
            .sum();
        assert!(on_fixed > 0.999, "{:?} {:?}", b.joints[0], b.weights[0]);
    }
}
