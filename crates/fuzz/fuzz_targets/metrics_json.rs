//! `nashformer metrics` input: any bytes as JSON. Parsing, checking and scoring never
//! panic; a report, when there is one, has only finite or missing numbers: every metric
//! of every breakdown row and of the mean.
#![no_main]

use libfuzzer_sys::fuzz_target;
use nashformer_metrics::womd::{MetricsAccumulator, MetricsInput};

fuzz_target!(|data: &[u8]| {
    let Ok(input) = serde_json::from_slice::<MetricsInput>(data) else { return };
    let Ok(mut acc) = MetricsAccumulator::new(input.config) else { return };
    for scenario in input.scenarios {
        let Ok(typed) = scenario.into_typed() else { continue };
        let _ = acc.add(&typed);
    }
    let report = acc.report();
    let rows = report.breakdown.iter().map(|b| &b.values).chain(std::iter::once(&report.mean));
    for m in rows {
        let all = [m.min_ade, m.min_fde, m.miss_rate, m.overlap_rate, m.map, m.soft_map];
        for v in all.into_iter().flatten() {
            assert!(v.is_finite(), "a non-finite metric {v} in {m:?}");
        }
    }
});
