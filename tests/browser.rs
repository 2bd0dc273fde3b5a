//! three.js opens canter's GLBs in a real browser: headless Chromium (Debian's package, which
//! `.ci/run` installs) loads the canonical, a morph and a walk through three.js's GLTFLoader
//! (npm `three`, installed into target/threejs on first use), from a small HTTP server in
//! this test. tests/browser/view.js reports the meshes, the skin's counts, the clip and any
//! page error, and renders each file at four times of its clip from both sides: once with the
//! file's materials (screenshots, written to target/browser/) and once with every layer in a
//! flat colour of its own, whose pixels tell how much of the bones, muscles and tissue a
//! viewer sees through the skin, and once more with the `bones`, `muscles` and `tissue`
//! nodes hidden, as a user hides a layer.

use crate::util::*;
use base64::Engine;
use serde_json::Value;
use std::io::{BufRead, BufReader, Write};
use std::net::TcpListener;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const THREE: &str = "three@0.187.0";

/// The fractions of a clip at which the page renders.
const AT: [f64; 4] = [0.1, 0.25, 0.4, 0.7];

/// three.js's package directory, installing it with npm when it is not there yet.
fn three_dir() -> PathBuf {
    npm_package(&root().join("target/threejs"), THREE)
}

/// The Chromium binary, or `None` after saying why the browser tests skip.
fn chromium() -> Option<PathBuf> {
    for name in ["chromium", "chromium-browser"] {
        let found = Command::new(name)
            .arg("--version")
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .status()
            .is_ok_and(|s| s.success());
        if found {
            return Some(PathBuf::from(name));
        }
    }
    missing_tool("chromium is not installed (apt-get install chromium); the browser tests need it");
    None
}

/// Serves `/view.html` and `/view.js` from tests/browser, `/three/…` from three's package
/// and `/files/…` from `files`, on a free port of 127.0.0.1, until the test ends.
fn serve(files: &Path) -> u16 {
    let listener = TcpListener::bind("127.0.0.1:0").expect("bind");
    let port = listener.local_addr().expect("addr").port();
    let page = root().join("tests/browser");
    let three = three_dir();
    let files = files.to_path_buf();
    std::thread::spawn(move || {
        for stream in listener.incoming().flatten() {
            let (page, three, files) = (page.clone(), three.clone(), files.clone());
            std::thread::spawn(move || {
                let mut stream = stream;
                let mut line = String::new();
                if BufReader::new(&stream).read_line(&mut line).is_err() {
                    return;
                }
                let path = line.split_whitespace().nth(1).unwrap_or("/");
                let path = path.split('?').next().unwrap_or("/");
                let file = if path.contains("..") {
                    None
                } else if let Some(rest) = path.strip_prefix("/three/") {
                    Some(three.join(rest))
                } else if let Some(rest) = path.strip_prefix("/files/") {
                    Some(files.join(rest))
                } else {
                    Some(page.join(path.trim_start_matches('/')))
                };
                let body = file.as_ref().and_then(|f| std::fs::read(f).ok());
                let kind = match file
                    .as_ref()
                    .and_then(|f| f.extension())
                    .and_then(|e| e.to_str())
                {
                    Some("html") => "text/html",
                    Some("js") => "text/javascript",
                    Some("glb") => "model/gltf-binary",
                    _ => "application/octet-stream",
                };
                let _ = match body {
                    Some(b) => write!(
                        stream,
                        "HTTP/1.1 200 OK\r\nContent-Type: {kind}\r\nContent-Length: {}\r\nConnection: close\r\n\r\n",
                        b.len()
                    )
                    .and_then(|_| stream.write_all(&b)),
                    None => write!(
                        stream,
                        "HTTP/1.1 404 Not Found\r\nContent-Length: 0\r\nConnection: close\r\n\r\n"
                    ),
                };
            });
        }
    });
    port
}

