//! Low-level rasterization: the supersampled colour + depth target, coverage of
//! triangles, discs and thick line segments, sRGB conversion tables and the
//! box-filter downsample.
//!
//! Triangles are rasterized with integer edge functions on vertices snapped to 1/16
//! pixel and the top-left fill rule, so triangles sharing an edge neither overlap nor
//! leave cracks. Coverage functions only report pixels; the caller's closure does the
//! depth test and shading, which keeps this file free of any scene knowledge.

use super::Image;

/// Colour and depth buffers of the (supersampled) image being drawn.
pub(super) struct Target {
    /// Width in pixels.
    pub w: usize,
    /// Height in pixels.
    pub h: usize,
    /// sRGB colour per pixel, row-major from the top-left.
    pub color: Vec<[u8; 3]>,
    /// Normalised depth per pixel (smaller is nearer); `INFINITY` where empty.
    pub depth: Vec<f32>,
}

impl Target {
    /// A target cleared to `background` with an empty depth buffer.
    pub fn new(w: usize, h: usize, background: [u8; 3]) -> Target {
        Target {
            w,
            h,
            color: vec![background; w * h],
            depth: vec![f32::INFINITY; w * h],
        }
    }
}

/// Inclusive pixel rectangle, already clipped to a target.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) struct PixelRect {
    /// First column.
    pub x0: usize,
    /// First row.
    pub y0: usize,
    /// Last column (inclusive).
    pub x1: usize,
    /// Last row (inclusive).
    pub y1: usize,
}

impl PixelRect {
    /// Pixels touched by the continuous box `[xmin, xmax] x [ymin, ymax]`, clipped to a
    /// `w` x `h` target; `None` if it lies outside or is not finite.
    pub fn covering(
        xmin: f64,
        ymin: f64,
        xmax: f64,
        ymax: f64,
        w: usize,
        h: usize,
    ) -> Option<Self> {
        if w == 0 || h == 0 || !(xmin <= xmax && ymin <= ymax) {
            return None;
        }
        // `as` saturates, so huge or infinite bounds clamp safely.
        let x0 = (xmin.floor().max(0.0)) as usize;
        let y0 = (ymin.floor().max(0.0)) as usize;
        let x1 = (xmax.ceil().min((w - 1) as f64)) as usize;
        let y1 = (ymax.ceil().min((h - 1) as f64)) as usize;
        if xmax < 0.0 || ymax < 0.0 || x0 > x1 || y0 > y1 {
            return None;
        }
        Some(PixelRect { x0, y0, x1, y1 })
    }

    /// Smallest rectangle holding both.
    pub fn union(self, o: PixelRect) -> PixelRect {
        PixelRect {
            x0: self.x0.min(o.x0),
            y0: self.y0.min(o.y0),
            x1: self.x1.max(o.x1),
            y1: self.y1.max(o.y1),
        }
    }
}

/// Sub-pixel precision of snapped triangle vertices (1/16 pixel).
const SUB: i64 = 16;
/// Vertices farther than this from the image (in pixels) make a triangle be skipped,
/// which keeps every edge-function product far inside `i64`.
const MAX_COORD: f64 = 1.0e7;

