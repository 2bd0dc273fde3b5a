//! A built-in 5x7 bitmap font (printable ASCII, with two-row descenders for
//! g, j, p, q, y and the comma family), and the caption box and point labels drawn on
//! the final image.
//!
//! Glyphs are stored row by row, top first; bit 4 of each row is the leftmost column.
//! Each glyph cell is 6 x 10 font pixels (one column and one row of spacing) and is
//! drawn at an integer scale chosen from the image size.

use super::Image;

/// Glyph width in font pixels.
const GLYPH_W: usize = 5;
/// Glyph height including the descender rows.
const GLYPH_H: usize = 9;
/// Horizontal advance per character in font pixels.
const ADVANCE: usize = GLYPH_W + 1;
/// Line spacing in font pixels.
const LINE_H: usize = GLYPH_H + 2;

/// Glyphs for ASCII 32 (space) through 126 (`~`).
#[rustfmt::skip]
const GLYPHS: [[u8; GLYPH_H]; 95] = [
    [0b00000, 0b00000, 0b00000, 0b00000, 0b00000, 0b00000, 0b00000, 0, 0], // ' '
    [0b00100, 0b00100, 0b00100, 0b00100, 0b00100, 0b00000, 0b00100, 0, 0], // !
    [0b01010, 0b01010, 0b01010, 0b00000, 0b00000, 0b00000, 0b00000, 0, 0], // "
    [0b01010, 0b01010, 0b11111, 0b01010, 0b11111, 0b01010, 0b01010, 0, 0], // #
    [0b00100, 0b01111, 0b10100, 0b01110, 0b00101, 0b11110, 0b00100, 0, 0], // $
    [0b11000, 0b11001, 0b00010, 0b00100, 0b01000, 0b10011, 0b00011, 0, 0], // %
    [0b01100, 0b10010, 0b10100, 0b01000, 0b10101, 0b10010, 0b01101, 0, 0], // &
    [0b00100, 0b00100, 0b01000, 0b00000, 0b00000, 0b00000, 0b00000, 0, 0], // '
    [0b00010, 0b00100, 0b01000, 0b01000, 0b01000, 0b00100, 0b00010, 0, 0], // (
    [0b01000, 0b00100, 0b00010, 0b00010, 0b00010, 0b00100, 0b01000, 0, 0], // )
    [0b00000, 0b00100, 0b10101, 0b01110, 0b10101, 0b00100, 0b00000, 0, 0], // *
    [0b00000, 0b00100, 0b00100, 0b11111, 0b00100, 0b00100, 0b00000, 0, 0], // +
    [0b00000, 0b00000, 0b00000, 0b00000, 0b00000, 0b01100, 0b01100, 0b00100, 0b01000], // ,
    [0b00000, 0b00000, 0b00000, 0b11111, 0b00000, 0b00000, 0b00000, 0, 0], // -
    [0b00000, 0b00000, 0b00000, 0b00000, 0b00000, 0b01100, 0b01100, 0, 0], // .
    [0b00000, 0b00001, 0b00010, 0b00100, 0b01000, 0b10000, 0b00000, 0, 0], // /
    [0b01110, 0b10001, 0b10011, 0b10101, 0b11001, 0b10001, 0b01110, 0, 0], // 0
    [0b00100, 0b01100, 0b00100, 0b00100, 0b00100, 0b00100, 0b01110, 0, 0], // 1
    [0b01110, 0b10001, 0b00001, 0b00010, 0b00100, 0b01000, 0b11111, 0, 0], // 2
    [0b11111, 0b00010, 0b00100, 0b00010, 0b00001, 0b10001, 0b01110, 0, 0], // 3
    [0b00010, 0b00110, 0b01010, 0b10010, 0b11111, 0b00010, 0b00010, 0, 0], // 4
    [0b11111, 0b10000, 0b11110, 0b00001, 0b00001, 0b10001, 0b01110, 0, 0], // 5
    [0b00110, 0b01000, 0b10000, 0b11110, 0b10001, 0b10001, 0b01110, 0, 0], // 6
    [0b11111, 0b00001, 0b00010, 0b00100, 0b01000, 0b01000, 0b01000, 0, 0], // 7
    [0b01110, 0b10001, 0b10001, 0b01110, 0b10001, 0b10001, 0b01110, 0, 0], // 8
    [0b01110, 0b10001, 0b10001, 0b01111, 0b00001, 0b00010, 0b01100, 0, 0], // 9
    [0b00000, 0b01100, 0b01100, 0b00000, 0b01100, 0b01100, 0b00000, 0, 0], // :
    [0b00000, 0b01100, 0b01100, 0b00000, 0b00000, 0b01100, 0b01100, 0b00100, 0b01000], // ;
    [0b00010, 0b00100, 0b01000, 0b10000, 0b01000, 0b00100, 0b00010, 0, 0], // <
    [0b00000, 0b00000, 0b11111, 0b00000, 0b11111, 0b00000, 0b00000, 0, 0], // =
    [0b01000, 0b00100, 0b00010, 0b00001, 0b00010, 0b00100, 0b01000, 0, 0], // >
    [0b01110, 0b10001, 0b00001, 0b00010, 0b00100, 0b00000, 0b00100, 0, 0], // ?
    [0b01110, 0b10001, 0b00001, 0b01101, 0b10101, 0b10101, 0b01110, 0, 0], // @
    [0b01110, 0b10001, 0b10001, 0b11111, 0b10001, 0b10001, 0b10001, 0, 0], // A
    [0b11110, 0b10001, 0b10001, 0b11110, 0b10001, 0b10001, 0b11110, 0, 0], // B
    [0b01110, 0b10001, 0b10000, 0b10000, 0b10000, 0b10001, 0b01110, 0, 0], // C
    [0b11100, 0b10010, 0b10001, 0b10001, 0b10001, 0b10010, 0b11100, 0, 0], // D
    [0b11111, 0b10000, 0b10000, 0b11110, 0b10000, 0b10000, 0b11111, 0, 0], // E
    [0b11111, 0b10000, 0b10000, 0b11110, 0b10000, 0b10000, 0b10000, 0, 0], // F
    [0b01110, 0b10001, 0b10000, 0b10111, 0b10001, 0b10001, 0b01111, 0, 0], // G
    [0b10001, 0b10001, 0b10001, 0b11111, 0b10001, 0b10001, 0b10001, 0, 0], // H
    [0b01110, 0b00100, 0b00100, 0b00100, 0b00100, 0b00100, 0b01110, 0, 0], // I
    [0b00111, 0b00010, 0b00010, 0b00010, 0b00010, 0b10010, 0b01100, 0, 0], // J
    [0b10001, 0b10010, 0b10100, 0b11000, 0b10100, 0b10010, 0b10001, 0, 0], // K
    [0b10000, 0b10000, 0b10000, 0b10000, 0b10000, 0b10000, 0b11111, 0, 0], // L
    [0b10001, 0b11011, 0b10101, 0b10101, 0b10001, 0b10001, 0b10001, 0, 0], // M
    [0b10001, 0b10001, 0b11001, 0b10101, 0b10011, 0b10001, 0b10001, 0, 0], // N
    [0b01110, 0b10001, 0b10001, 0b10001, 0b10001, 0b10001, 0b01110, 0, 0], // O
    [0b11110, 0b10001, 0b10001, 0b11110, 0b10000, 0b10000, 0b10000, 0, 0], // P
    [0b01110, 0b10001, 0b10001, 0b10001, 0b10101, 0b10010, 0b01101, 0, 0], // Q
    [0b11110, 0b10001, 0b10001, 0b11110, 0b10100, 0b10010, 0b10001, 0, 0], // R
    [0b01111, 0b10000, 0b10000, 0b01110, 0b00001, 0b00001, 0b11110, 0, 0], // S
    [0b11111, 0b00100, 0b00100, 0b00100, 0b00100, 0b00100, 0b00100, 0, 0], // T
    [0b10001, 0b10001, 0b10001, 0b10001, 0b10001, 0b10001, 0b01110, 0, 0], // U
    [0b10001, 0b10001, 0b10001, 0b10001, 0b10001, 0b01010, 0b00100, 0, 0], // V
    [0b10001, 0b10001, 0b10001, 0b10101, 0b10101, 0b10101, 0b01010, 0, 0], // W
    [0b10001, 0b10001, 0b01010, 0b00100, 0b01010, 0b10001, 0b10001, 0, 0], // X
    [0b10001, 0b10001, 0b10001, 0b01010, 0b00100, 0b00100, 0b00100, 0, 0], // Y
    [0b11111, 0b00001, 0b00010, 0b00100, 0b01000, 0b10000, 0b11111, 0, 0], // Z
    [0b01110, 0b01000, 0b01000, 0b01000, 0b01000, 0b01000, 0b01110, 0, 0], // [
    [0b00000, 0b10000, 0b01000, 0b00100, 0b00010, 0b00001, 0b00000, 0, 0], // \
    [0b01110, 0b00010, 0b00010, 0b00010, 0b00010, 0b00010, 0b01110, 0, 0], // ]
    [0b00100, 0b01010, 0b10001, 0b00000, 0b00000, 0b00000, 0b00000, 0, 0], // ^
    [0b00000, 0b00000, 0b00000, 0b00000, 0b00000, 0b00000, 0b11111, 0, 0], // _
    [0b01000, 0b00100, 0b00010, 0b00000, 0b00000, 0b00000, 0b00000, 0, 0], // `
    [0b00000, 0b00000, 0b01110, 0b00001, 0b01111, 0b10001, 0b01111, 0, 0], // a
    [0b10000, 0b10000, 0b10110, 0b11001, 0b10001, 0b10001, 0b11110, 0, 0], // b
    [0b00000, 0b00000, 0b01110, 0b10000, 0b10000, 0b10001, 0b01110, 0, 0], // c
    [0b00001, 0b00001, 0b01101, 0b10011, 0b10001, 0b10001, 0b01111, 0, 0], // d
    [0b00000, 0b00000, 0b01110, 0b10001, 0b11111, 0b10000, 0b01110, 0, 0], // e
    [0b00110, 0b01001, 0b01000, 0b11100, 0b01000, 0b01000, 0b01000, 0, 0], // f
    [0b00000, 0b00000, 0b01111, 0b10001, 0b10001, 0b10001, 0b01111, 0b00001, 0b01110], // g
    [0b10000, 0b10000, 0b10110, 0b11001, 0b10001, 0b10001, 0b10001, 0, 0], // h
    [0b00100, 0b00000, 0b01100, 0b00100, 0b00100, 0b00100, 0b01110, 0, 0], // i
    [0b00010, 0b00000, 0b00110, 0b00010, 0b00010, 0b00010, 0b00010, 0b10010, 0b01100], // j
    [0b10000, 0b10000, 0b10010, 0b10100, 0b11000, 0b10100, 0b10010, 0, 0], // k
    [0b01100, 0b00100, 0b00100, 0b00100, 0b00100, 0b00100, 0b01110, 0, 0], // l
    [0b00000, 0b00000, 0b11010, 0b10101, 0b10101, 0b10001, 0b10001, 0, 0], // m
    [0b00000, 0b00000, 0b10110, 0b11001, 0b10001, 0b10001, 0b10001, 0, 0], // n
    [0b00000, 0b00000, 0b01110, 0b10001, 0b10001, 0b10001, 0b01110, 0, 0], // o
    [0b00000, 0b00000, 0b11110, 0b10001, 0b10001, 0b10001, 0b11110, 0b10000, 0b10000], // p
    [0b00000, 0b00000, 0b01111, 0b10001, 0b10001, 0b10001, 0b01111, 0b00001, 0b00001], // q
    [0b00000, 0b00000, 0b10110, 0b11001, 0b10000, 0b10000, 0b10000, 0, 0], // r
    [0b00000, 0b00000, 0b01111, 0b10000, 0b01110, 0b00001, 0b11110, 0, 0], // s
    [0b01000, 0b01000, 0b11100, 0b01000, 0b01000, 0b01001, 0b00110, 0, 0], // t
    [0b00000, 0b00000, 0b10001, 0b10001, 0b10001, 0b10011, 0b01101, 0, 0], // u
    [0b00000, 0b00000, 0b10001, 0b10001, 0b10001, 0b01010, 0b00100, 0, 0], // v
    [0b00000, 0b00000, 0b10001, 0b10001, 0b10101, 0b10101, 0b01010, 0, 0], // w
    [0b00000, 0b00000, 0b10001, 0b01010, 0b00100, 0b01010, 0b10001, 0, 0], // x
    [0b00000, 0b00000, 0b10001, 0b10001, 0b10001, 0b10001, 0b01111, 0b00001, 0b01110], // y
    [0b00000, 0b00000, 0b11111, 0b00010, 0b00100, 0b01000, 0b11111, 0, 0], // z
    [0b00010, 0b00100, 0b00100, 0b01000, 0b00100, 0b00100, 0b00010, 0, 0], // {
    [0b00100, 0b00100, 0b00100, 0b00100, 0b00100, 0b00100, 0b00100, 0, 0], // |
    [0b01000, 0b00100, 0b00100, 0b00010, 0b00100, 0b00100, 0b01000, 0, 0], // }
    [0b00000, 0b00000, 0b01000, 0b10101, 0b00010, 0b00000, 0b00000, 0, 0], // ~
];

