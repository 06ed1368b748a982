//! Corrupted TFRecord files: each damage gives an error naming the file, the record and
//! its byte offset, never a panic, and `skip_corrupt` recovers the records around it.
//!
//! Runs on the project's own fixture always, and on the first records of a real WOMD file
//! when `../shared/data` is present.

use std::path::{Path, PathBuf};

use nashformer_scene::testdata::shared_file;
use nashformer_scene::tfrecord::masked_crc32c;
use nashformer_scene::{Error, ReadOptions, Scenario, ScenarioReader};

fn fixture() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../data/fixtures/synthetic_crossing.tfrecord")
}

/// Byte offsets of every record in a well-formed file.
fn record_offsets(bytes: &[u8]) -> Vec<usize> {
    let mut offsets = Vec::new();
    let mut pos = 0;
    while pos < bytes.len() {
        offsets.push(pos);
        let len = u64::from_le_bytes(bytes[pos..pos + 8].try_into().unwrap()) as usize;
        pos += 16 + len;
    }
    offsets
}

/// The first `n` records of a file, as bytes.
fn first_records(path: &Path, n: usize) -> Vec<u8> {
    let bytes = std::fs::read(path).unwrap();
    let offsets = record_offsets(&bytes);
    let end = offsets.get(n).copied().unwrap_or(bytes.len());
    bytes[..end].to_vec()
}

fn read_all(path: &Path, skip_corrupt: bool) -> (Vec<Result<Scenario, Error>>, u64) {
    let mut reader = ScenarioReader::open(path, ReadOptions { skip_corrupt, ..Default::default() }).unwrap();
    let results: Vec<_> = reader.by_ref().collect();
    (results, reader.n_skipped())
}

fn ids(results: &[Result<Scenario, Error>]) -> Vec<String> {
    results.iter().map(|r| r.as_ref().unwrap().id.clone()).collect()
}