/// Calls `frag(pixel_index, l1, l2)` for every pixel centre inside the triangle, where
/// `l1` and `l2` are the barycentric weights of `v[1]` and `v[2]` (`l0 = 1 - l1 - l2`).
/// Zero-area, non-finite or absurdly large triangles cover nothing.
pub(super) fn triangle(
    v: [[f64; 2]; 3],
    w: usize,
    h: usize,
    mut frag: impl FnMut(usize, f32, f32),
) {
    if v.iter()
        .flatten()
        .any(|c| !c.is_finite() || c.abs() > MAX_COORD)
    {
        return;
    }
    let xmin = v[0][0].min(v[1][0]).min(v[2][0]);
    let xmax = v[0][0].max(v[1][0]).max(v[2][0]);
    let ymin = v[0][1].min(v[1][1]).min(v[2][1]);
    let ymax = v[0][1].max(v[1][1]).max(v[2][1]);
    let Some(r) = PixelRect::covering(xmin, ymin, xmax, ymax, w, h) else {
        return;
    };
    let snap = |c: f64| (c * SUB as f64).round() as i64;
    let mut p = v.map(|q| [snap(q[0]), snap(q[1])]);
    let mut area =
        (p[1][0] - p[0][0]) * (p[2][1] - p[0][1]) - (p[1][1] - p[0][1]) * (p[2][0] - p[0][0]);
    if area == 0 {
        return;
    }
    // Make the winding positive; remember to swap the weights back.
    let swapped = area < 0;
    if swapped {
        p.swap(1, 2);
        area = -area;
    }
    // Edge i is opposite vertex i: weight of vertex i.
    let edges = [(p[1], p[2]), (p[2], p[0]), (p[0], p[1])];
    let px0 = r.x0 as i64 * SUB + SUB / 2;
    let py0 = r.y0 as i64 * SUB + SUB / 2;
    let mut row = [0i64; 3];
    let mut step_x = [0i64; 3];
    let mut step_y = [0i64; 3];
    for (i, (a, b)) in edges.iter().enumerate() {
        let dx = b[0] - a[0];
        let dy = b[1] - a[1];
        // Top-left rule (y down, inside on the positive side): pixels exactly on an
        // edge belong to it only if it is a left edge or a top edge.
        let top_left = dy < 0 || (dy == 0 && dx > 0);
        let bias = if top_left { 0 } else { -1 };
        row[i] = dx * (py0 - a[1]) - dy * (px0 - a[0]) + bias;
        step_x[i] = -dy * SUB;
        step_y[i] = dx * SUB;
    }
    let inv_area = 1.0 / area as f64;
    for y in r.y0..=r.y1 {
        let mut e = row;
        let base = y * w;
        for x in r.x0..=r.x1 {
            if (e[0] | e[1] | e[2]) >= 0 {
                let l1 = (e[1] as f64 * inv_area) as f32;
                let l2 = (e[2] as f64 * inv_area) as f32;
                if swapped {
                    frag(base + x, l2, l1);
                } else {
                    frag(base + x, l1, l2);
                }
            }
            e[0] += step_x[0];
            e[1] += step_x[1];
            e[2] += step_x[2];
        }
        row[0] += step_y[0];
        row[1] += step_y[1];
        row[2] += step_y[2];
    }
}

/// Calls `frag(pixel_index, distance_from_centre)` for pixel centres within `radius`
/// of `(cx, cy)`.
pub(super) fn disc(
    cx: f64,
    cy: f64,
    radius: f64,
    w: usize,
    h: usize,
    mut frag: impl FnMut(usize, f64),
) {
    if !(radius > 0.0 && cx.is_finite() && cy.is_finite()) {
        return;
    }
    let Some(r) = PixelRect::covering(cx - radius, cy - radius, cx + radius, cy + radius, w, h)
    else {
        return;
    };
    let r2 = radius * radius;
    for y in r.y0..=r.y1 {
        let dy = y as f64 + 0.5 - cy;
        for x in r.x0..=r.x1 {
            let dx = x as f64 + 0.5 - cx;
            let d2 = dx * dx + dy * dy;
            if d2 <= r2 {
                frag(y * w + x, d2.sqrt());
            }
        }
    }
}

/// Calls `frag(pixel_index, t, distance)` for pixel centres within `half_width` of the
/// segment `a`-`b` (a capsule, so consecutive segments join smoothly); `t` in `0..=1` is
/// the position of the nearest segment point, for interpolating depth, and `distance`
/// the pixel's distance from it.
pub(super) fn capsule(
    a: [f64; 2],
    b: [f64; 2],
    half_width: f64,
    w: usize,
    h: usize,
    mut frag: impl FnMut(usize, f64, f64),
) {
    if half_width.is_nan() || half_width <= 0.0 || a.iter().chain(&b).any(|c| !c.is_finite()) {
        return;
    }
    let Some(r) = PixelRect::covering(
        a[0].min(b[0]) - half_width,
        a[1].min(b[1]) - half_width,
        a[0].max(b[0]) + half_width,
        a[1].max(b[1]) + half_width,
        w,
        h,
    ) else {
        return;
    };
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let len2 = dx * dx + dy * dy;
    let inv_len2 = if len2 > 0.0 { 1.0 / len2 } else { 0.0 };
    let hw2 = half_width * half_width;
    for y in r.y0..=r.y1 {
        let py = y as f64 + 0.5 - a[1];
        for x in r.x0..=r.x1 {
            let px = x as f64 + 0.5 - a[0];
            let t = ((px * dx + py * dy) * inv_len2).clamp(0.0, 1.0);
            let (ex, ey) = (px - t * dx, py - t * dy);
            let d2 = ex * ex + ey * ey;
            if d2 <= hw2 {
                frag(y * w + x, t, d2.sqrt());
            }
        }
    }
}