/// Bitmap of a character; anything outside printable ASCII shows as `?`.
pub(super) fn glyph(c: char) -> &'static [u8; GLYPH_H] {
    let code = c as u32;
    let index = if (32..=126).contains(&code) {
        code - 32
    } else {
        u32::from(b'?') - 32
    };
    &GLYPHS[index as usize]
}

/// Whether font pixel (`col`, `row`) of a glyph is ink.
fn ink(g: &[u8; GLYPH_H], col: usize, row: usize) -> bool {
    g[row] & (1 << (GLYPH_W - 1 - col)) != 0
}

/// Font scale for an image: about 3x at 1600 x 1000, never below 1.
pub(super) fn scale_for(width: u32, height: u32) -> usize {
    let s = (f64::from(width) / 500.0)
        .min(f64::from(height) / 300.0)
        .round();
    s.clamp(1.0, 8.0) as usize
}

/// Splits text into lines that fit `max_chars`: explicit newlines first, then greedy
/// word wrapping, hard-splitting words longer than a line. Tabs become spaces.
pub(super) fn wrap(text: &str, max_chars: usize) -> Vec<Vec<char>> {
    let max_chars = max_chars.max(1);
    let mut lines = Vec::new();
    for raw in text.lines() {
        let mut line: Vec<char> = Vec::new();
        for word in raw.split([' ', '\t']) {
            let word: Vec<char> = word.chars().filter(|c| !c.is_control()).collect();
            if !line.is_empty() && line.len() + 1 + word.len() > max_chars {
                lines.push(std::mem::take(&mut line));
            }
            if !line.is_empty() {
                line.push(' ');
            }
            for c in word {
                if line.len() == max_chars {
                    lines.push(std::mem::take(&mut line));
                }
                line.push(c);
            }
        }
        lines.push(line);
    }
    lines
}

