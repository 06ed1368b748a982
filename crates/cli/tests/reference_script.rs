//! `inspect --json` against an independent implementation: `scripts/womd_summary.py`,
//! a standard-library-only Python reader with its own framing, CRC32C and wire-format
//! walk. The two must print identical lines.

use std::path::{Path, PathBuf};
use std::process::Command;

use nashformer_scene::testdata::shared_file;

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn python_available() -> bool {
    let found = Command::new("python3").arg("--version").output().is_ok_and(|o| o.status.success());
    if !found {
        let why = "reference_script: python3 not found";
        if nashformer_scene::testdata::under_ci() {
            panic!("{why}; CI machines have it");
        }
        use std::io::Write;
        let _ = writeln!(std::io::stderr(), "SKIPPED {why}");
    }
    found
}

fn compare(path: &Path) {
    let script = repo().join("scripts/womd_summary.py");
    let reference = Command::new("python3").arg(script).arg(path).output().unwrap();
    assert!(reference.status.success(), "{}", String::from_utf8_lossy(&reference.stderr));
    let ours = Command::new(env!("CARGO_BIN_EXE_nashformer")).arg("inspect").arg("--json").arg(path).output().unwrap();
    assert!(ours.status.success(), "{}", String::from_utf8_lossy(&ours.stderr));
    let (reference, ours) = (String::from_utf8(reference.stdout).unwrap(), String::from_utf8(ours.stdout).unwrap());
    assert!(!ours.is_empty());
    for (r, o) in reference.lines().zip(ours.lines()) {
        assert_eq!(r, o, "{}", path.display());
    }
    assert_eq!(reference.lines().count(), ours.lines().count(), "{}", path.display());
}

#[test]
fn inspect_matches_the_python_reference() {
    if !python_available() {
        return;
    }
    compare(&repo().join("data/fixtures/synthetic_crossing.tfrecord"));
    for file in ["womd/motion_data_one_scenario.tfrecord", "womd/womd_scenario_input.tfrecord"] {
        if let Some(path) = shared_file("reference_script", file) {
            compare(&path);
        }
    }
}
