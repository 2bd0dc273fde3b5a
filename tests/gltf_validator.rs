//! The committed GLB passes the Khronos glTF-Validator (npm package gltf-validator) with no
//! errors. The validator is installed into target/ on first use (`.ci/run` does it too).

use crate::util::*;
use std::path::{Path, PathBuf};
use std::process::Command;

const VALIDATOR: &str = "gltf-validator@2.0.0-dev.3.10";

/// The validator's directory, installing it with npm when it is not there yet.
pub fn validator_dir() -> PathBuf {
    let dir = root().join("target/gltf-validator");
    npm_package(&dir, VALIDATOR);
    dir
}

/// Runs the validator on `file`; returns its JSON report.
pub fn validate(file: &Path) -> serde_json::Value {
    let dir = validator_dir();
    let script = r#"
const fs = require('fs');
const v = require('gltf-validator');
const bytes = new Uint8Array(fs.readFileSync(process.argv[1]));
v.validateBytes(bytes, { uri: process.argv[1], maxIssues: 200 })
  .then(r => { console.log(JSON.stringify(r)); })
  .catch(e => { console.error(String(e)); process.exit(2); });
"#;
    let o = Command::new("node")
        .arg("-e")
        .arg(script)
        .arg(file)
        .env("NODE_PATH", dir.join("node_modules"))
        .output()
        .expect("node is needed to run the glTF-Validator");
    assert!(o.status.success(), "validator failed: {}", stderr(&o));
    serde_json::from_slice(&o.stdout).expect("validator report")
}

#[test]
fn the_canonical_glb_has_no_validator_errors() {
    let report = validate(&root().join("canonical/horse.glb"));
    let issues = &report["issues"];
    let errors = issues["numErrors"].as_u64().expect("numErrors");
    assert_eq!(
        errors,
        0,
        "validator errors: {}",
        serde_json::to_string_pretty(&issues["messages"]).unwrap_or_default()
    );
    let info = &report["info"];
    assert_eq!(info["version"], "2.0");
    assert!(
        info["totalVertexCount"].as_u64().unwrap_or(0) > 80_000,
        "{info}"
    );
}
