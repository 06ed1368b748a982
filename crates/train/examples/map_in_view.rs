//! How often the map in a target's view reaches along its whole logged future, for a
//! preset's tokenizer with other segment counts and ranking points (the predictor issue's
//! "whole 8 s path in view" figure).
//!
//! `cargo run --release -p nashformer-train --example map_in_view -- DATA [PRESET]`:
//! prints, for each `max_map_segments` and `map_center_seconds` tried, the share of target
//! views whose every observed future point is within 2 m of a lane point in view.

use std::path::PathBuf;

use anyhow::Context;
use nashformer_model::ModelConfig;
use nashformer_scene::MapRanking;
use nashformer_train::data::{tfrecord_files, Dataset};

fn main() -> anyhow::Result<()> {
    let mut args = std::env::args().skip(1);
    let data = PathBuf::from(args.next().context("usage: map_in_view DATA [PRESET]")?);
    let preset = args.next().unwrap_or_else(|| "tiny".into());
    let files = tfrecord_files(&[data])?;
    let tried = [
        (MapRanking::Point, 30.0, 0.0),
        (MapRanking::Point, 30.0, 2.0),
        (MapRanking::Ray, 30.0, 0.0),
        (MapRanking::Ray, 30.0, 4.0),
        (MapRanking::Ray, 30.0, 6.0),
        (MapRanking::Ray, 10.0, 8.0),
        (MapRanking::Ray, 20.0, 8.0),
    ];
    for segments in [48, 64, 96] {
        for (ranking, ahead, seconds) in tried {
            let mut cfg = ModelConfig::preset(&preset)?;
            cfg.tokenizer.max_map_segments = segments;
            cfg.tokenizer.map_ranking = ranking;
            cfg.tokenizer.map_center_ahead = ahead;
            cfg.tokenizer.map_center_seconds = seconds;
            let data = Dataset::load(&files, &cfg)?;
            let seen: Vec<bool> =
                data.tokens.iter().flat_map(|t| t.views.iter().filter_map(|v| v.future_in_view(2.0))).collect();
            let share = seen.iter().filter(|&&s| s).count() as f64 / seen.len().max(1) as f64;
            println!(
                "segments {segments:>3}  {ranking:?} {ahead} m + {seconds:.1} s of speed  in view {share:.3} of {} views",
                seen.len()
            );
        }
    }
    Ok(())
}
