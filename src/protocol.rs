//! The capture protocols canter speaks with the operator: the 89 marker landmarks in
//! walk-around order (protocols/markers.csv) and the 30 tape measurements
//! (protocols/tape.csv), compiled into the binary so every stage uses the same ids.

use std::sync::OnceLock;

/// One landmark of the marker protocol.
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize)]
pub struct MarkerInfo {
    /// 1-based capture order.
    pub order: usize,
    /// Stable id, e.g. `l_tuber_coxae`.
    pub id: String,
    /// `midline`, `left` or `right`.
    pub side: String,
    /// What to palpate.
    pub landmark: String,
    /// What the model uses it for (joint centre, axis...), may be empty.
    pub role: String,
}

/// One measurement of the tape protocol.
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize)]
pub struct TapeInfo {
    /// 1-based order.
    pub order: usize,
    /// Stable id, e.g. `heart_girth`.
    pub id: String,
    /// height, length, girth or width.
    pub kind: String,
    /// stick, tape or calipers.
    pub instrument: String,
    /// How to take it.
    pub definition: String,
    /// Marker ids of the landmarks it runs between.
    pub landmarks: Vec<String>,
}

const MARKERS_CSV: &str = include_str!("../protocols/markers.csv");
const TAPE_CSV: &str = include_str!("../protocols/tape.csv");

/// Splits one CSV line with double-quoted fields (the protocol files' dialect).
fn fields(line: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut cur = String::new();
    let mut quoted = false;
    let mut chars = line.chars().peekable();
    while let Some(c) = chars.next() {
        match c {
            '"' if quoted && chars.peek() == Some(&'"') => {
                cur.push('"');
                chars.next();
            }
            '"' => quoted = !quoted,
            ',' if !quoted => out.push(std::mem::take(&mut cur)),
            _ => cur.push(c),
        }
    }
    out.push(cur);
    out
}

/// The data rows of a protocol CSV, each as its fields (missing ones empty).
fn rows(csv: &str) -> impl Iterator<Item = impl Fn(usize) -> String> + '_ {
    csv.lines()
        .skip(1)
        .filter(|l| !l.trim().is_empty())
        .map(|l| {
            let f = fields(l);
            move |i: usize| f.get(i).cloned().unwrap_or_default()
        })
}

/// The marker protocol, in capture order.
pub fn markers() -> &'static [MarkerInfo] {
    static M: OnceLock<Vec<MarkerInfo>> = OnceLock::new();
    M.get_or_init(|| {
        rows(MARKERS_CSV)
            .map(|get| MarkerInfo {
                order: get(0).parse().unwrap_or(0),
                id: get(1),
                side: get(2),
                landmark: get(3),
                role: get(4),
            })
            .collect()
    })
}

/// The tape protocol, in order.
pub fn tape() -> &'static [TapeInfo] {
    static T: OnceLock<Vec<TapeInfo>> = OnceLock::new();
    T.get_or_init(|| {
        rows(TAPE_CSV)
            .map(|get| TapeInfo {
                order: get(0).parse().unwrap_or(0),
                id: get(1),
                kind: get(2),
                instrument: get(3),
                definition: get(4),
                landmarks: get(5).split(';').map(str::to_string).collect(),
            })
            .collect()
    })
}

/// Whether marker `id` is a landmark of the head ahead of the poll (muzzle to jaw and
/// ears, either side): what a head length scales about the poll, and what a turned head
/// carries.
pub fn on_head(id: &str) -> bool {
    const HEAD: [&str; 9] = [
        "muzzle",
        "nasion",
        "nostril",
        "facial_crest",
        "supraorbital",
        "lateral_canthus",
        "tmj",
        "ear_base",
        "mandible_angle",
    ];
    let bare = id
        .strip_prefix("l_")
        .or_else(|| id.strip_prefix("r_"))
        .unwrap_or(id);
    HEAD.contains(&bare)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_protocols_have_89_markers_and_30_measurements_in_order() {
        let m = markers();
        assert_eq!(m.len(), 89);
        assert!(m.iter().enumerate().all(|(i, x)| x.order == i + 1));
        assert_eq!(m[34].id, "l_tuber_coxae");
        assert_eq!(m[2].role, "JC atlanto-occipital (with atlas wings)");
        let t = tape();
        assert_eq!(t.len(), 30);
        assert_eq!(t[10].id, "heart_girth");
        assert_eq!(t[10].landmarks, vec!["withers", "xiphoid"]);
        // Every head landmark is a marker id; the poll is not one of them.
        assert_eq!(m.iter().filter(|k| on_head(&k.id)).count(), 16);
        assert!(!on_head("poll") && on_head("l_tmj") && on_head("muzzle"));
        // Every tape landmark is a marker id.
        for x in t {
            for l in &x.landmarks {
                assert!(m.iter().any(|k| &k.id == l), "{l}");
            }
        }
    }
}