/// Where a caption goes: its wrapped lines, font scale and panel rectangle.
struct Layout {
    /// Wrapped lines of characters.
    lines: Vec<Vec<char>>,
    /// Output pixels per font pixel.
    scale: usize,
    /// Panel left and top edge (the same margin from both image edges).
    margin: usize,
    /// Padding between the panel edge and the text.
    pad: usize,
    /// Panel width in pixels.
    panel_w: usize,
    /// Panel height in pixels.
    panel_h: usize,
}

/// Lays out `text` for a `width` x `height` image; `None` if there is nothing to draw.
fn layout(width: u32, height: u32, text: &str) -> Option<Layout> {
    if width == 0 || height == 0 || text.trim().is_empty() {
        return None;
    }
    let scale = scale_for(width, height);
    let margin = 4 * scale;
    let pad = 3 * scale;
    let max_chars = (width as usize).saturating_sub(2 * (margin + pad)) / (ADVANCE * scale);
    let lines = wrap(text, max_chars);
    let longest = lines.iter().map(Vec::len).max().unwrap_or(0);
    if longest == 0 {
        return None;
    }
    let panel_w = longest * ADVANCE * scale - scale + 2 * pad;
    let panel_h = lines.len() * LINE_H * scale - 2 * scale + 2 * pad;
    Some(Layout {
        lines,
        scale,
        margin,
        pad,
        panel_w,
        panel_h,
    })
}

