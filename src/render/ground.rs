//! The faint ground cue at world y = 0, painted onto the background before any
//! geometry so models occlude it.
//!
//! * Side, Right and Front see the ground plane edge-on: a thin dark line across the image at
//!   y = 0, a soft band fading out below it, and a contact shadow under the model's
//!   horizontal extent.
//! * ThreeQuarter looks down on the plane: a soft-edged floor patch around the model's
//!   footprint plus an elliptical contact shadow beneath it.
//! * Top draws nothing (the ground would cover the whole image).

use glam::DVec3;

use super::View;
use super::camera::Frame;
use super::raster::{ColorLut, PixelRect, Target};
use crate::geometry::smoothstep;

/// Colour the ground cue darkens toward.
const GROUND_TINT: [u8; 3] = [40, 46, 58];

/// Paints the ground cue for `view` into `target`; `ss` is the supersampling factor.
pub(super) fn draw(target: &mut Target, frame: &Frame, view: View, ss: f64, lut: &ColorLut) {
    match view {
        View::Side | View::Right | View::Front => edge_on(target, frame, ss, lut),
        View::ThreeQuarter => from_above(target, frame, ss, lut),
        View::Top => {}
    }
}

/// Darkens one pixel toward the ground tint by `alpha`.
fn darken(target: &mut Target, i: usize, alpha: f64, lut: &ColorLut) {
    if alpha > 0.0 {
        target.color[i] = lut.blend(target.color[i], GROUND_TINT, alpha.min(1.0) as f32);
    }
}

/// Side, Right and Front: line, band and contact shadow along the ground row.
fn edge_on(target: &mut Target, frame: &Frame, ss: f64, lut: &ColorLut) {
    let Some(origin) = frame.project(DVec3::ZERO) else {
        return;
    };
    let (w, h) = (target.w, target.h);
    let y0 = origin.y; // image row of y = 0: the same for every x and z in these views
    let band = 0.06 * h as f64;
    let line_half = 0.6 * ss;
    let shadow_depth = 0.018 * h as f64;
    // Horizontal extent of the model on screen, from its world bounding box corners.
    let (lo, hi) = (frame.world_min, frame.world_max);
    let mut sx = (f64::INFINITY, f64::NEG_INFINITY);
    for k in 0..8 {
        let c = DVec3::new(
            if k & 1 == 0 { lo.x } else { hi.x },
            if k & 2 == 0 { lo.y } else { hi.y },
            if k & 4 == 0 { lo.z } else { hi.z },
        );
        if let Some(p) = frame.project(c) {
            sx = (sx.0.min(p.x), sx.1.max(p.x));
        }
    }
    let mid = 0.5 * (sx.0 + sx.1);
    let half_ext = (0.5 * (sx.1 - sx.0)).max(ss);
    let Some(r) = PixelRect::covering(0.0, y0 - line_half - 1.0, w as f64, y0 + band, w, h) else {
        return;
    };
    for y in r.y0..=r.y1 {
        let yc = y as f64 + 0.5;
        let below = yc - y0;
        let line_a = if below.abs() <= line_half { 0.42 } else { 0.0 };
        let band_a = if below > 0.0 {
            0.14 * (1.0 - below / band).max(0.0).powi(2)
        } else {
            0.0
        };
        let shadow_v = if below > 0.0 {
            (1.0 - below / shadow_depth).max(0.0)
        } else {
            0.0
        };
        for x in r.x0..=r.x1 {
            let mut a = 1.0 - (1.0 - line_a) * (1.0 - band_a);
            if shadow_v > 0.0 {
                let s = ((x as f64 + 0.5 - mid) / half_ext).abs();
                let shadow_a = 0.32 * shadow_v * (1.0 - smoothstep(0.75, 1.05, s));
                a = 1.0 - (1.0 - a) * (1.0 - shadow_a);
            }
            darken(target, y * w + x, a, lut);
        }
    }
}

