//! Training data: scenarios read, tokenized and batched.

use std::path::PathBuf;

use anyhow::{bail, Context};
use candle_core::Device;
use nashformer_losses::Targets;
use nashformer_model::rng::XorShift64;
use nashformer_model::{IntentionUnit, ModelConfig, ModelInput};
use nashformer_scene::{collate, tokenize, Padding, ReadOptions, Scenario, ScenarioReader, SceneTokens};

/// The TFRecord files of `inputs`: files as given, directories by their `*.tfrecord` files.
pub fn tfrecord_files(inputs: &[PathBuf]) -> anyhow::Result<Vec<PathBuf>> {
    let mut files = Vec::new();
    for input in inputs {
        if input.is_dir() {
            let mut found: Vec<PathBuf> = std::fs::read_dir(input)
                .with_context(|| format!("reading directory {}", input.display()))?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| p.extension().is_some_and(|x| x == "tfrecord"))
                .collect();
            found.sort();
            if found.is_empty() {
                bail!("{}: no .tfrecord files in this directory", input.display());
            }
            files.extend(found);
        } else {
            files.push(input.clone());
        }
    }
    Ok(files)
}

/// Tokenized scenes with their scenarios (for evaluation in the world frame).
pub struct Dataset {
    /// The scenarios, in file order.
    pub scenarios: Vec<Scenario>,
    /// Their tokens, `[scenarios.len()]`.
    pub tokens: Vec<SceneTokens>,
    /// Scenarios skipped because they have no target pair.
    pub skipped: usize,
}

impl Dataset {
    /// Reads and tokenizes every scenario of `files`; scenarios without a target pair are
    /// skipped and counted.
    pub fn load(files: &[PathBuf], cfg: &ModelConfig) -> anyhow::Result<Self> {
        let mut scenarios = Vec::new();
        let mut tokens = Vec::new();
        let mut skipped = 0;
        for file in files {
            for scenario in ScenarioReader::open(file, ReadOptions::default())? {
                let scenario = scenario?;
                match tokenize(&scenario, &cfg.tokenizer) {
                    Ok(t) => {
                        tokens.push(t);
                        scenarios.push(scenario);
                    }
                    Err(nashformer_scene::Error::NoTargetPair { .. }) => skipped += 1,
                    Err(e) => return Err(e.into()),
                }
            }
        }
        if tokens.is_empty() {
            bail!("no scenario with a target pair in {} file(s)", files.len());
        }
        Ok(Self { scenarios, tokens, skipped })
    }

    /// Scenes.
    pub fn len(&self) -> usize {
        self.tokens.len()
    }

    /// Whether there is no scene (never true of a loaded dataset).
    pub fn is_empty(&self) -> bool {
        self.tokens.is_empty()
    }

    /// The joint endpoint pairs `[x0, y0, x1, y1]` of the scenes whose targets both have
    /// a valid final state (what the intention points are fitted to), in `unit`.
    pub fn endpoint_pairs(&self, unit: IntentionUnit) -> Vec<[f32; 4]> {
        self.tokens.iter().filter_map(|t| nashformer_model::endpoint_pair(t, unit)).collect()
    }

    /// The mean distance (m) from each scene's ground-truth endpoints to its nearest joint
    /// intention point (see [`nashformer_model::nearest_anchor_distance`]), over the
    /// scenes where both targets have a valid final state; `None` when there is none.
    pub fn mean_anchor_distance(&self, points: &[[f32; 4]], unit: IntentionUnit) -> Option<f64> {
        let d: Vec<f32> =
            self.tokens.iter().filter_map(|t| nashformer_model::nearest_anchor_distance(t, points, unit)).collect();
        (!d.is_empty()).then(|| d.iter().map(|&x| f64::from(x)).sum::<f64>() / d.len() as f64)
    }

    /// The scenarios at `indices` with their target pairs (track indices).
    pub fn scenes(&self, indices: &[usize]) -> Vec<(&Scenario, [usize; 2])> {
        indices.iter().map(|&i| (&self.scenarios[i], self.tokens[i].target_track_indices)).collect()
    }

    /// The model input and targets of the scenes at `indices`.
    pub fn batch(
        &self,
        indices: &[usize],
        cfg: &ModelConfig,
        device: &Device,
    ) -> anyhow::Result<(ModelInput, Targets, nashformer_scene::Batch)> {
        let scenes: Vec<SceneTokens> = indices.iter().map(|&i| self.tokens[i].clone()).collect();
        let batch = collate(&scenes, &cfg.tokenizer, Padding::BatchMax)?;
        let input = ModelInput::from_batch(&batch, cfg, device)?;
        let targets = Targets::from_batch(&batch, device)?;
        Ok((input, targets, batch))
    }
}

/// The order of the scenes in epoch `epoch`: a permutation determined by the seed alone,
/// so that a resumed run sees the same batches.
pub fn epoch_order(n: usize, seed: u64, epoch: u64) -> Vec<usize> {
    let mut rng =
        XorShift64(seed ^ (epoch.wrapping_add(1)).wrapping_mul(0x9e37_79b9_7f4a_7c15) ^ 0x5851_f42d_4c95_7f2d);
    let mut next = move || rng.next_u64();
    let mut order: Vec<usize> = (0..n).collect();
    for i in (1..n).rev() {
        order.swap(i, (next() % (i as u64 + 1)) as usize);
    }
    order
}