/// Height in output pixels of the band a caption occupies at the top of the image
/// (panel plus margins), 0 for no caption; the framing keeps the model below it.
pub(super) fn caption_band(width: u32, height: u32, text: &str) -> usize {
    layout(width, height, text).map_or(0, |l| 2 * l.margin + l.panel_h)
}

/// Draws `text` in the top-left corner on a translucent light panel with dark glyphs,
/// wrapped to the image width and clipped to its height.
pub(super) fn draw_caption(img: &mut Image, text: &str) {
    let (w, h) = (img.width as usize, img.height as usize);
    if img.rgb.len() < w * h * 3 {
        return;
    }
    let Some(l) = layout(img.width, img.height, text) else {
        return;
    };
    let s = l.scale;
    fill_rect(
        img,
        l.margin,
        l.margin,
        l.panel_w,
        l.panel_h,
        [250, 250, 252],
        0.72,
    );
    let ink_color = [24, 28, 36];
    for (li, line) in l.lines.iter().enumerate() {
        let top = l.margin + l.pad + li * LINE_H * s;
        for (ci, &c) in line.iter().enumerate() {
            let left = l.margin + l.pad + ci * ADVANCE * s;
            let g = glyph(c);
            for row in 0..GLYPH_H {
                for col in 0..GLYPH_W {
                    if ink(g, col, row) {
                        fill_rect(img, left + col * s, top + row * s, s, s, ink_color, 1.0);
                    }
                }
            }
        }
    }
}