/// Lookup tables between 8-bit sRGB and linear light.
pub(super) struct ColorLut {
    /// Linear value of each 8-bit sRGB level.
    to_linear: [f32; 256],
    /// sRGB level of each of `SRGB_STEPS` evenly spaced linear values.
    to_srgb: Vec<u8>,
}

/// Number of entries in the linear-to-sRGB table.
const SRGB_STEPS: usize = 4096;

impl ColorLut {
    /// Builds both tables (a few thousand `powf` calls).
    pub fn new() -> ColorLut {
        let mut to_linear = [0.0f32; 256];
        for (i, v) in to_linear.iter_mut().enumerate() {
            let c = i as f64 / 255.0;
            let l = if c <= 0.04045 {
                c / 12.92
            } else {
                ((c + 0.055) / 1.055).powf(2.4)
            };
            *v = l as f32;
        }
        let to_srgb = (0..SRGB_STEPS)
            .map(|i| {
                let l = i as f64 / (SRGB_STEPS - 1) as f64;
                let c = if l <= 0.003_130_8 {
                    l * 12.92
                } else {
                    1.055 * l.powf(1.0 / 2.4) - 0.055
                };
                (c * 255.0).round().clamp(0.0, 255.0) as u8
            })
            .collect();
        ColorLut { to_linear, to_srgb }
    }

    /// Linear value of one sRGB channel.
    #[inline]
    pub fn linear(&self, c: u8) -> f32 {
        self.to_linear[c as usize]
    }

    /// Linear values of an sRGB colour.
    #[inline]
    pub fn linear3(&self, c: [u8; 3]) -> [f32; 3] {
        c.map(|v| self.linear(v))
    }

    /// sRGB channel of a linear value; clamps to `0..=1`, NaN gives 0.
    #[inline]
    pub fn srgb(&self, l: f32) -> u8 {
        // Float-to-int `as` saturates and maps NaN to 0.
        let i = ((l * (SRGB_STEPS - 1) as f32) + 0.5) as usize;
        self.to_srgb[i.min(SRGB_STEPS - 1)]
    }

    /// sRGB colour of a linear colour.
    #[inline]
    pub fn srgb3(&self, l: [f32; 3]) -> [u8; 3] {
        l.map(|v| self.srgb(v))
    }

    /// Blends `over` onto `under` (both sRGB) with coverage `alpha`, in linear light.
    #[inline]
    pub fn blend(&self, under: [u8; 3], over: [u8; 3], alpha: f32) -> [u8; 3] {
        let mut out = [0u8; 3];
        for c in 0..3 {
            let u = self.linear(under[c]);
            let o = self.linear(over[c]);
            out[c] = self.srgb(u + (o - u) * alpha);
        }
        out
    }
}

