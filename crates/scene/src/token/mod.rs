//! Agent-centric tokenization (DESIGN 3.3, MTR-style).
//!
//! For each of the two target agents, everything is put in that agent's frame at the
//! current step: the nearest agents' histories, the nearest map segments, and both
//! targets' futures. [`tokenize`] does one scenario; [`crate::batch`] pads several.

mod agents;
mod config;
mod frame;
mod map;

pub use config::{agent_channel, map_channel, MapRanking, TokenizerConfig, FUTURE_CHANNELS};
pub use frame::Frame;
pub use map::{map_type_id, MapSegments, N_MAP_TYPES};

use crate::error::{Error, Result};
use crate::pair::target_pair;
use crate::scenario::Scenario;
use frame::FastFrame;

/// The inputs of one target agent's view, in its frame.
///
/// Sizes: `n_agents <= max_agents` and `n_segments <= max_map_segments` are what the scene
/// holds; `H = n_history`, `F = n_future`, `P = points_per_segment`, `C_a =
/// agent_channels()`, `C_m = MAP_CHANNELS`.
#[derive(Debug, Clone, PartialEq)]
pub struct TargetView {
    /// The frame: the target's world pose at the current step.
    pub frame: Frame,
    /// Agents in the view: slot 0 is this target, slot 1 the other target, then the
    /// others nearest first.
    pub n_agents: usize,
    /// Track index of each agent slot, `[n_agents]`.
    pub agent_track_indices: Vec<usize>,
    /// Agent histories, `[n_agents, H, C_a]` (channels in [`agent_channel`]).
    pub agents: Vec<f32>,
    /// Which history steps are observed, `[n_agents, H]`.
    pub agents_valid: Vec<bool>,
    /// Map segments in the view, nearest to the point ahead first.
    pub n_segments: usize,
    /// Map points, `[n_segments, P, C_m]` (channels in [`map_channel`]).
    pub map: Vec<f32>,
    /// Which points are real (not padding), `[n_segments, P]`.
    pub map_valid: Vec<bool>,
    /// Index into `scenario.map_features` of each segment, `[n_segments]`.
    pub map_feature_indices: Vec<usize>,
    /// Both targets' futures, this target first: `[2, F, FUTURE_CHANNELS]` (x, y, vx, vy).
    pub future: Vec<f32>,
    /// Which future steps are observed, `[2, F]`.
    pub future_valid: Vec<bool>,
    /// Every agent's future, `[n_agents, F, FUTURE_CHANNELS]`, when the config asks for
    /// it (`agent_futures`); empty otherwise.
    pub agents_future: Vec<f32>,
    /// Which of those steps are observed, `[n_agents, F]` (empty when not asked for).
    pub agents_future_valid: Vec<bool>,
}

impl TargetView {
    /// Whether the map in view reaches along this target's whole observed future: every
    /// valid future point lies within `radius` (m) of some lane point in view (map type
    /// ids 1 to 4). `None` when no future step is observed.
    pub fn future_in_view(&self, radius: f32) -> Option<bool> {
        let c = map_channel::MAP_CHANNELS;
        let lanes: Vec<[f32; 2]> = self
            .map
            .chunks_exact(c)
            .zip(&self.map_valid)
            .filter(|(row, &valid)| valid && (1.0..=4.0).contains(&row[map_channel::TYPE_ID]))
            .map(|(row, _)| [row[map_channel::X], row[map_channel::Y]])
            .collect();
        let n_future = self.future_valid.len() / 2;
        let r2 = radius * radius;
        let mut any = false;
        for (t, &valid) in self.future_valid[..n_future].iter().enumerate() {
            if !valid {
                continue;
            }
            any = true;
            let p = &self.future[t * FUTURE_CHANNELS..];
            if !lanes.iter().any(|q| (q[0] - p[0]).powi(2) + (q[1] - p[1]).powi(2) <= r2) {
                return Some(false);
            }
        }
        any.then_some(true)
    }
}

/// A tokenized scenario: one view per target agent.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneTokens {
    /// The scenario's id.
    pub scenario_id: String,
    /// The target pair, as track indices.
    pub target_track_indices: [usize; 2],
    /// The two views; `views[i]` is in target `i`'s frame.
    pub views: [TargetView; 2],
}

/// Tokenizes a scenario around its interactive pair (see [`target_pair`]).
pub fn tokenize(scenario: &Scenario, cfg: &TokenizerConfig) -> Result<SceneTokens> {
    let pair = target_pair(scenario)?;
    tokenize_pair(scenario, pair, cfg)
}

/// Tokenizes a scenario around a given pair of track indices.
pub fn tokenize_pair(scenario: &Scenario, pair: [usize; 2], cfg: &TokenizerConfig) -> Result<SceneTokens> {
    cfg.check()?;
    let now = scenario.current_time_index;
    for &t in &pair {
        let valid = scenario.tracks.get(t).and_then(|tr| tr.states.get(now)).is_some_and(|s| s.valid);
        if !valid {
            return Err(Error::NoTargetPair {
                scenario_id: scenario.id.clone(),
                reason: format!("track index {t} is missing or not valid at the current step {now}"),
            });
        }
    }
    if pair[0] == pair[1] {
        return Err(Error::NoTargetPair {
            scenario_id: scenario.id.clone(),
            reason: format!("both targets are track {}", pair[0]),
        });
    }
    let segments = MapSegments::build(scenario, cfg);
    let view = |me: usize, other: usize| {
        let s = scenario.tracks[me].states[now];
        let frame = Frame { x: s.x, y: s.y, z: s.z, heading: f64::from(s.heading) };
        let fast = FastFrame::from(frame);
        let mut v = TargetView {
            frame,
            n_agents: 0,
            agent_track_indices: Vec::new(),
            agents: Vec::new(),
            agents_valid: Vec::new(),
            n_segments: 0,
            map: Vec::new(),
            map_valid: Vec::new(),
            map_feature_indices: Vec::new(),
            future: Vec::new(),
            future_valid: Vec::new(),
            agents_future: Vec::new(),
            agents_future_valid: Vec::new(),
        };
        v.agent_track_indices = agents::choose_agents(scenario, [me, other], cfg);
        v.n_agents = v.agent_track_indices.len();
        agents::write_histories(scenario, &v.agent_track_indices, pair, &fast, cfg, &mut v.agents, &mut v.agents_valid);
        let ahead = cfg.map_center_ahead + cfg.map_center_seconds * f64::from(s.speed());
        segments.write_view(scenario, &fast, ahead, cfg, &mut v);
        agents::write_futures(scenario, &[me, other], &fast, cfg, &mut v.future, &mut v.future_valid);
        if cfg.agent_futures {
            agents::write_futures(
                scenario,
                &v.agent_track_indices,
                &fast,
                cfg,
                &mut v.agents_future,
                &mut v.agents_future_valid,
            );
        }
        v
    };
    Ok(SceneTokens {
        scenario_id: scenario.id.clone(),
        target_track_indices: pair,
        views: [view(pair[0], pair[1]), view(pair[1], pair[0])],
    })
}
