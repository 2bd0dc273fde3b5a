//! The command line as a user meets it: build errors leave the previous artifact intact,
//! render and demo write real pictures.

use crate::util::*;

fn build_with_edit(file: &str, from: &str, to: &str) -> (std::process::Output, Vec<u8>, Vec<u8>) {
    let tmp = tempdir();
    let spec = copy_spec(tmp.path());
    let path = spec.join(file);
    let text = std::fs::read_to_string(&path).expect("read");
    assert!(text.contains(from), "{from}");
    std::fs::write(&path, text.replacen(from, to, 1)).expect("write");
    let out = tmp.path().join("horse.glb");
    let before = b"previous artifact".to_vec();
    std::fs::write(&out, &before).expect("write");
    let o = canter(
        tmp.path(),
        &[
            "canonical",
            "build",
            "--quiet",
            "--spec",
            "spec",
            "--out",
            "horse.glb",
        ],
    );
    let after = std::fs::read(&out).expect("still there");
    (o, before, after)
}

#[test]
fn a_bad_spec_fails_naming_file_line_and_field_and_keeps_the_old_artifact() {
    let cases = [
        (
            "skeleton.toml",
            "parent = \"radius\"",
            "parent = \"radios\"",
            "field `parent`",
        ),
        (
            "skeleton.toml",
            "name = \"patella\"",
            "name = \"tibia\"",
            "duplicate name `tibia`",
        ),
        (
            "muscles.toml",
            "segment = \"tibia\", at = [0.185",
            "segment = \"tibula\", at = [0.185",
            "`tibula` is not a defined bone",
        ),
        (
            "markers.toml",
            "id = \"l_patella\"",
            "id = \"l_knee\"",
            "not in the marker protocol",
        ),
        (
            "creature.toml",
            "cell = 0.018",
            "cell = 0.01.8",
            "field `cell`",
        ),
        // Regression: the rump was in both the hip and croup width rules, so a wide
        // horse's rump was scaled twice.
        (
            "morph.toml",
            "tissues = [\"buttock\"]",
            "tissues = [\"buttock\", \"rump\"]",
            "both scale tissue `l_rump`",
        ),
    ];
    for (file, from, to, expect) in cases {
        let (o, before, after) = build_with_edit(file, from, to);
        assert!(!o.status.success(), "{file}: {to} was accepted");
        assert_eq!(o.status.code(), Some(1));
        let err = stderr(&o);
        assert!(err.contains(file) && err.contains(expect), "{file}: {err}");
        assert!(
            err.lines().any(|l| l.contains(&format!("{file}:"))),
            "no line number: {err}"
        );
        assert_eq!(before, after, "the previous artifact was touched");
        assert!(!err.contains("panicked"), "{err}");
    }
}

#[test]
fn render_writes_a_png_of_each_view_and_rejects_bad_names() {
    let tmp = tempdir();
    let model = root().join("canonical/horse.glb");
    for view in ["side", "front", "top", "three-quarter"] {
        let png = tmp.path().join(format!("{view}.png"));
        let o = canter(
            tmp.path(),
            &[
                "render",
                model.to_str().expect("utf8"),
                "--view",
                view,
                "--layers",
                "skin,markers",
                "--width",
                "320",
                "--height",
                "200",
                "--out",
                png.to_str().expect("utf8"),
            ],
        );
        assert!(o.status.success(), "{}", stderr(&o));
        let bytes = std::fs::read(&png).expect("png");
        assert_eq!(&bytes[1..4], b"PNG");
    }
    let o = canter(
        tmp.path(),
        &[
            "render",
            model.to_str().expect("utf8"),
            "--view",
            "back",
            "--out",
            "x.png",
        ],
    );
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("three-quarter"), "{}", stderr(&o));
    let o = canter(
        tmp.path(),
        &[
            "render",
            model.to_str().expect("utf8"),
            "--layers",
            "skin,hair",
            "--out",
            "x.png",
        ],
    );
    assert!(
        stderr(&o).contains("unknown layer `hair`"),
        "{}",
        stderr(&o)
    );
    let o = canter(tmp.path(), &["render", "missing.glb", "--out", "x.png"]);
    assert!(stderr(&o).contains("missing.glb"), "{}", stderr(&o));
}

#[test]
fn the_demo_loads_the_horse_and_writes_its_renders() {
    let tmp = tempdir();
    let o = canter(
        &root(),
        &["demo", "--out", tmp.path().to_str().expect("utf8")],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let text = stdout(&o);
    assert!(
        text.contains("skin vertices") && text.contains("demo finished"),
        "{text}"
    );
    let pngs = std::fs::read_dir(tmp.path()).expect("dir").count();
    assert!(pngs >= 6, "{pngs} files");
}

#[test]
fn a_file_that_is_not_a_canter_model_is_refused_clearly() {
    let tmp = tempdir();
    std::fs::write(tmp.path().join("junk.glb"), b"glTF not really").expect("write");
    let o = canter(tmp.path(), &["canonical", "info", "junk.glb"]);
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("junk.glb"), "{}", stderr(&o));
}

#[test]
fn render_highlights_the_markers_asked_for_and_names_an_unknown_id() {
    let tmp = tempdir();
    let model = root().join("canonical/horse.glb");
    let model = model.to_str().expect("utf8");
    let render = |extra: &[&str], out: &str| {
        let mut args = vec![
            "render",
            model,
            "--layers",
            "skin,bones",
            "--width",
            "320",
            "--height",
            "200",
            "--out",
            out,
        ];
        args.extend_from_slice(extra);
        canter(tmp.path(), &args)
    };
    let o = render(&[], "plain.png");
    assert!(o.status.success(), "{}", stderr(&o));
    for (view, zoom, out) in [("side", false, "a.png"), ("right", true, "b.png")] {
        let mut extra = vec!["--view", view, "--markers", "poll, l_tmj,withers"];
        if zoom {
            extra.push("--zoom");
        }
        let o = render(&extra, out);
        assert!(o.status.success(), "{}", stderr(&o));
        let bytes = std::fs::read(tmp.path().join(out)).expect("png");
        assert_eq!(&bytes[1..4], b"PNG");
    }
    let plain = std::fs::read(tmp.path().join("plain.png")).expect("png");
    assert_ne!(plain, std::fs::read(tmp.path().join("a.png")).expect("png"));
    let o = render(&["--markers", "poll,l_tuber_coxe"], "bad.png");
    assert_eq!(o.status.code(), Some(1));
    let err = stderr(&o);
    assert!(
        err.contains("`l_tuber_coxe`") && err.contains("did you mean `l_tuber_coxae`"),
        "{err}"
    );
    assert!(!tmp.path().join("bad.png").exists());
    let o = render(&["--markers", " , "], "none.png");
    assert!(stderr(&o).contains("no marker ids"), "{}", stderr(&o));
}