/// A label to place on the final image: the pixel it belongs to, how far from that
/// pixel it must stay, and its text.
pub(super) struct LabelSpot<'a> {
    /// Anchor column, output pixels.
    pub x: f64,
    /// Anchor row, output pixels (downward).
    pub y: f64,
    /// Radius kept clear around the anchor (the marker disc), output pixels.
    pub clear: f64,
    /// The text.
    pub text: &'a str,
}

/// Font scale for labels: two thirds of the caption's, rounded up (2x at 1000 x 625 and
/// at 1600 x 1000).
pub(super) fn label_scale_for(width: u32, height: u32) -> usize {
    (scale_for(width, height) * 2).div_ceil(3)
}

/// A rectangle in output pixels: left, top, width, height.
type Rect = (f64, f64, f64, f64);

/// Area shared by two rectangles.
fn overlap(a: Rect, b: Rect) -> f64 {
    let w = (a.0 + a.2).min(b.0 + b.2) - a.0.max(b.0);
    let h = (a.1 + a.3).min(b.1 + b.3) - a.1.max(b.1);
    w.max(0.0) * h.max(0.0)
}

/// Area of `r` outside a `w` x `h` image below a `top` band.
fn outside(r: Rect, w: f64, h: f64, top: f64) -> f64 {
    r.2 * r.3 - overlap(r, (0.0, top, w, (h - top).max(0.0)))
}

