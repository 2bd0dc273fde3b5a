//! `canter markers` and `canter measurements`: print the capture protocols the operator
//! follows (protocols/markers.csv, protocols/tape.csv) as an aligned table or, with
//! `--json`, as the JSON arrays documented in docs/input-formats.md.

use crate::protocol::{MarkerInfo, TapeInfo};
use std::io::Write;

/// `canter markers` and `canter measurements`.
#[derive(clap::Args, Debug)]
pub struct ProtocolArgs {
    /// Print a JSON array of objects instead of a table.
    #[arg(long)]
    pub json: bool,
}

/// `canter markers`: the 89 markers in capture order, as `order id side landmark role`
/// rows, or with `--json` an array of `{"order", "id", "side", "landmark", "role"}`.
pub fn run_markers(a: &ProtocolArgs, out: &mut dyn Write) -> anyhow::Result<()> {
    let markers = crate::protocol::markers();
    if a.json {
        return json(markers, out);
    }
    let rows = markers.iter().map(|m: &MarkerInfo| {
        vec![
            m.order.to_string(),
            m.id.clone(),
            m.side.clone(),
            m.landmark.clone(),
            m.role.clone(),
        ]
    });
    table(&["order", "id", "side", "landmark", "role"], rows, out)
}

/// `canter measurements`: the 30 tape measurements, as `order id kind instrument
/// definition landmarks` rows, or with `--json` an array of `{"order", "id", "kind",
/// "instrument", "definition", "landmarks": [marker ids]}`.
pub fn run_measurements(a: &ProtocolArgs, out: &mut dyn Write) -> anyhow::Result<()> {
    let tape = crate::protocol::tape();
    if a.json {
        return json(tape, out);
    }
    let rows = tape.iter().map(|t: &TapeInfo| {
        vec![
            t.order.to_string(),
            t.id.clone(),
            t.kind.clone(),
            t.instrument.clone(),
            t.definition.clone(),
            t.landmarks.join(" "),
        ]
    });
    table(
        &[
            "order",
            "id",
            "kind",
            "instrument",
            "definition",
            "landmarks",
        ],
        rows,
        out,
    )
}

fn json<T: serde::Serialize + ?Sized>(items: &T, out: &mut dyn Write) -> anyhow::Result<()> {
    serde_json::to_writer_pretty(&mut *out, items)?;
    writeln!(out)?;
    Ok(())
}

/// Writes `header` and `rows` with each column padded to its widest cell (the first column,
/// a number, right-aligned; the last not padded).
fn table(
    header: &[&str],
    rows: impl Iterator<Item = Vec<String>>,
    out: &mut dyn Write,
) -> anyhow::Result<()> {
    let mut cells = vec![header.iter().map(|h| h.to_string()).collect::<Vec<_>>()];
    cells.extend(rows);
    let mut widths = vec![0; header.len()];
    for row in &cells {
        for (w, c) in widths.iter_mut().zip(row) {
            *w = (*w).max(c.chars().count());
        }
    }
    for row in &cells {
        let mut line = String::new();
        for (i, (c, w)) in row.iter().zip(&widths).enumerate() {
            match i {
                0 => line.push_str(&format!("{c:>w$}")),
                _ if i + 1 == row.len() => line.push_str(&format!("  {c}")),
                _ => line.push_str(&format!("  {c:<w$}")),
            }
        }
        writeln!(out, "{}", line.trim_end())?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn text(f: fn(&ProtocolArgs, &mut dyn Write) -> anyhow::Result<()>, json: bool) -> String {
        let mut out = Vec::new();
        f(&ProtocolArgs { json }, &mut out).unwrap();
        String::from_utf8(out).unwrap()
    }

    #[test]
    fn the_marker_table_is_aligned_with_one_row_per_marker() {
        let t = text(run_markers, false);
        let lines: Vec<&str> = t.lines().collect();
        assert_eq!(lines.len(), 90);
        assert!(lines[0].starts_with("order  id"), "{}", lines[0]);
        assert!(lines[1].starts_with("    1  muzzle  "), "{}", lines[1]);
        // Every row's id starts in the same column as the header's.
        let col = lines[0].find("id").unwrap();
        for l in &lines[1..] {
            assert_ne!(l.as_bytes()[col], b' ', "{l}");
            assert_eq!(l.as_bytes()[col - 1], b' ', "{l}");
        }
        assert!(t.contains("JC atlanto-occipital (with atlas wings)"));
    }

    #[test]
    fn the_measurement_table_lists_landmarks() {
        let t = text(run_measurements, false);
        assert_eq!(t.lines().count(), 31);
        let girth = t.lines().find(|l| l.contains("heart_girth")).unwrap();
        assert!(girth.trim_start().starts_with("11  heart_girth"), "{girth}");
        assert!(girth.ends_with("withers xiphoid"), "{girth}");
    }

    #[test]
    fn json_lists_every_protocol_entry_in_order() {
        let m: Vec<serde_json::Value> = serde_json::from_str(&text(run_markers, true)).unwrap();
        assert_eq!(m.len(), 89);
        assert_eq!(m[0]["id"], "muzzle");
        assert_eq!(m[34]["id"], "l_tuber_coxae");
        assert_eq!(m[2]["side"], "midline");
        let t: Vec<serde_json::Value> =
            serde_json::from_str(&text(run_measurements, true)).unwrap();
        assert_eq!(t.len(), 30);
        assert_eq!(t[10]["id"], "heart_girth");
        assert_eq!(
            t[10]["landmarks"],
            serde_json::json!(["withers", "xiphoid"])
        );
        assert_eq!(t[10]["instrument"], "tape");
    }
}
