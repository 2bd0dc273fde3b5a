//! The input sheets and protocol listings as a user meets them: `canter markers` and
//! `canter measurements`, and marker and tape sheets read from files (the morph command
//! that will take them does not exist yet, so the library's loaders stand in for it).

use crate::util::*;
use canter::input::{InputError, MarkerSet, TapeSheet, Unit, load_markers, load_tape};
use glam::DVec3;

fn json_array(args: &[&str]) -> Vec<serde_json::Value> {
    let o = canter(&root(), args);
    assert!(o.status.success(), "{}", stderr(&o));
    serde_json::from_str(&stdout(&o)).expect("a JSON array")
}

#[test]
fn markers_json_lists_the_89_markers_in_capture_order() {
    let got = json_array(&["markers", "--json"]);
    assert_eq!(got.len(), 89);
    for (i, (g, want)) in got.iter().zip(canter::protocol::markers()).enumerate() {
        assert_eq!(g["order"], i + 1);
        assert_eq!(g["id"], want.id.as_str());
        assert_eq!(g["side"], want.side.as_str());
        assert_eq!(g["landmark"], want.landmark.as_str());
        assert_eq!(g["role"], want.role.as_str());
    }
    assert_eq!(got[34]["id"], "l_tuber_coxae");
}

#[test]
fn measurements_json_lists_the_30_measurements_in_order() {
    let got = json_array(&["measurements", "--json"]);
    assert_eq!(got.len(), 30);
    for (i, (g, want)) in got.iter().zip(canter::protocol::tape()).enumerate() {
        assert_eq!(g["order"], i + 1);
        assert_eq!(g["id"], want.id.as_str());
        assert_eq!(g["kind"], want.kind.as_str());
        assert_eq!(g["instrument"], want.instrument.as_str());
        assert_eq!(g["definition"], want.definition.as_str());
        assert_eq!(g["landmarks"], serde_json::json!(want.landmarks));
    }
}

#[test]
fn the_tables_have_a_header_and_one_row_per_entry() {
    for (cmd, rows, header) in [
        ("markers", 89, "order  id"),
        ("measurements", 30, "order  id"),
    ] {
        let o = canter(&root(), &[cmd]);
        assert!(o.status.success(), "{}", stderr(&o));
        let out = stdout(&o);
        assert_eq!(out.lines().count(), rows + 1, "{cmd}");
        assert!(out.starts_with(header), "{cmd}: {out}");
    }
}

#[test]
fn the_canonical_marker_sheet_loads_with_every_marker_taken() {
    let tmp = tempdir();
    for unit in ["mm", "in"] {
        let file = tmp.path().join(format!("canonical-{unit}.csv"));
        let o = canter(
            tmp.path(),
            &[
                "canonical",
                "markers",
                root()
                    .join("canonical/horse.glb")
                    .to_str()
                    .expect("utf-8 path"),
                "--unit",
                unit,
                "--out",
                file.to_str().expect("utf-8 path"),
            ],
        );
        assert!(o.status.success(), "{}", stderr(&o));
        let m = load_markers(&file).expect("the canonical sheet parses");
        assert_eq!(m.taken(), 89, "{unit}");
        m.require(&["withers", "poll", "l_tuber_coxae"])
            .expect("taken");
        // The withers stand about 1.5-1.7 m above the ground in the world frame.
        let w = m.get("withers").expect("withers");
        assert!((1.2..2.0).contains(&w.y), "{unit}: {w}");
    }
}

#[test]
fn sheets_written_by_canter_load_back_from_files() {
    let tmp = tempdir();
    let mut m = MarkerSet::new();
    m.set("withers", Some(DVec3::new(0.1, 1.62, 0.4)))
        .expect("id");
    m.set("r_tuber_coxae", Some(DVec3::new(-0.25, 1.5, -0.4)))
        .expect("id");
    let path = tmp.path().join("markers.csv");
    std::fs::write(&path, m.to_csv(Unit::Cm)).expect("write");
    let back = load_markers(&path).expect("parses");
    assert_eq!(back.taken(), 2);
    assert!((back.get("withers").expect("taken") - DVec3::new(0.1, 1.62, 0.4)).length() < 1e-12);

    let mut t = TapeSheet::new();
    t.set("withers_height", Some(1.02)).expect("id");
    t.set("heart_girth", Some(1.35)).expect("id");
    let path = tmp.path().join("tape.csv");
    std::fs::write(&path, t.to_csv(Unit::In)).expect("write");
    let back = load_tape(&path).expect("parses");
    assert!((back.get("heart_girth").expect("taken") - 1.35).abs() < 1e-12);
    assert_eq!(back.taken(), 2);
}

#[test]
fn a_bad_sheet_on_disk_is_named_by_its_path_line_and_column() {
    let tmp = tempdir();
    let path = tmp.path().join("pony.csv");
    std::fs::write(
        &path,
        "# Bramble, 14 Dec\r\nid,value,unit\r\nwithers_height,102,cm\r\nheart_girth,135,m\r\n",
    )
    .expect("write");
    let e = load_tape(&path).expect_err("135 m is a slip");
    assert_eq!(
        e.to_string(),
        format!(
            "{}:4:2: field `value`: 135 m is outside 0.8-2.8 m for heart_girth; did you mean cm?",
            path.display()
        )
    );
    let e = load_markers(&tmp.path().join("absent.csv")).expect_err("no file");
    assert!(matches!(e, InputError::Read { .. }), "{e}");
}

#[test]
fn the_examples_in_the_input_formats_doc_parse() {
    let doc = std::fs::read_to_string(root().join("docs/input-formats.md")).expect("doc");
    let blocks: Vec<&str> = doc
        .split("```csv\n")
        .skip(1)
        .filter_map(|b| b.split("```").next())
        .collect();
    assert_eq!(blocks.len(), 2);
    let m = canter::input::parse_markers(blocks[0], "doc".as_ref()).expect("marker example");
    assert_eq!(m.taken(), 4);
    assert_eq!(m.get("poll"), None);
    let t = canter::input::parse_tape(blocks[1], "doc".as_ref()).expect("tape example");
    assert_eq!(t.taken(), 5);
    assert_eq!(t.get("withers_height"), Some(1.02));
}