/// ThreeQuarter: floor patch and contact shadow on the ground plane.
fn from_above(target: &mut Target, frame: &Frame, ss: f64, lut: &ColorLut) {
    let b = frame.basis;
    if b.forward.y.abs() < 1e-6 {
        return;
    }
    let (lo, hi) = (frame.world_min, frame.world_max);
    let centre = DVec3::new(0.5 * (lo.x + hi.x), 0.0, 0.5 * (lo.z + hi.z));
    let span = (hi.x - lo.x).max(hi.z - lo.z).max(1e-9);
    let half =
        DVec3::new(0.5 * (hi.x - lo.x), 0.0, 0.5 * (hi.z - lo.z)).max(DVec3::splat(0.04 * span));
    let tile = half + DVec3::splat(0.3 * span);
    let shadow = half * 1.1 + DVec3::splat(0.03 * span);
    // Screen rectangle of the floor patch.
    let mut bounds = (
        f64::INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::NEG_INFINITY,
    );
    for (sx, sz) in [(-1.0, -1.0), (-1.0, 1.0), (1.0, -1.0), (1.0, 1.0)] {
        let c = centre + DVec3::new(sx * tile.x, 0.0, sz * tile.z);
        if let Some(p) = frame.project(c) {
            bounds = (
                bounds.0.min(p.x),
                bounds.1.min(p.y),
                bounds.2.max(p.x),
                bounds.3.max(p.y),
            );
        }
    }
    let (w, h) = (target.w, target.h);
    let Some(r) = PixelRect::covering(bounds.0, bounds.1, bounds.2, bounds.3, w, h) else {
        return;
    };
    // The cue is smooth, so it is evaluated once per output pixel (a block of `ss` x
    // `ss` samples, all still background). The ground point under a pixel is affine in
    // the pixel position: start of each row plus a constant step per block.
    let ground_at = |x: f64, y: f64| {
        let (u, v) = frame.unproject_xy(x, y);
        let t = -(b.right.y * u + b.up.y * v) / b.forward.y;
        b.right * u + b.up * v + b.forward * t - centre
    };
    let n = ss.max(1.0) as usize;
    let (bx0, by0) = (r.x0 / n * n, r.y0 / n * n);
    let half = 0.5 * n as f64;
    let step = ground_at(bx0 as f64 + half + n as f64, half) - ground_at(bx0 as f64 + half, half);
    for by in (by0..=r.y1).step_by(n) {
        let mut g = ground_at(bx0 as f64 + half, by as f64 + half);
        for bx in (bx0..=r.x1).step_by(n) {
            let (dx, dz) = (g.x.abs() / tile.x, g.z.abs() / tile.z);
            g += step;
            if dx >= 1.0 || dz >= 1.0 {
                continue; // outside the floor patch (which contains the shadow)
            }
            let patch = (1.0 - smoothstep(0.7, 1.0, dx)) * (1.0 - smoothstep(0.7, 1.0, dz));
            let (ex, ez) = (dx * tile.x / shadow.x, dz * tile.z / shadow.z);
            let contact = 1.0 - smoothstep(0.35, 1.0, (ex * ex + ez * ez).sqrt());
            let a = 1.0 - (1.0 - 0.09 * patch) * (1.0 - 0.3 * contact);
            let c = lut.blend(target.color[by * w + bx], GROUND_TINT, a as f32);
            for y in by..(by + n).min(h) {
                let row = y * w;
                target.color[row + bx..row + (bx + n).min(w)].fill(c);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::{Scene, ScenePoint};
    use super::*;

    fn two_point_scene() -> Scene {
        let pt = |x, y, z| ScenePoint {
            position: DVec3::new(x, y, z),
            ..ScenePoint::default()
        };
        Scene {
            points: vec![pt(-0.3, 0.0, -1.0), pt(0.3, 1.0, 1.0)],
            ..Scene::default()
        }
    }

    #[test]
    fn side_ground_line_sits_at_y_zero() {
        let scene = two_point_scene();
        let frame = Frame::fit(&scene, View::Side, 200, 100, 0.0, &[]).expect("frame");
        let mut t = Target::new(200, 100, [200, 200, 200]);
        draw(&mut t, &frame, View::Side, 1.0, &ColorLut::new());
        let row = frame.project(DVec3::ZERO).expect("finite").y as usize;
        assert!(
            t.color[row * 200 + 5][0] < 170,
            "line drawn at the ground row"
        );
        assert_eq!(
            t.color[(row - 5) * 200 + 5],
            [200, 200, 200],
            "sky untouched"
        );
        // Contact shadow under the model is darker than the band at the image edge.
        assert!(t.color[(row + 1) * 200 + 100][0] < t.color[(row + 1) * 200 + 1][0]);
    }

    #[test]
    fn three_quarter_shadow_is_under_the_model_and_top_draws_nothing() {
        let scene = two_point_scene();
        let lut = ColorLut::new();
        let frame = Frame::fit(&scene, View::ThreeQuarter, 200, 200, 0.0, &[]).expect("frame");
        let mut t = Target::new(200, 200, [200, 200, 200]);
        draw(&mut t, &frame, View::ThreeQuarter, 1.0, &lut);
        let c = frame.project(DVec3::ZERO).expect("finite");
        assert!(t.color[c.y as usize * 200 + c.x as usize][0] < 180);
        assert_eq!(t.color[0], [200, 200, 200]);
        let frame = Frame::fit(&scene, View::Top, 50, 50, 0.0, &[]).expect("frame");
        let mut t = Target::new(50, 50, [200, 200, 200]);
        draw(&mut t, &frame, View::Top, 1.0, &lut);
        assert!(t.color.iter().all(|&c| c == [200, 200, 200]));
    }
}
