//! TFRecord framing: any bytes as a file. Reading never panics, every record it returns
//! lies inside the file, and skipping bad records always makes progress.
#![no_main]

use std::io::Cursor;

use libfuzzer_sys::fuzz_target;
use nashformer_scene::tfrecord::RecordReader;

fuzz_target!(|data: &[u8]| {
    let Ok(reader) = RecordReader::new(Cursor::new(data), "fuzz.tfrecord") else { return };
    let mut reader = reader.with_max_record_len(1 << 20);
    let mut buf = Vec::new();
    for _ in 0..4096 {
        // Every record read and every skip moves strictly forward, and stays in the file.
        let before = reader.position();
        match reader.read_next(&mut buf) {
            Ok(Some(_)) => {
                assert!(buf.len() <= data.len(), "a record longer than the file");
            }
            Ok(None) => break,
            Err(_) => match reader.skip_bad_record() {
                Ok(true) => {}
                _ => break,
            },
        }
        let pos = reader.position();
        assert!(pos <= data.len() as u64 && pos > before, "position {pos} after {before} in {} bytes", data.len());
    }
});
