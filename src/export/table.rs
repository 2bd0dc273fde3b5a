//! CSV tables for biomechanics tools: the markers and the joint centres of a model.
//!
//! One file holds both, one row each, markers first in protocol order, then one joint row
//! per segment in hierarchy order (parents before children):
//!
//! | column | marker row | joint row |
//! |---|---|---|
//! | `kind` | `marker` | `joint` |
//! | `name` | protocol id | segment name |
//! | `parent` | empty | parent segment name, empty at the root |
//! | `x_m`, `y_m`, `z_m` | marker position | joint centre: the origin of the segment's frame |
//! | `anchor` | `bone`, `muscle` or `tissue`: what the marker's skin vertex is anchored to | empty |
//! | `anchor_name` | the bone (segment), muscle or tissue name | empty |
//! | `segment` | the segment the marker moves with (a bone's, a tissue's), empty on a muscle, which spans segments | the segment itself |
//!
//! Coordinates are metres in the glTF world frame (+Y up, +Z toward the head, +X the
//! horse's left), rest pose, written in full (shortest round-trip) precision.

use crate::model::{Anchor, Canonical};

/// The columns, in order.
pub const COLUMNS: [&str; 9] = [
    "kind",
    "name",
    "parent",
    "x_m",
    "y_m",
    "z_m",
    "anchor",
    "anchor_name",
    "segment",
];

/// One row of the table: a marker or a joint centre (see the module documentation).
#[derive(Clone, Debug, PartialEq)]
pub struct TableRow {
    /// `marker` or `joint`.
    pub kind: &'static str,
    /// Marker id or segment name.
    pub name: String,
    /// Parent segment of a joint; empty for markers and the root.
    pub parent: String,
    /// Position, metres, world frame.
    pub position: glam::DVec3,
    /// What a marker is anchored to (`bone`, `muscle`, `tissue`); empty for joints.
    pub anchor: &'static str,
    /// Name of the component a marker is anchored to; empty for joints.
    pub anchor_name: String,
    /// The segment the point moves with; empty for a marker on a muscle.
    pub segment: String,
}

/// The rows of the table: the model's markers in order, then one joint per segment.
pub fn rows(model: &Canonical) -> Vec<TableRow> {
    let segment_name = |i: usize| {
        model
            .segments
            .get(i)
            .map(|s| s.name.clone())
            .unwrap_or_default()
    };
    let mut rows = Vec::with_capacity(model.markers.len() + model.segments.len());
    for m in &model.markers {
        let (anchor, anchor_name, segment) = match m.anchor {
            Anchor::Bone { segment, .. } => ("bone", segment_name(segment), segment_name(segment)),
            Anchor::Muscle { muscle, .. } => (
                "muscle",
                model
                    .muscles
                    .get(muscle)
                    .map(|x| x.name.clone())
                    .unwrap_or_default(),
                String::new(),
            ),
            Anchor::Tissue { tissue, .. } => {
                let t = model.tissues.get(tissue);
                (
                    "tissue",
                    t.map(|t| t.name.clone()).unwrap_or_default(),
                    t.map(|t| segment_name(t.segment)).unwrap_or_default(),
                )
            }
        };
        rows.push(TableRow {
            kind: "marker",
            name: m.id.clone(),
            parent: String::new(),
            position: m.position,
            anchor,
            anchor_name,
            segment,
        });
    }
    for s in &model.segments {
        rows.push(TableRow {
            kind: "joint",
            name: s.name.clone(),
            parent: s.parent.map(segment_name).unwrap_or_default(),
            position: s.world_from_segment.translation,
            anchor: "",
            anchor_name: String::new(),
            segment: s.name.clone(),
        });
    }
    rows
}

/// The table of markers and joint centres as CSV bytes (header [`COLUMNS`], LF line
/// ends), for biomechanics tools that want the model's points without reading glTF.
pub fn write_csv(model: &Canonical) -> Result<Vec<u8>, csv::Error> {
    let mut w = csv::WriterBuilder::new()
        .terminator(csv::Terminator::Any(b'\n'))
        .from_writer(Vec::new());
    w.write_record(COLUMNS)?;
    for r in rows(model) {
        let [x, y, z] = r.position.to_array().map(|c| c.to_string());
        w.write_record([
            r.kind,
            &r.name,
            &r.parent,
            &x,
            &y,
            &z,
            r.anchor,
            &r.anchor_name,
            &r.segment,
        ])?;
    }
    w.into_inner().map_err(|e| e.into_error().into())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn markers_then_joints_with_parents_and_anchors() {
        let m = crate::export::obj::tests::tiny();
        let bytes = write_csv(&m).unwrap();
        let mut r = csv::Reader::from_reader(bytes.as_slice());
        assert_eq!(r.headers().unwrap().iter().collect::<Vec<_>>(), COLUMNS);
        let recs: Vec<csv::StringRecord> = r.records().map(|x| x.unwrap()).collect();
        let cols = |i: usize| recs[i].iter().collect::<Vec<_>>();
        assert_eq!(
            cols(0),
            ["marker", "withers", "", "-1", "2", "-1", "bone", "l6", "l6"]
        );
        assert_eq!(
            cols(1),
            [
                "marker",
                "l_tuber_coxae",
                "",
                "-1",
                "0",
                "1",
                "tissue",
                "l_rump",
                "l_femur"
            ]
        );
        assert_eq!(cols(2), ["joint", "l6", "", "0", "1", "0", "", "", "l6"]);
        assert_eq!(
            cols(3),
            ["joint", "l_femur", "l6", "0", "1", "0.5", "", "", "l_femur"]
        );
        assert_eq!(recs.len(), 4);
    }

    #[test]
    fn coordinates_round_trip_exactly() {
        let mut m = crate::export::obj::tests::tiny();
        m.markers[0].position = glam::DVec3::new(0.1 + 0.2, -1e-9, 1.0 / 3.0);
        let bytes = write_csv(&m).unwrap();
        let mut r = csv::Reader::from_reader(bytes.as_slice());
        let rec = r.records().next().unwrap().unwrap();
        let p: Vec<f64> = (3..6).map(|i| rec[i].parse().unwrap()).collect();
        assert_eq!(p, m.markers[0].position.to_array());
    }
}
