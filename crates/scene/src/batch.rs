//! Batching tokenized scenes into padded arrays with masks.
//!
//! Every array is flat, row-major, with its shape documented on the field. Masks are
//! `u8` (1 = real, 0 = padding) so that they load straight into tensors.

use crate::error::{Error, Result};
use crate::token::{map_channel::MAP_CHANNELS, Frame, SceneTokens, TokenizerConfig, FUTURE_CHANNELS};

/// How far agent and map dimensions are padded.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Padding {
    /// To the largest scene in the batch (less compute). This is the default.
    #[default]
    BatchMax,
    /// To the config's maxima (static shapes).
    ConfigMax,
}

/// Several scenes' views, padded. Dimensions: `B` scenes, 2 target views per scene,
/// `A` agent slots, `H` history steps, `C_a` agent channels, `S` map segments, `P`
/// points per segment, `C_m` map channels, `F` future steps.
#[derive(Debug, Clone, PartialEq)]
pub struct Batch {
    /// Scenario ids, `[B]`.
    pub scenario_ids: Vec<String>,
    /// Target pairs as track indices, `[B, 2]`.
    pub target_track_indices: Vec<[usize; 2]>,
    /// Each view's frame, `[B, 2]`.
    pub frames: Vec<Frame>,
    /// `B`.
    pub batch_size: usize,
    /// `A`.
    pub n_agents: usize,
    /// `H`.
    pub n_history: usize,
    /// `C_a`.
    pub agent_channels: usize,
    /// `S`.
    pub n_segments: usize,
    /// `P`.
    pub points_per_segment: usize,
    /// `F`.
    pub n_future: usize,
    /// Agent histories, `[B, 2, A, H, C_a]`.
    pub agents: Vec<f32>,
    /// Observed history steps, `[B, 2, A, H]`.
    pub agents_valid: Vec<u8>,
    /// Agent slots that hold an agent, `[B, 2, A]`.
    pub agents_present: Vec<u8>,
    /// Map points, `[B, 2, S, P, C_m]`.
    pub map: Vec<f32>,
    /// Real map points, `[B, 2, S, P]`.
    pub map_valid: Vec<u8>,
    /// Map slots that hold a segment, `[B, 2, S]`.
    pub map_present: Vec<u8>,
    /// Targets' futures per view (this view's target first), `[B, 2, 2, F, 4]`.
    pub future: Vec<f32>,
    /// Observed future steps, `[B, 2, 2, F]`.
    pub future_valid: Vec<u8>,
    /// Every agent's future, `[B, 2, A, F, 4]`, when the tokenizer wrote them; else empty.
    pub agents_future: Vec<f32>,
    /// Observed steps of those, `[B, 2, A, F]` (empty when not written).
    pub agents_future_valid: Vec<u8>,
}

/// Pads and stacks tokenized scenes. All scenes must come from the same config.
pub fn collate(scenes: &[SceneTokens], cfg: &TokenizerConfig, padding: Padding) -> Result<Batch> {
    let views = || scenes.iter().flat_map(|s| s.views.iter());
    let (a, s) = match padding {
        Padding::ConfigMax => (cfg.max_agents, cfg.max_map_segments),
        Padding::BatchMax => {
            (views().map(|v| v.n_agents).max().unwrap_or(0), views().map(|v| v.n_segments).max().unwrap_or(0))
        }
    };
    let (h, ca, p, f) = (cfg.n_history, cfg.agent_channels(), cfg.points_per_segment, cfg.n_future);
    let n_views = scenes.len() * 2;
    let mut batch = Batch {
        scenario_ids: scenes.iter().map(|s| s.scenario_id.clone()).collect(),
        target_track_indices: scenes.iter().map(|s| s.target_track_indices).collect(),
        frames: views().map(|v| v.frame).collect(),
        batch_size: scenes.len(),
        n_agents: a,
        n_history: h,
        agent_channels: ca,
        n_segments: s,
        points_per_segment: p,
        n_future: f,
        agents: vec![0.0; n_views * a * h * ca],
        agents_valid: vec![0; n_views * a * h],
        agents_present: vec![0; n_views * a],
        map: vec![0.0; n_views * s * p * MAP_CHANNELS],
        map_valid: vec![0; n_views * s * p],
        map_present: vec![0; n_views * s],
        future: vec![0.0; n_views * 2 * f * FUTURE_CHANNELS],
        future_valid: vec![0; n_views * 2 * f],
        agents_future: if cfg.agent_futures { vec![0.0; n_views * a * f * FUTURE_CHANNELS] } else { Vec::new() },
        agents_future_valid: if cfg.agent_futures { vec![0; n_views * a * f] } else { Vec::new() },
    };
    for (vi, view) in views().enumerate() {
        let check = |what: &str, got: usize, expected: usize| {
            if got != expected {
                return Err(Error::Shape {
                    what: format!("{what} of scene {} view {}", vi / 2, vi % 2),
                    expected: expected.to_string(),
                    got: got.to_string(),
                });
            }
            Ok(())
        };
        check("agents length", view.agents.len(), view.n_agents * h * ca)?;
        check("map length", view.map.len(), view.n_segments * p * MAP_CHANNELS)?;
        check("future length", view.future.len(), 2 * f * FUTURE_CHANNELS)?;
        if view.n_agents > a || view.n_segments > s {
            return Err(Error::Shape {
                what: format!("scene {} view {} (agents, segments)", vi / 2, vi % 2),
                expected: format!("at most ({a}, {s})"),
                got: format!("({}, {})", view.n_agents, view.n_segments),
            });
        }
        batch.agents[vi * a * h * ca..][..view.agents.len()].copy_from_slice(&view.agents);
        copy_mask(&mut batch.agents_valid[vi * a * h..], &view.agents_valid);
        batch.agents_present[vi * a..][..view.n_agents].fill(1);
        batch.map[vi * s * p * MAP_CHANNELS..][..view.map.len()].copy_from_slice(&view.map);
        copy_mask(&mut batch.map_valid[vi * s * p..], &view.map_valid);
        batch.map_present[vi * s..][..view.n_segments].fill(1);
        batch.future[vi * 2 * f * FUTURE_CHANNELS..][..view.future.len()].copy_from_slice(&view.future);
        copy_mask(&mut batch.future_valid[vi * 2 * f..], &view.future_valid);
        if cfg.agent_futures {
            check("agents future length", view.agents_future.len(), view.n_agents * f * FUTURE_CHANNELS)?;
            batch.agents_future[vi * a * f * FUTURE_CHANNELS..][..view.agents_future.len()]
                .copy_from_slice(&view.agents_future);
            copy_mask(&mut batch.agents_future_valid[vi * a * f..], &view.agents_future_valid);
        }
    }
    Ok(batch)
}

fn copy_mask(dst: &mut [u8], src: &[bool]) {
    for (d, &v) in dst.iter_mut().zip(src) {
        *d = u8::from(v);
    }
}