/// Draws each label on a light panel beside its anchor: at the first place, trying
/// eight directions at growing distances, where it overlaps no label already placed, no
/// anchor's clear disc and nothing outside the image or in the top `band` rows (the
/// caption's); failing that, where it overlaps least. A label set away from its first
/// ring of places gets a thin leader line to its anchor.
pub(super) fn draw_labels(img: &mut Image, spots: &[LabelSpot], band: usize) {
    let (w, h) = (img.width as usize, img.height as usize);
    if img.rgb.len() < w * h * 3 {
        return;
    }
    let s = label_scale_for(img.width, img.height);
    let pad = s as f64;
    let discs: Vec<Rect> = spots
        .iter()
        .filter(|p| p.x.is_finite() && p.y.is_finite())
        .map(|p| (p.x - p.clear, p.y - p.clear, 2.0 * p.clear, 2.0 * p.clear))
        .collect();
    let mut placed: Vec<Rect> = Vec::new();
    let ink_color = [24, 28, 36];
    for spot in spots {
        let text: Vec<char> = spot.text.chars().filter(|c| !c.is_control()).collect();
        if text.is_empty() || !(spot.x.is_finite() && spot.y.is_finite()) {
            continue;
        }
        let pw = (text.len() * ADVANCE * s - s) as f64 + 2.0 * pad;
        let ph = (GLYPH_H * s) as f64 + 2.0 * pad;
        let cost = |r: Rect| {
            // Keep a font pixel of space to the other labels and discs.
            let g = s as f64;
            let near = (r.0 - g, r.1 - g, r.2 + 2.0 * g, r.3 + 2.0 * g);
            let covered: f64 = discs.iter().chain(&placed).map(|d| overlap(near, *d)).sum();
            covered + outside(r, w as f64, h as f64, band as f64)
        };
        let mut best: Option<(f64, Rect, usize)> = None;
        'rings: for ring in 0..8 {
            let d = spot.clear + 2.0 * s as f64 + 1.0 + ring as f64 * ph;
            let diag = d * std::f64::consts::FRAC_1_SQRT_2;
            let (x, y) = (spot.x, spot.y);
            let candidates = [
                (x + d, y - ph / 2.0),
                (x - d - pw, y - ph / 2.0),
                (x + diag, y - diag - ph),
                (x + diag, y + diag),
                (x - diag - pw, y - diag - ph),
                (x - diag - pw, y + diag),
                (x - pw / 2.0, y - d - ph),
                (x - pw / 2.0, y + d),
            ];
            for (cx, cy) in candidates {
                let r = (cx.round(), cy.round(), pw, ph);
                let c = cost(r);
                if best.is_none_or(|(b, _, _)| c < b) {
                    best = Some((c, r, ring));
                }
                if c == 0.0 {
                    break 'rings;
                }
            }
        }
        let Some((_, r, ring)) = best else {
            continue;
        };
        placed.push(r);
        if ring > 0 {
            // Leader from the anchor's disc edge to the panel's nearest point.
            let (tx, ty) = (spot.x.clamp(r.0, r.0 + r.2), spot.y.clamp(r.1, r.1 + r.3));
            let (dx, dy) = (tx - spot.x, ty - spot.y);
            let len = (dx * dx + dy * dy).sqrt();
            let steps = (2.0 * len).ceil() as usize;
            let lw = s.div_ceil(2);
            for k in 0..=steps {
                let t = k as f64 / steps.max(1) as f64;
                if t * len < spot.clear {
                    continue;
                }
                let (px, py) = (spot.x + t * dx, spot.y + t * dy);
                if px >= 0.0 && py >= 0.0 {
                    fill_rect(img, px as usize, py as usize, lw, lw, ink_color, 0.8);
                }
            }
        }
        draw_label(img, r, pad, s, &text, ink_color);
    }
}

/// Draws a label's panel `r` and its text, clipped to the image.
fn draw_label(img: &mut Image, r: Rect, pad: f64, s: usize, text: &[char], ink_color: [u8; 3]) {
    let x0 = r.0.max(0.0) as usize;
    let y0 = r.1.max(0.0) as usize;
    let x1 = (r.0 + r.2).max(0.0) as usize;
    let y1 = (r.1 + r.3).max(0.0) as usize;
    fill_rect(img, x0, y0, x1 - x0, y1 - y0, [250, 250, 252], 0.8);
    for (ci, &c) in text.iter().enumerate() {
        let left = r.0 + pad + (ci * ADVANCE * s) as f64;
        let g = glyph(c);
        for row in 0..GLYPH_H {
            for col in 0..GLYPH_W {
                let (px, py) = (left + (col * s) as f64, r.1 + pad + (row * s) as f64);
                if ink(g, col, row) && px >= 0.0 && py >= 0.0 {
                    fill_rect(img, px as usize, py as usize, s, s, ink_color, 1.0);
                }
            }
        }
    }
}