/// Opens `name` (a file in the served directory) in headless Chromium and returns the
/// page's report.
fn view(browser: &Path, port: u16, profile: &Path, name: &str) -> Value {
    let at: Vec<String> = AT.iter().map(|f| f.to_string()).collect();
    let url = format!(
        "http://127.0.0.1:{port}/view.html?file=/files/{name}&at={}",
        at.join(",")
    );
    let mut child = Command::new(browser)
        .args([
            "--headless",
            "--no-sandbox",
            "--enable-unsafe-swiftshader",
            "--use-angle=swiftshader",
            "--virtual-time-budget=600000",
            "--dump-dom",
        ])
        .arg(format!("--user-data-dir={}", profile.display()))
        .arg(&url)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("start chromium");
    // The page (half a megabyte of screenshots) is read while Chromium writes it.
    let mut pipe = child.stdout.take().expect("stdout");
    let reader = std::thread::spawn(move || {
        let mut v = Vec::new();
        let _ = std::io::Read::read_to_end(&mut pipe, &mut v);
        v
    });
    let start = Instant::now();
    while child.try_wait().expect("chromium").is_none() {
        if start.elapsed() > Duration::from_secs(300) {
            let _ = child.kill();
            panic!("chromium did not finish {url} in 300 s");
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    let bytes = reader.join().expect("stdout reader");
    let dom = String::from_utf8_lossy(&bytes);
    let json = dom
        .split_once("<pre id=\"result\">")
        .and_then(|(_, r)| r.split_once("</pre>"))
        .map(|(j, _)| {
            j.replace("&lt;", "<")
                .replace("&gt;", ">")
                .replace("&amp;", "&")
        })
        .unwrap_or_else(|| {
            panic!(
                "no report in the page of {url}:\n{}",
                &dom[..dom.len().min(2000)]
            )
        });
    serde_json::from_str(&json).expect("the page's JSON")
}

/// Writes the page's screenshots of `name` to target/browser and returns, per rendered
/// view, the pixels of each layer.
fn shots_and_counts(report: &Value, name: &str) -> Vec<(String, Value)> {
    let dir = root().join("target/browser");
    std::fs::create_dir_all(&dir).expect("mkdir target/browser");
    let stem = name.trim_end_matches(".glb");
    let mut out = Vec::new();
    for frame in report["frames"].as_array().expect("frames") {
        let f = frame["fraction"].as_f64().expect("fraction");
        for side in ["left", "right"] {
            let v = &frame["views"][side];
            for (kind, key) in [("", "shot"), ("-layers", "flat")] {
                let data = v[key].as_str().expect("a data URL");
                let png = base64::engine::general_purpose::STANDARD
                    .decode(data.trim_start_matches("data:image/png;base64,"))
                    .expect("base64 PNG");
                let file = dir.join(format!(
                    "{stem}-{:02}-{side}{kind}.png",
                    (f * 100.0).round()
                ));
                std::fs::write(file, png).expect("write screenshot");
            }
            out.push((
                format!("{stem} at {f} from the {side}"),
                v["counts"].clone(),
            ));
        }
    }
    out
}

/// Pixels of bones, muscles and tissue in a view's flat-colour render.
fn components(counts: &Value) -> u64 {
    ["bone", "muscle", "tissue"]
        .iter()
        .map(|k| counts[k].as_u64().unwrap_or(0))
        .sum()
}

/// Checks what every file shows: no page error, the skin and every layer's meshes, the horse
/// in the frame, and at most `limit` component pixels in any view.
fn check_file(report: &Value, model: &canter::model::Canonical, name: &str, limit: u64) {
    assert_eq!(
        report["errors"],
        serde_json::json!([]),
        "{name}: page errors"
    );
    let skin = &report["skin"];
    assert_eq!(
        skin["vertices"].as_u64(),
        Some(model.skin.mesh.positions.len() as u64),
        "{name}: {skin}"
    );
    let layers = &report["layers"];
    for (layer, n) in [
        ("skin", 1),
        ("bone", model.bones.len()),
        ("muscle", model.muscles.len()),
        ("tissue", model.tissues.len()),
    ] {
        assert_eq!(layers[layer].as_u64(), Some(n as u64), "{name}: {layers}");
    }
    // Each layer is one node, holding that layer's meshes and no other's.
    let groups = &report["groups"];
    for (group, layer, n) in [
        ("bones", "bone", model.bones.len()),
        ("muscles", "muscle", model.muscles.len()),
        ("tissue", "tissue", model.tissues.len()),
    ] {
        let mut want = serde_json::Map::new();
        want.insert(layer.into(), n.into());
        assert_eq!(groups[group], Value::Object(want), "{name}: {groups}");
    }
    assert_eq!(groups["markers"], serde_json::json!({}), "{name}: {groups}");
    // Hidden by those nodes, the components leave the horse's whole outline to the skin.
    for frame in report["frames"].as_array().expect("frames") {
        for side in ["left", "right"] {
            let hidden = &frame["views"][side]["hidden"];
            assert_eq!(components(hidden), 0, "{name} {side}: {hidden}");
            let shown = &frame["views"][side]["counts"];
            assert!(
                hidden["skin"].as_u64() >= shown["skin"].as_u64(),
                "{name} {side}: {hidden} against {shown}"
            );
        }
    }
    for (view, counts) in shots_and_counts(report, name) {
        let seen = components(&counts);
        eprintln!(
            "{view}: skin {} px, components {seen} px {counts}",
            counts["skin"]
        );
        assert!(
            counts["skin"].as_u64().unwrap_or(0) > 5_000,
            "{view}: the horse is not in the frame: {counts}"
        );
        assert!(
            seen <= limit,
            "{view}: {seen} pixels of components show: {counts}"
        );
    }
}

#[test]
fn three_js_loads_the_canonical_a_morph_and_a_walk_and_plays_the_walk() {
    let Some(browser) = chromium() else { return };
    let tmp = tempdir();
    let d = tmp.path();
    let walked = walked_pony();
    let (morphed, summary) = (&walked.morphed, &walked.summary);
    std::fs::copy(&walked.walk, d.join("walk.glb")).expect("copy");
    std::fs::copy(root().join("canonical/horse.glb"), d.join("horse.glb")).expect("copy");
    std::fs::copy(morphed, d.join("morphed.glb")).expect("copy");
    let port = serve(d);
    let profile = d.join("chromium-profile");

    // The limits on component pixels are what shows today: the canonical none (6, a fleck
    // at the elbow, before its skin was pushed out over its components); this morph none
    // (17 before); its walk at most a fleck (up to 5 before the muscles gave way where the
    // skin is concave over their faces; 30 before the tissue gave way to the skin where
    // the stifle swings into the belly; 64 before the skin was pushed out over the points
    // of the components that it dips into and the file kept the skin's exact place near
    // them; 276 before the walk's skin was pushed out over the components' vertices).
    // docs/animation.md says what is left.
    let canonical_report = view(&browser, port, &profile, "horse.glb");
    check_file(&canonical_report, canonical(), "horse.glb", 0);
    assert_eq!(canonical_report["animations"], serde_json::json!([]));

    let model = canter::glb::read(&std::fs::read(morphed).expect("morphed")).expect("model");
    let morph_report = view(&browser, port, &profile, "morphed.glb");
    // The morph's components settle inside its skin, bones' faces included: nothing shows
    // (its ribs did, up to 17 pixels, where their flat faces spanned the skin's groove).
    check_file(&morph_report, &model, "morphed.glb", 0);

    let walk = view(&browser, port, &profile, "walk.glb");
    check_file(&walk, &model, "walk.glb", 1);
    // The clip three.js plays is the walk canter wrote: its name and length, the skin
    // skinned with one morph target per frame of a stride.
    let clips = walk["animations"].as_array().expect("animations");
    assert_eq!(clips.len(), 1, "{clips:?}");
    assert_eq!(clips[0]["name"], "walk");
    let frames = summary["frames"].as_f64().expect("frames");
    let fps = summary["fps"].as_f64().expect("fps");
    let duration = clips[0]["duration"].as_f64().expect("duration");
    assert!(
        (duration - (frames - 1.0) / fps).abs() < 1e-3,
        "three.js plays {duration} s for {frames} frames at {fps} fps"
    );
    assert_eq!(walk["skin"]["skinned"], true);
    assert_eq!(
        walk["skin"]["morph_targets"].as_u64(),
        summary["frames_per_stride"].as_u64()
    );
}