/// Runs every corruption on a copy of `original` (at least 3 records).
fn check_corruptions(original: &[u8]) {
    let dir = tempfile::tempdir().unwrap();
    let offsets = record_offsets(original);
    assert!(offsets.len() >= 3);
    let clean = dir.path().join("clean.tfrecord");
    std::fs::write(&clean, original).unwrap();
    let (good, _) = read_all(&clean, false);
    let all_ids = ids(&good);
    let without = |i: usize| -> Vec<String> {
        all_ids.iter().enumerate().filter(|(j, _)| *j != i).map(|(_, s)| s.clone()).collect()
    };
    let bad_at = offsets[1];
    let expect_named = |err: &Error, path: &Path, record: usize, offset: usize| {
        let msg = err.to_string();
        let want = format!("{}: record {record} at byte offset {offset}", path.display());
        assert!(msg.contains(&want), "message {msg:?} lacks {want:?}");
    };

    // One flipped payload byte in record 1.
    let mut bytes = original.to_vec();
    bytes[bad_at + 12 + 40] ^= 0x01;
    let path = dir.path().join("payload_flip.tfrecord");
    std::fs::write(&path, &bytes).unwrap();
    let (results, _) = read_all(&path, false);
    assert_eq!(results.len(), 2);
    let err = results[1].as_ref().unwrap_err();
    assert!(matches!(err, Error::CrcMismatch { what: "payload", .. }), "{err}");
    expect_named(err, &path, 1, bad_at);
    let (results, skipped) = read_all(&path, true);
    assert_eq!((ids(&results), skipped), (without(1), 1));

    // One flipped length byte in record 1.
    let mut bytes = original.to_vec();
    bytes[bad_at + 1] ^= 0x10;
    let path = dir.path().join("length_flip.tfrecord");
    std::fs::write(&path, &bytes).unwrap();
    let (results, _) = read_all(&path, false);
    let err = results[1].as_ref().unwrap_err();
    assert!(matches!(err, Error::CrcMismatch { what: "length", .. }), "{err}");
    expect_named(err, &path, 1, bad_at);
    let (results, skipped) = read_all(&path, true);
    assert_eq!((ids(&results), skipped), (without(1), 1));

    // A length field of 2^60 with a valid CRC: rejected by the cap before allocating.
    let mut bytes = original.to_vec();
    let len = (1u64 << 60).to_le_bytes();
    bytes[bad_at..bad_at + 8].copy_from_slice(&len);
    bytes[bad_at + 8..bad_at + 12].copy_from_slice(&masked_crc32c(&len).to_le_bytes());
    let path = dir.path().join("huge_length.tfrecord");
    std::fs::write(&path, &bytes).unwrap();
    let (results, _) = read_all(&path, false);
    let err = results[1].as_ref().unwrap_err();
    assert!(matches!(err, Error::RecordTooLong { .. }), "{err}");
    expect_named(err, &path, 1, bad_at);
    let (results, skipped) = read_all(&path, true);
    assert_eq!((ids(&results), skipped), (without(1), 1));

    // A length that fits the cap but runs past the end of the file.
    let mut bytes = original.to_vec();
    let len = ((original.len() - bad_at) as u64).to_le_bytes();
    bytes[bad_at..bad_at + 8].copy_from_slice(&len);
    bytes[bad_at + 8..bad_at + 12].copy_from_slice(&masked_crc32c(&len).to_le_bytes());
    let path = dir.path().join("long_length.tfrecord");
    std::fs::write(&path, &bytes).unwrap();
    let (results, _) = read_all(&path, false);
    let err = results[1].as_ref().unwrap_err();
    assert!(matches!(err, Error::Truncated { .. }), "{err}");

    // A truncated tail, cut inside the last record and inside its header.
    let last = *offsets.last().unwrap();
    for cut in [original.len() - 1, last + 100, last + 5] {
        let path = dir.path().join(format!("truncated_{cut}.tfrecord"));
        std::fs::write(&path, &original[..cut]).unwrap();
        let (results, _) = read_all(&path, false);
        let err = results.last().unwrap().as_ref().unwrap_err();
        assert!(matches!(err, Error::Truncated { .. }), "{err}");
        expect_named(err, &path, offsets.len() - 1, last);
        let (results, skipped) = read_all(&path, true);
        assert_eq!((ids(&results), skipped), (without(offsets.len() - 1), 1));
    }
}

#[test]
fn corruptions_of_the_fixture() {
    check_corruptions(&std::fs::read(fixture()).unwrap());
}

#[test]
fn corruptions_of_a_real_file() {
    let Some(path) = shared_file("corruptions_of_a_real_file", "womd/real_extra.tfrecord") else {
        return;
    };
    check_corruptions(&first_records(&path, 4));
}

#[test]
fn empty_file_has_no_scenarios() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("empty.tfrecord");
    std::fs::write(&path, b"").unwrap();
    let (results, skipped) = read_all(&path, false);
    assert!(results.is_empty());
    assert_eq!(skipped, 0);
}

#[test]
fn directory_and_missing_file_are_named() {
    let dir = tempfile::tempdir().unwrap();
    let Err(err) = ScenarioReader::open(dir.path(), ReadOptions::default()) else { panic!("a directory opened") };
    assert!(err.to_string().contains("is a directory"), "{err}");
    let missing = dir.path().join("missing.tfrecord");
    let Err(err) = ScenarioReader::open(&missing, ReadOptions::default()) else { panic!("a missing file opened") };
    assert!(err.to_string().contains("missing.tfrecord"), "{err}");
}

#[test]
fn garbage_payload_with_valid_framing_is_a_decode_error() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("garbage.tfrecord");
    let sink =
        nashformer_scene::write_payloads(Vec::new(), [&[0xff_u8, 0xff, 0xff, 0xff][..], b"\x0a\x05abc"]).unwrap();
    std::fs::write(&path, sink).unwrap();
    let (results, _) = read_all(&path, false);
    let err = results[0].as_ref().unwrap_err();
    assert!(matches!(err, Error::Decode { .. }), "{err}");
    let (results, skipped) = read_all(&path, true);
    assert!(results.is_empty(), "{results:?}");
    assert_eq!(skipped, 2);
}
