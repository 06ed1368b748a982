//! The reader's fault suite: truncation at every record boundary and inside records, every
//! single-bit flip of a record's framing, non-finite values in scenario states and map
//! points, a huge length field with bounded memory, an unreadable file. Each gives an
//! error naming the file, the record and its byte offset (or reads cleanly), never a
//! panic; `skip_corrupt` recovers the records around the damage.

use std::path::{Path, PathBuf};

use nashformer_scene::testdata::synthetic_crossing;
use nashformer_scene::tfrecord::{masked_crc32c, RecordReader};
use nashformer_scene::{encode_scenario, write_payloads, Error, MapFeatureKind, ReadOptions, Scenario, ScenarioReader};

fn fixture() -> Vec<u8> {
    std::fs::read(Path::new(env!("CARGO_MANIFEST_DIR")).join("../../data/fixtures/synthetic_crossing.tfrecord"))
        .unwrap()
}

/// Byte offsets of every record in a well-formed file.
fn record_offsets(bytes: &[u8]) -> Vec<usize> {
    let mut offsets = Vec::new();
    let mut pos = 0;
    while pos < bytes.len() {
        offsets.push(pos);
        pos += 16 + u64::from_le_bytes(bytes[pos..pos + 8].try_into().unwrap()) as usize;
    }
    offsets
}

fn read_all(path: &Path, skip_corrupt: bool) -> (Vec<Result<Scenario, Error>>, u64) {
    let mut reader = ScenarioReader::open(path, ReadOptions { skip_corrupt, ..Default::default() }).unwrap();
    let results: Vec<_> = reader.by_ref().collect();
    (results, reader.n_skipped())
}

fn write(dir: &Path, name: &str, bytes: &[u8]) -> PathBuf {
    let path = dir.join(name);
    std::fs::write(&path, bytes).unwrap();
    path
}

fn assert_names(err: &Error, path: &Path, record: usize, offset: usize) {
    let want = format!("{}: record {record} at byte offset {offset}", path.display());
    assert!(err.to_string().contains(&want), "{err} lacks {want:?}");
}

#[test]
fn truncation_at_every_boundary_and_inside_every_record() {
    let original = fixture();
    let offsets = record_offsets(&original);
    let dir = tempfile::tempdir().unwrap();
    let (clean, _) = read_all(&write(dir.path(), "clean.tfrecord", &original), false);
    let ids: Vec<String> = clean.iter().map(|r| r.as_ref().unwrap().id.clone()).collect();
    let mut cuts_tried = 0;
    for (r, &start) in offsets.iter().enumerate() {
        // A cut at a boundary is a shorter, valid file.
        let path = write(dir.path(), "at_boundary.tfrecord", &original[..start]);
        let (results, _) = read_all(&path, false);
        assert_eq!(results.iter().map(|x| x.as_ref().unwrap().id.clone()).collect::<Vec<_>>(), ids[..r]);
        let end = offsets.get(r + 1).copied().unwrap_or(original.len());
        // Inside: every byte of the 12-byte header and the 4-byte footer, every 97th of the payload.
        let inside = (start + 1..start + 12).chain((end - 4..end).rev()).chain((start + 12..end - 4).step_by(97));
        for cut in inside {
            cuts_tried += 1;
            let path = write(dir.path(), "inside.tfrecord", &original[..cut]);
            let (results, _) = read_all(&path, false);
            assert_eq!(results.len(), r + 1, "cut at {cut}");
            let err = results[r].as_ref().unwrap_err();
            assert!(matches!(err, Error::Truncated { .. }), "cut at {cut}: {err}");
            assert_names(err, &path, r, start);
            let (results, skipped) = read_all(&path, true);
            assert_eq!((results.len(), skipped), (r, 1), "cut at {cut}");
        }
    }
    assert!(cuts_tried > 1000, "{cuts_tried} cuts");
}

#[test]
fn every_framing_bit_flip_is_a_named_crc_error() {
    let original = fixture();
    let offsets = record_offsets(&original);
    let dir = tempfile::tempdir().unwrap();
    let start = offsets[1];
    let end = offsets[2];
    // Every bit of the length and its CRC, every bit of the payload CRC, every 1009th payload bit.
    let bits = (start * 8..(start + 12) * 8)
        .chain((end - 4) * 8..end * 8)
        .chain(((start + 12) * 8..(end - 4) * 8).step_by(1009));
    let mut flips = 0;
    for bit in bits {
        flips += 1;
        let mut bytes = original.clone();
        bytes[bit / 8] ^= 1 << (bit % 8);
        let path = write(dir.path(), "flip.tfrecord", &bytes);
        let (results, _) = read_all(&path, false);
        let err = results[1].as_ref().unwrap_err();
        let want = if bit < (start + 12) * 8 { "length" } else { "payload" };
        assert!(matches!(err, Error::CrcMismatch { what, .. } if *what == want), "bit {bit}: {err}");
        assert_names(err, &path, 1, start);
        let (results, skipped) = read_all(&path, true);
        assert_eq!((results.len(), skipped), (offsets.len() - 1, 1), "bit {bit}");
        assert!(results.iter().all(Result::is_ok));
    }
    assert!(flips > 200, "{flips} flips");
}