/// Blends a solid colour over an axis-aligned rectangle, clipped to the image.
fn fill_rect(
    img: &mut Image,
    x: usize,
    y: usize,
    rw: usize,
    rh: usize,
    color: [u8; 3],
    alpha: f32,
) {
    let (w, h) = (img.width as usize, img.height as usize);
    for py in y..(y + rh).min(h) {
        for px in x..(x + rw).min(w) {
            let i = (py * w + px) * 3;
            if let Some(dst) = img.rgb.get_mut(i..i + 3) {
                for (d, c) in dst.iter_mut().zip(color) {
                    *d = (f32::from(*d) + (f32::from(c) - f32::from(*d)) * alpha).round() as u8;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table_covers_printable_ascii_with_distinct_glyphs() {
        assert_eq!(glyph(' '), &[0; GLYPH_H]);
        let mut seen = std::collections::HashSet::new();
        for c in '!'..='~' {
            let g = glyph(c);
            assert!(g.iter().any(|&r| r != 0), "{c:?} is blank");
            assert!(g.iter().all(|&r| r < 32), "{c:?} wider than 5");
            assert!(seen.insert(*g), "{c:?} duplicates another glyph");
        }
        assert_eq!(glyph('é'), glyph('?'));
        assert_eq!(glyph('\u{7f}'), glyph('?'));
        // Spot-check a shape: 'T' has a full top bar and a centred stem.
        assert_eq!(glyph('T')[0], 0b11111);
        assert!(ink(glyph('T'), 2, 6) && !ink(glyph('T'), 0, 6));
    }

    #[test]
    fn wrapping_breaks_on_words_and_splits_long_ones() {
        let lines = wrap("side view\nleft flank muscles", 10);
        let text: Vec<String> = lines.iter().map(|l| l.iter().collect()).collect();
        assert_eq!(text, ["side view", "left flank", "muscles"]);
        let long = wrap("abcdefghij", 4);
        assert_eq!(long.len(), 3);
        assert_eq!(wrap("x", 0).len(), 1);
    }

    #[test]
    fn caption_draws_dark_ink_in_the_corner_only() {
        let mut img = Image {
            width: 200,
            height: 120,
            rgb: vec![128; 200 * 120 * 3],
        };
        draw_caption(&mut img, "H");
        let s = scale_for(200, 120);
        let (x0, y0) = (4 * s + 3 * s, 4 * s + 3 * s);
        // Top-left of 'H' is ink, its top middle is not.
        assert_eq!(img.pixel(x0 as u32, y0 as u32), [24, 28, 36]);
        assert_ne!(img.pixel((x0 + 2 * s) as u32, y0 as u32), [24, 28, 36]);
        assert_eq!(img.pixel(150, 100), [128, 128, 128]);
        // Tiny and empty images are left alone without panicking.
        let mut tiny = Image {
            width: 3,
            height: 2,
            rgb: vec![0; 18],
        };
        draw_caption(&mut tiny, "a long caption that cannot fit");
        let mut empty = Image {
            width: 0,
            height: 0,
            rgb: Vec::new(),
        };
        draw_caption(&mut empty, "x");
    }

    #[test]
    fn labels_avoid_each_other_and_the_points_and_stay_inside() {
        let mut img = Image {
            width: 400,
            height: 250,
            rgb: vec![128; 400 * 250 * 3],
        };
        let spot = |x, y, text| LabelSpot {
            x,
            y,
            clear: 8.0,
            text,
        };
        // Two points close together and one at the right edge.
        let spots = [
            spot(200.0, 120.0, "poll"),
            spot(200.0, 132.0, "l_ear_base"),
            spot(396.0, 120.0, "edge"),
        ];
        draw_labels(&mut img, &spots, 40);
        let ink = [24, 28, 36];
        let inked: Vec<(u32, u32)> = (0..img.height)
            .flat_map(|y| (0..img.width).map(move |x| (x, y)))
            .filter(|&(x, y)| img.pixel(x, y) == ink)
            .collect();
        assert!(inked.len() > 100);
        // No ink on the points' discs or in the caption band.
        for s in &spots {
            assert!(
                !inked
                    .iter()
                    .any(|&(x, y)| (f64::from(x) - s.x).hypot(f64::from(y) - s.y) < s.clear),
                "{} covered",
                s.text
            );
        }
        assert!(inked.iter().all(|&(_, y)| y >= 40));
        // The edge label went left of its point.
        assert!(
            inked
                .iter()
                .any(|&(x, y)| x > 300 && x < 388 && y > 100 && y < 140)
        );
        // Empty and tiny images are left alone.
        let mut empty = Image {
            width: 0,
            height: 0,
            rgb: Vec::new(),
        };
        draw_labels(&mut empty, &spots, 0);
        assert_eq!(label_scale_for(1000, 625), 2);
        assert_eq!(label_scale_for(1600, 1000), 2);
    }

    #[test]
    fn caption_band_grows_with_lines() {
        assert_eq!(caption_band(1600, 1000, "  "), 0);
        let one = caption_band(1600, 1000, "one line");
        // Scale 3: 9 rows + 2*3 padding + 2*4 margins, in 3 px font pixels.
        assert_eq!(one, 3 * (9 + 6 + 8));
        assert_eq!(caption_band(1600, 1000, "one\ntwo"), one + 3 * LINE_H);
    }
}
