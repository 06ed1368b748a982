//! The fast decoder ([`decode_scenario`]) and the prost reference path
//! ([`decode_scenario_with_prost`]) agree on every input: the same scenario, or an error
//! of the same kind (and, past decoding, the same message).
//!
//! Inputs: every real record, the fixture, and corrupted copies of them made with a fixed
//! seed (flipped bytes, overwritten varints, cut lengths).

use std::path::Path;

use nashformer_scene::testdata::{shared_file, REAL_SCENARIO_FILES};
use nashformer_scene::{
    decode_scenario, decode_scenario_with_prost, Error, ReadOptions, RecordLocation, ScenarioReader,
};

fn payloads_of(path: &Path) -> Vec<Vec<u8>> {
    let mut reader = ScenarioReader::open(path, ReadOptions::default()).unwrap();
    let mut out = Vec::new();
    while let Some(record) = reader.next_payload() {
        out.push(record.unwrap().1.to_vec());
    }
    out
}

/// Returns whether the payload decoded.
fn assert_agree(payload: &[u8], what: &str) -> bool {
    let at = RecordLocation { path: what.into(), record_index: 0, byte_offset: 0 };
    match (decode_scenario(payload, &at), decode_scenario_with_prost(payload, &at)) {
        (Ok(a), Ok(b)) => {
            assert!(a == b, "{what}: decoders disagree on the scenario");
            true
        }
        (Err(Error::Decode { .. }), Err(Error::Decode { .. })) => false,
        (Err(a), Err(b)) => {
            assert_eq!(a.to_string(), b.to_string(), "{what}");
            false
        }
        (a, b) => panic!("{what}: fast {:?} vs prost {:?}", a.map(|s| s.id), b.map(|s| s.id)),
    }
}

/// A small deterministic generator (xorshift64*), so that failures reproduce.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }

    fn below(&mut self, n: usize) -> usize {
        (self.next() % n as u64) as usize
    }
}

fn mutate(rng: &mut Rng, payload: &[u8]) -> Vec<u8> {
    let mut bytes = payload.to_vec();
    match rng.below(4) {
        0 => {
            let i = rng.below(bytes.len());
            bytes[i] ^= 1 << rng.below(8);
        }
        1 => {
            let i = rng.below(bytes.len());
            bytes[i] = [0x00, 0x7f, 0x80, 0xff, 0x0a, 0x12, 0x1a, 0x0b, 0x0c][rng.below(9)];
        }
        2 => bytes.truncate(rng.below(bytes.len())),
        _ => {
            let i = rng.below(bytes.len());
            let n = rng.below(12).min(bytes.len() - i);
            bytes[i..i + n].fill(0xff);
        }
    }
    bytes
}

#[test]
fn decoders_agree_on_the_fixture_and_its_corruptions() {
    let fixture = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../data/fixtures/synthetic_crossing.tfrecord");
    let mut rng = Rng(0x5eed_2026);
    let (mut decoded, mut rejected) = (0, 0);
    for (i, payload) in payloads_of(&fixture).iter().enumerate() {
        assert!(assert_agree(payload, &format!("fixture record {i}")));
        for m in 0..1500 {
            if assert_agree(&mutate(&mut rng, payload), &format!("fixture record {i} mutation {m}")) {
                decoded += 1;
            } else {
                rejected += 1;
            }
        }
    }
    // Both outcomes must be exercised for the comparison to mean anything.
    assert!(decoded > 300 && rejected > 300, "decoded {decoded}, rejected {rejected}");
}

#[test]
fn decoders_agree_on_every_real_record() {
    let mut rng = Rng(0xface_b00c);
    for file in REAL_SCENARIO_FILES {
        let Some(path) = shared_file("decoders_agree", file) else { return };
        for (i, payload) in payloads_of(&path).iter().enumerate() {
            assert!(assert_agree(payload, &format!("{file} record {i}")));
            for m in 0..6 {
                assert_agree(&mutate(&mut rng, payload), &format!("{file} record {i} mutation {m}"));
            }
        }
    }
}
