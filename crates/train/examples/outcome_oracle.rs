//! What the best possible predictor scores on a split of the built-in benchmark
//! (`nashformer_train::evaluation::ceiling`, which the study report also shows): each
//! scene's most probable outcomes, exactly, as its joint modes, scored with the official
//! WOMD joint metrics against the split's own futures, and their outcome recall. It reads
//! the generator's hidden state, so it is a ceiling, not a predictor.
//!
//! `cargo run --release -p nashformer-train --example outcome_oracle -- SEED SCENES [MODES]`
//! (the demo's test split: `2 300`; the independent split: `3 300`; 6 modes by default).

use nashformer_sim::SimConfig;
use nashformer_train::evaluation::ceiling::score_ceiling;

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let arg = |i: usize, default: u64| args.get(i).map_or(Ok(default), |a| a.parse::<u64>());
    let (seed, n_scenes, n_modes) = (arg(0, 2)?, arg(1, 300)?, arg(2, 6)? as usize);
    let c = score_ceiling(&SimConfig::default(), seed, n_scenes, n_modes)?;
    let g = |v: Option<f32>| v.map_or("-".to_string(), |v| format!("{v:.3}"));
    let h = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.3}"));
    println!(
        "split seed {seed}, {} scenes, the {n_modes} most probable outcomes: minADE {} minFDE {} miss rate {} mAP {}; \
         outcome recall {} (weighted {})",
        c.n_scenes,
        g(c.min_ade),
        g(c.min_fde),
        g(c.miss_rate),
        g(c.map),
        h(c.recall),
        h(c.weighted_recall)
    );
    Ok(())
}