#[test]
fn a_huge_length_is_rejected_with_bounded_memory() {
    let mut bytes = fixture();
    let dir = tempfile::tempdir().unwrap();
    for len in [1u64 << 60, 1 << 40, 1 << 31, u64::MAX] {
        let header = len.to_le_bytes();
        bytes[..8].copy_from_slice(&header);
        bytes[8..12].copy_from_slice(&masked_crc32c(&header).to_le_bytes());
        let path = write(dir.path(), "huge.tfrecord", &bytes);
        let (results, _) = read_all(&path, false);
        let err = results[0].as_ref().unwrap_err();
        assert!(matches!(err, Error::RecordTooLong { .. } | Error::Truncated { .. }), "{len}: {err}");
        assert_names(err, &path, 0, 0);
        // The one allocation that could follow the claimed length is the payload buffer:
        // the caller's, so its capacity is the probe. Nothing was reserved for the
        // record (a `reserve` of the length, even one never touched, would show here),
        // also with a cap above the claimed 2 GiB.
        for cap in [nashformer_scene::tfrecord::DEFAULT_MAX_RECORD_LEN, u64::MAX] {
            let mut reader = RecordReader::open(&path).unwrap().with_max_record_len(cap);
            let mut buf = Vec::new();
            assert!(reader.read_next(&mut buf).is_err(), "{len}");
            assert!(
                buf.capacity() <= bytes.len(),
                "{len}: {} bytes reserved for a {}-byte file",
                buf.capacity(),
                bytes.len()
            );
        }
    }
}

/// A file of the fixture's scenarios with one of them changed by `damage`.
fn damaged_file(dir: &Path, damage: impl Fn(&mut Scenario)) -> PathBuf {
    let mut scenarios: Vec<Scenario> = (0..3).map(synthetic_crossing).collect();
    damage(&mut scenarios[1]);
    let payloads: Vec<Vec<u8>> = scenarios.iter().map(encode_scenario).collect();
    let path = dir.join("damaged.tfrecord");
    let file = std::fs::File::create(&path).unwrap();
    write_payloads(std::io::BufWriter::new(file), &payloads).unwrap();
    path
}

#[test]
fn non_finite_values_in_states_and_maps_are_named() {
    let dir = tempfile::tempdir().unwrap();
    type Damage = Box<dyn Fn(&mut Scenario)>;
    let cases: Vec<(&str, Damage)> = vec![
        ("NaN x", Box::new(|s: &mut Scenario| s.tracks[0].states[3].x = f64::NAN)),
        ("infinite heading", Box::new(|s: &mut Scenario| s.tracks[1].states[10].heading = f32::INFINITY)),
        ("-inf speed", Box::new(|s: &mut Scenario| s.tracks[0].states[20].vx = f32::NEG_INFINITY)),
        (
            "NaN map point",
            Box::new(|s: &mut Scenario| {
                let lane = s.map_features.iter_mut().find_map(|f| match &mut f.kind {
                    MapFeatureKind::Lane(l) => Some(l),
                    _ => None,
                });
                lane.expect("the fixture has lanes").polyline[0].y = f64::NAN;
            }),
        ),
        ("NaN timestamp", Box::new(|s: &mut Scenario| s.timestamps[5] = f64::NAN)),
    ];
    for (what, damage) in cases {
        let path = damaged_file(dir.path(), damage);
        let (results, _) = read_all(&path, false);
        assert_eq!(results.len(), 2, "{what}");
        let err = results[1].as_ref().unwrap_err();
        let msg = err.to_string();
        assert!(msg.contains("non-finite") || msg.contains("not finite"), "{what}: {msg}");
        assert!(msg.contains("record 1 at byte offset"), "{what}: {msg}");
        let (results, skipped) = read_all(&path, true);
        assert_eq!((results.len(), skipped), (2, 1), "{what}");
    }
    // An invalid state's values are not looked at (WOMD pads with zeros, writers with anything).
    let path = damaged_file(dir.path(), |s| {
        s.tracks[0].states[3].valid = false;
        s.tracks[0].states[3].x = f64::NAN;
    });
    assert!(read_all(&path, false).0.iter().all(Result::is_ok));
}

#[test]
fn an_unreadable_file_is_named() {
    use std::os::unix::fs::PermissionsExt;
    let dir = tempfile::tempdir().unwrap();
    let path = write(dir.path(), "locked.tfrecord", &fixture());
    std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o000)).unwrap();
    if std::fs::read(&path).is_ok() {
        // Root reads mode-000 files; `crates/cli/tests/faults.rs`
        // (`an_unreadable_file_is_named_whoever_runs_it`) reads one as another user instead.
        nashformer_scene::testdata::say_skipped(
            "an_unreadable_file_is_named: this process reads mode-000 files (root); the cli faults test covers it",
        );
        return;
    }
    let err = ScenarioReader::open(&path, ReadOptions::default()).err().expect("an error");
    assert!(err.to_string().contains("locked.tfrecord"), "{err}");
}