/// Averages each `factor` x `factor` block of the target (in linear light) into one
/// output pixel.
pub(super) fn downsample(target: &Target, factor: usize, lut: &ColorLut) -> Image {
    let factor = factor.max(1);
    let (ow, oh) = (target.w / factor, target.h / factor);
    let mut rgb = Vec::with_capacity(ow * oh * 3);
    if factor == 1 {
        for c in &target.color {
            rgb.extend_from_slice(c);
        }
    } else {
        let inv = 1.0 / (factor * factor) as f32;
        let mut acc = vec![[0.0f32; 3]; ow];
        for oy in 0..oh {
            acc.fill([0.0; 3]);
            for sy in 0..factor {
                let row = &target.color[(oy * factor + sy) * target.w..][..ow * factor];
                for (a, block) in acc.iter_mut().zip(row.chunks_exact(factor)) {
                    for px in block {
                        a[0] += lut.linear(px[0]);
                        a[1] += lut.linear(px[1]);
                        a[2] += lut.linear(px[2]);
                    }
                }
            }
            for a in &acc {
                rgb.extend_from_slice(&lut.srgb3(a.map(|v| v * inv)));
            }
        }
    }
    Image {
        width: ow as u32,
        height: oh as u32,
        rgb,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn coverage(v: [[f64; 2]; 3], w: usize, h: usize) -> Vec<u32> {
        let mut hits = vec![0u32; w * h];
        triangle(v, w, h, |i, _, _| hits[i] += 1);
        hits
    }

    #[test]
    fn shared_edge_has_no_gaps_or_overlaps() {
        // A square split along its diagonal, with vertices on pixel centres so the
        // tie-breaking rule matters.
        let (w, h) = (12, 12);
        let a = [1.5, 1.5];
        let b = [9.5, 1.5];
        let c = [9.5, 9.5];
        let d = [1.5, 9.5];
        let mut hits = coverage([a, b, c], w, h);
        for (x, y) in coverage([a, c, d], w, h).iter().zip(hits.iter_mut()) {
            *y += x;
        }
        assert!(hits.iter().all(|&n| n <= 1), "overlap on the shared edge");
        // Top-left rule: left/top boundary pixels in, right/bottom out: 8x8 pixels.
        assert_eq!(hits.iter().sum::<u32>(), 64);
        assert_eq!(hits[12 + 1], 1);
        assert_eq!(hits[9 * 12 + 9], 0);
    }

    #[test]
    fn barycentrics_interpolate_and_winding_does_not_matter() {
        let v = [[0.0, 0.0], [8.0, 0.0], [0.0, 8.0]];
        let mut seen = Vec::new();
        triangle(v, 8, 8, |i, l1, l2| seen.push((i, l1, l2)));
        let mut seen_rev = Vec::new();
        triangle([v[0], v[2], v[1]], 8, 8, |i, l1, l2| {
            seen_rev.push((i, l2, l1))
        });
        assert_eq!(seen.len(), 28);
        assert_eq!(seen, seen_rev);
        let &(_, l1, l2) = seen.iter().find(|s| s.0 == 0).expect("pixel 0 covered");
        assert!((l1 - 0.5 / 8.0).abs() < 1e-3 && (l2 - 0.5 / 8.0).abs() < 1e-3);
    }

    #[test]
    fn degenerate_triangles_cover_nothing() {
        let mut n = 0;
        let mut count = |_: usize, _: f32, _: f32| n += 1;
        triangle([[1.0, 1.0], [5.0, 5.0], [3.0, 3.0]], 8, 8, &mut count);
        triangle([[f64::NAN, 1.0], [5.0, 5.0], [3.0, 1.0]], 8, 8, &mut count);
        triangle([[1e30, 1.0], [5.0, 5.0], [3.0, 1.0]], 8, 8, &mut count);
        triangle(
            [[-50.0, -50.0], [-40.0, -50.0], [-50.0, -40.0]],
            8,
            8,
            &mut count,
        );
        triangle([[0.0, 0.0], [8.0, 0.0], [0.0, 8.0]], 0, 0, &mut count);
        assert_eq!(n, 0);
    }

    #[test]
    fn disc_and_capsule_cover_expected_pixels() {
        let mut n = 0;
        disc(5.0, 5.0, 2.0, 10, 10, |_, d| {
            assert!(d <= 2.0);
            n += 1;
        });
        assert_eq!(n, 12);
        let mut rows = std::collections::BTreeSet::new();
        capsule([0.0, 5.0], [10.0, 5.0], 1.0, 10, 10, |i, t, d| {
            assert!((0.0..=1.0).contains(&t));
            assert!((d - 0.5).abs() < 1e-12);
            rows.insert(i / 10);
        });
        assert_eq!(rows.into_iter().collect::<Vec<_>>(), vec![4, 5]);
        capsule([f64::NAN, 0.0], [1.0, 1.0], 1.0, 10, 10, |_, _, _| {
            panic!("drawn")
        });
    }

    #[test]
    fn lut_round_trips_and_downsample_averages_in_linear() {
        let lut = ColorLut::new();
        for c in [0u8, 1, 50, 128, 254, 255] {
            assert_eq!(lut.srgb(lut.linear(c)), c);
        }
        assert_eq!(lut.srgb(f32::NAN), 0);
        assert_eq!(lut.srgb(7.0), 255);
        let mut t = Target::new(2, 2, [0, 0, 0]);
        t.color[0] = [255, 255, 255];
        t.color[3] = [255, 255, 255];
        let img = downsample(&t, 2, &lut);
        assert_eq!((img.width, img.height), (1, 1));
        // Half white in linear light is sRGB 188, not 128.
        assert_eq!(img.pixel(0, 0), [188, 188, 188]);
    }
}
