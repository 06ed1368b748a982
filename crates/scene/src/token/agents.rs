//! Agent histories and target futures in a target's frame.

use crate::scenario::{ObjectType, Scenario};
use crate::token::config::{agent_channel as ac, TokenizerConfig, FUTURE_CHANNELS};
use crate::token::frame::FastFrame;

/// The history window's first step (may be negative: missing steps are padding).
fn history_start(scenario: &Scenario, cfg: &TokenizerConfig) -> isize {
    scenario.current_time_index as isize + 1 - cfg.n_history as isize
}

/// Track indices of the view's agents: `targets[0]`, `targets[1]`, then the others with
/// any observed history step, nearest (at their last observed history step) first, ties
/// by track index; at most `max_agents`.
pub(crate) fn choose_agents(scenario: &Scenario, targets: [usize; 2], cfg: &TokenizerConfig) -> Vec<usize> {
    let now = scenario.current_time_index;
    let start = history_start(scenario, cfg).max(0) as usize;
    let me = scenario.tracks[targets[0]].states[now];
    let mut others: Vec<(f64, usize)> = scenario
        .tracks
        .iter()
        .enumerate()
        .filter(|(i, _)| !targets.contains(i))
        .filter_map(|(i, t)| {
            let last = t.states[start..=now].iter().rev().find(|s| s.valid)?;
            Some(((last.x - me.x).powi(2) + (last.y - me.y).powi(2), i))
        })
        .collect();
    let keep = cfg.max_agents - 2;
    let by_distance = |a: &(f64, usize), b: &(f64, usize)| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1));
    if others.len() > keep {
        others.select_nth_unstable_by(keep, by_distance);
        others.truncate(keep);
    }
    others.sort_unstable_by(by_distance);
    targets.into_iter().chain(others.into_iter().map(|(_, i)| i)).collect()
}

/// Writes `agents [n, H, C_a]` and `valid [n, H]` for the chosen tracks.
pub(crate) fn write_histories(
    scenario: &Scenario,
    tracks: &[usize],
    pair: [usize; 2],
    frame: &FastFrame,
    cfg: &TokenizerConfig,
    agents: &mut Vec<f32>,
    valid: &mut Vec<bool>,
) {
    let h = cfg.n_history;
    let c = cfg.agent_channels();
    let after = ac::TIME_ONE_HOT + h;
    let start = history_start(scenario, cfg);
    let t_now = scenario.timestamps[scenario.current_time_index];
    agents.clear();
    agents.resize(tracks.len() * h * c, 0.0);
    valid.clear();
    valid.resize(tracks.len() * h, false);
    for (slot, &track_index) in tracks.iter().enumerate() {
        let track = &scenario.tracks[track_index];
        let type_slot = match track.object_type {
            ObjectType::Vehicle => Some(0),
            ObjectType::Pedestrian => Some(1),
            ObjectType::Cyclist => Some(2),
            ObjectType::Other | ObjectType::Unset => None,
        };
        let is_target = pair.contains(&track_index);
        let is_sdc = scenario.sdc_track_index == Some(track_index);
        let mut prev_velocity: Option<(f32, f32, f64)> = None;
        for k in 0..h {
            let step = start + k as isize;
            if step < 0 {
                continue;
            }
            let step = step as usize;
            let s = track.states[step];
            if !s.valid {
                prev_velocity = None;
                continue;
            }
            let (x, y) = frame.point(s.x, s.y);
            let (vx, vy) = frame.vector(f64::from(s.vx), f64::from(s.vy));
            let heading = f64::from(s.heading) - frame.heading;
            let t = scenario.timestamps[step];
            let (ax, ay) = match prev_velocity {
                Some((pvx, pvy, pt)) if t > pt => {
                    (((vx - pvx) as f64 / (t - pt)) as f32, ((vy - pvy) as f64 / (t - pt)) as f32)
                }
                _ => (0.0, 0.0),
            };
            prev_velocity = Some((vx, vy, t));
            let row = &mut agents[(slot * h + k) * c..][..c];
            row[ac::X] = x;
            row[ac::Y] = y;
            row[ac::Z] = (s.z - frame.z) as f32;
            row[ac::LENGTH] = s.length;
            row[ac::WIDTH] = s.width;
            row[ac::HEIGHT] = s.height;
            if let Some(ts) = type_slot {
                row[ac::TYPE_ONE_HOT + ts] = 1.0;
            }
            row[ac::IS_TARGET] = f32::from(u8::from(is_target));
            row[ac::IS_SDC] = f32::from(u8::from(is_sdc));
            row[ac::TIME_ONE_HOT + k] = 1.0;
            row[after + ac::after_time::TIME_S] = (t - t_now) as f32;
            let (sin, cos) = heading.sin_cos();
            row[after + ac::after_time::SIN_HEADING] = sin as f32;
            row[after + ac::after_time::COS_HEADING] = cos as f32;
            row[after + ac::after_time::VX] = vx;
            row[after + ac::after_time::VY] = vy;
            row[after + ac::after_time::AX] = ax;
            row[after + ac::after_time::AY] = ay;
            row[after + ac::after_time::VALID] = 1.0;
            valid[slot * h + k] = true;
        }
    }
}

/// Writes `future [n, F, 4]` (x, y, vx, vy) and `valid [n, F]` for the given tracks.
pub(crate) fn write_futures(
    scenario: &Scenario,
    targets: &[usize],
    frame: &FastFrame,
    cfg: &TokenizerConfig,
    future: &mut Vec<f32>,
    valid: &mut Vec<bool>,
) {
    let f = cfg.n_future;
    future.clear();
    future.resize(targets.len() * f * FUTURE_CHANNELS, 0.0);
    valid.clear();
    valid.resize(targets.len() * f, false);
    let now = scenario.current_time_index;
    for (a, &track_index) in targets.iter().enumerate() {
        let states = &scenario.tracks[track_index].states;
        for k in 0..f {
            let Some(s) = states.get(now + 1 + k) else {
                break;
            };
            if !s.valid {
                continue;
            }
            let (x, y) = frame.point(s.x, s.y);
            let (vx, vy) = frame.vector(f64::from(s.vx), f64::from(s.vy));
            let row = &mut future[(a * f + k) * FUTURE_CHANNELS..][..FUTURE_CHANNELS];
            row.copy_from_slice(&[x, y, vx, vy]);
            valid[a * f + k] = true;
        }
    }
}
