//! The Scenario decoder: any bytes as a record payload. The direct decoder and the prost
//! path never panic and agree: both fail, or both give the same scenario.
#![no_main]

use libfuzzer_sys::fuzz_target;
use nashformer_scene::{decode_scenario, decode_scenario_with_prost, RecordLocation};

fuzz_target!(|data: &[u8]| {
    let at = RecordLocation { path: "fuzz.tfrecord".into(), record_index: 0, byte_offset: 0 };
    let fast = decode_scenario(data, &at);
    let slow = decode_scenario_with_prost(data, &at);
    match (fast, slow) {
        (Ok(a), Ok(b)) => {
            assert_eq!(a, b, "the decoders disagree");
            let _ = nashformer_scene::target_pair(&a);
            let _ = nashformer_scene::tokenize(&a, &Default::default());
        }
        (Err(_), Err(_)) => {}
        (a, b) => panic!("one decoder failed: fast {:?}, prost {:?}", a.map(|s| s.id), b.map(|s| s.id)),
    }
});
