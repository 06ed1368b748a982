//! The project's own fixture file, `data/fixtures/synthetic_crossing.tfrecord`, is the
//! writer's output for `synthetic_crossing(0..3)`; regenerate it with
//! `NASHFORMER_UPDATE_FIXTURES=1 cargo test -p nashformer-scene --test fixture`.

use std::path::Path;

use nashformer_scene::testdata::synthetic_crossing;
use nashformer_scene::{read_scenarios, write_scenarios};

#[test]
fn fixture_matches_the_writer_and_reads_back() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../data/fixtures/synthetic_crossing.tfrecord");
    let scenes: Vec<_> = (0..3).map(synthetic_crossing).collect();
    if std::env::var("NASHFORMER_UPDATE_FIXTURES").is_ok_and(|v| v == "1") {
        write_scenarios(&path, &scenes).unwrap();
    }
    let dir = tempfile::tempdir().unwrap();
    let fresh = dir.path().join("fresh.tfrecord");
    assert_eq!(write_scenarios(&fresh, &scenes).unwrap(), 3);
    let committed = std::fs::read(&path).expect("fixture file exists (see the module doc to regenerate it)");
    assert!(std::fs::read(&fresh).unwrap() == committed, "writer output differs from the committed fixture");
    assert_eq!(read_scenarios(&path).unwrap(), scenes);
}
