//! Blender imports canter's GLBs: the stock glTF importer of Blender as a Python module
//! (PyPI's `bpy`, in the virtualenv target/py-bpy that tests/blender/setup.sh makes and
//! `.ci/run` runs) reads the canonical and an animated walk, and tests/blender/import_glb.py
//! reports the meshes, markers and actions it made. Where bpy is not installed the tests say
//! so on stderr and pass.

use crate::util::*;
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;

/// The line prefix under which tests/blender/import_glb.py prints its JSON.
const PREFIX: &str = "CANTER_BLENDER_JSON ";

/// The virtualenv's python when `import bpy` works there, else the reason it does not.
fn bpy_python() -> Result<PathBuf, String> {
    let python = root().join("target/py-bpy/bin/python");
    if !python.exists() {
        return Err(format!("{} does not exist", python.display()));
    }
    let o = Command::new(&python)
        .args(["-c", "import bpy"])
        .output()
        .map_err(|e| format!("cannot run {}: {e}", python.display()))?;
    if o.status.success() {
        Ok(python)
    } else {
        let err = stderr(&o);
        let last = err.lines().rev().find(|l| !l.trim().is_empty());
        Err(last.unwrap_or("import bpy failed").trim().to_string())
    }
}

/// The venv's python, or `None` after printing why the Blender tests skip.
fn python_or_skip() -> Option<PathBuf> {
    match bpy_python() {
        Ok(p) => Some(p),
        Err(reason) => {
            crate::util::missing_tool(&format!(
                "bpy is not installed (run tests/blender/setup.sh): {reason}"
            ));
            None
        }
    }
}

/// Imports `file` into an empty Blender scene (at `fps` frames per second when given) with
/// tests/blender/import_glb.py and returns the JSON it printed.
fn import(python: &Path, file: &Path, fps: Option<f64>) -> Value {
    let mut cmd = Command::new(python);
    cmd.arg(root().join("tests/blender/import_glb.py"))
        .arg(file)
        .current_dir(root());
    if let Some(fps) = fps {
        cmd.args(["--fps", &fps.to_string()]);
    }
    let o = cmd.output().expect("run import_glb.py");
    assert!(
        o.status.success(),
        "Blender could not import {}: {}\n{}",
        file.display(),
        stderr(&o),
        stdout(&o)
    );
    let out = stdout(&o);
    let line = out
        .lines()
        .find_map(|l| l.strip_prefix(PREFIX))
        .unwrap_or_else(|| panic!("no {PREFIX:?} line in the output:\n{out}"));
    serde_json::from_str(line).expect("import_glb.py JSON")
}

/// The imported mesh object named `skin` (or, failing that, the largest whose name holds
/// `skin`).
fn skin_mesh(report: &Value) -> &Value {
    let meshes = report["meshes"].as_array().expect("meshes");
    meshes
        .iter()
        .find(|m| m["name"] == "skin")
        .or_else(|| {
            meshes
                .iter()
                .filter(|m| m["name"].as_str().is_some_and(|n| n.contains("skin")))
                .max_by_key(|m| m["vertices"].as_u64())
        })
        .unwrap_or_else(|| panic!("no skin mesh among {meshes:?}"))
}

/// A short form of the report for failure messages: everything but the name lists.
fn brief(report: &Value) -> String {
    let mut r = report.clone();
    r["markers"]["names"] = Value::Null;
    if let Some(m) = r["meshes"].as_array_mut() {
        m.retain(|m| m["vertices"].as_u64().unwrap_or(0) > 1000);
    }
    r.to_string()
}

/// Reads a canter GLB.
fn read_model(path: &Path) -> canter::model::Canonical {
    canter::glb::read(&std::fs::read(path).expect("read model")).expect("canter GLB")
}

#[test]
fn blender_imports_the_canonical_skin_and_its_markers() {
    let Some(python) = python_or_skip() else {
        return;
    };
    let file = root().join("canonical/horse.glb");
    let model = read_model(&file);
    let report = import(&python, &file, None);
    let skin = skin_mesh(&report);
    assert_eq!(
        skin["polygons"].as_u64(),
        Some(model.skin.mesh.triangles.len() as u64),
        "skin polygons: {}",
        brief(&report)
    );
    assert_eq!(
        skin["vertices"].as_u64(),
        Some(model.skin.mesh.positions.len() as u64),
        "skin vertices: {}",
        brief(&report)
    );
    let names: Vec<&str> = report["markers"]["names"]
        .as_array()
        .expect("marker names")
        .iter()
        .filter_map(Value::as_str)
        .collect();
    let missing: Vec<&str> = model
        .markers
        .iter()
        .map(|m| m.id.as_str())
        .filter(|id| !names.contains(&format!("marker:{id}").as_str()))
        .collect();
    assert!(
        missing.is_empty(),
        "no Blender object marker:<id> for {missing:?}"
    );
    assert_eq!(
        report["markers"]["objects"].as_u64(),
        Some(model.markers.len() as u64),
        "{}",
        brief(&report)
    );
}

#[test]
fn blender_imports_an_animated_walk_with_its_skin_markers_and_action_length() {
    let Some(python) = python_or_skip() else {
        return;
    };
    // `canter animate`'s defaults: 2 strides at 30 fps.
    let walked = walked_pony();
    let (walk, summary) = (&walked.walk, &walked.summary);
    let model = read_model(&walked.morphed);
    let (cycles, fps) = (2.0, 30.0);
    assert_eq!(summary["cycles"].as_f64(), Some(cycles), "{summary}");
    assert_eq!(summary["fps"].as_f64(), Some(fps), "{summary}");
    let frames = summary["frames"].as_f64().expect("frames");
    let stride_s = summary["stride_s"].as_f64().expect("stride_s");

    let report = import(&python, walk, Some(fps));
    let skin = skin_mesh(&report);
    assert_eq!(
        skin["polygons"].as_u64(),
        Some(model.skin.mesh.triangles.len() as u64),
        "skin polygons = the morphed skin's triangles: {}",
        brief(&report)
    );
    // Blender keeps glTF's vertices as they are; an exporter may split some at seams.
    let n = model.skin.mesh.positions.len() as f64;
    let v = skin["vertices"].as_f64().expect("vertices");
    assert!(
        (v - n).abs() <= n * 0.05,
        "skin vertices {v} vs the morphed skin's {n}: {}",
        brief(&report)
    );
    let markers = report["markers"]["count"].as_u64().expect("markers");
    assert!(markers >= 89, "{markers} markers: {}", brief(&report));
    // Each layer is one object to hide, holding that layer's meshes.
    for (group, n) in [
        ("bones", model.bones.len()),
        ("muscles", model.muscles.len()),
        ("tissue", model.tissues.len()),
    ] {
        let g = &report["groups"][group];
        assert_eq!(
            g["meshes"].as_u64(),
            Some(n as u64),
            "{group}: {}",
            report["groups"]
        );
    }
    let actions = report["actions"].as_array().expect("actions");
    assert!(!actions.is_empty(), "no action: {}", brief(&report));
    assert_eq!(report["fps"].as_f64(), Some(fps));
    let longest = report["longest_action_frames"].as_f64().expect("longest");
    let by_frames = frames - 1.0;
    let by_stride = cycles * stride_s * fps;
    assert!(
        (longest - by_frames).abs() <= 1.0 || (longest - by_stride).abs() <= 1.0,
        "the longest action spans {longest} frames, not {by_frames} (frames - 1) nor \
         {by_stride} (cycles x stride x fps): {}",
        brief(&report)
    );
}
