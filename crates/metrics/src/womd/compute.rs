//! Scoring joint predictions: accumulate per scenario, then report per object type and
//! measurement step.

use serde::Serialize;

use super::ap::PrSamples;
use super::config::MotionMetricsConfig;
use super::input::{ObjectTrack, ObjectType, ScenarioPredictions, TrackState};
use super::overlap::{boxes_overlap, OrientedBox};
use super::trajectory_type::{classify_track, TrajectoryType};
use crate::error::Result;

#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct Mean {
    sum: f64,
    n: usize,
}

impl Mean {
    fn push(&mut self, v: f32) {
        self.sum += f64::from(v);
        self.n += 1;
    }

    fn merge(&mut self, o: &Mean) {
        self.sum += o.sum;
        self.n += o.n;
    }

    fn value(&self) -> Option<f32> {
        (self.n > 0).then(|| (self.sum / self.n as f64) as f32)
    }
}

/// Accumulators of one (object type, measurement step) breakdown.
#[derive(Debug, Clone, Default, PartialEq)]
struct Bucket {
    n_groups: usize,
    min_ade: Mean,
    min_fde: Mean,
    miss_rate: Mean,
    overlap_rate: Mean,
    map: [PrSamples; 8],
    soft_map: [PrSamples; 8],
}

impl Bucket {
    fn merge(&mut self, o: &Bucket) {
        self.n_groups += o.n_groups;
        self.min_ade.merge(&o.min_ade);
        self.min_fde.merge(&o.min_fde);
        self.miss_rate.merge(&o.miss_rate);
        self.overlap_rate.merge(&o.overlap_rate);
        for k in 0..8 {
            self.map[k].merge(&o.map[k]);
            self.soft_map[k].merge(&o.soft_map[k]);
        }
    }
}

/// The six numbers of one breakdown (`null` in JSON where nothing was measured).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct MetricValues {
    /// Mean over groups of the smallest (over modes) mean-over-agents ADE (m).
    pub min_ade: Option<f32>,
    /// Same for the displacement at the measurement step (m).
    pub min_fde: Option<f32>,
    /// Share of groups that no mode matches.
    pub miss_rate: Option<f32>,
    /// Share of groups whose most confident mode overlaps another object.
    pub overlap_rate: Option<f32>,
    /// Mean average precision over non-empty trajectory-type buckets.
    pub map: Option<f32>,
    /// Soft mAP (later matches of a group are ignored, not false).
    pub soft_map: Option<f32>,
}

/// One row of the report.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Breakdown {
    /// `vehicle`, `pedestrian` or `cyclist`: the group's rarest type.
    pub object_type: ObjectType,
    /// The prediction step measured at.
    pub measurement_step: usize,
    /// Groups scored in this row (not in the JSON, whose keys are the challenge's).
    #[serde(skip)]
    pub n_groups: usize,
    /// The values.
    #[serde(flatten)]
    pub values: MetricValues,
}

/// What `nashformer metrics` prints.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MetricsReport {
    /// Object types x measurement steps.
    pub breakdown: Vec<Breakdown>,
    /// Each metric's mean over the rows that have it (the challenge's headline numbers).
    pub mean: MetricValues,
}

/// Accumulates scenarios; [`MetricsAccumulator::report`] gives the numbers.
#[derive(Debug, Clone)]
pub struct MetricsAccumulator {
    cfg: MotionMetricsConfig,
    /// `[3 object types][n_step_configurations]`.
    buckets: Vec<Vec<Bucket>>,
}

impl MetricsAccumulator {
    /// An empty accumulator; checks the config.
    pub fn new(cfg: MotionMetricsConfig) -> Result<Self> {
        cfg.check()?;
        let buckets = vec![vec![Bucket::default(); cfg.step_configurations.len()]; ObjectType::REPORTED.len()];
        Ok(Self { cfg, buckets })
    }

    /// The config in use.
    pub fn config(&self) -> &MotionMetricsConfig {
        &self.cfg
    }

    /// Adds another accumulator's data (same config), e.g. from another thread.
    pub fn merge(&mut self, other: &MetricsAccumulator) {
        for (mine, theirs) in self.buckets.iter_mut().zip(&other.buckets) {
            for (a, b) in mine.iter_mut().zip(theirs) {
                a.merge(b);
            }
        }
    }

    /// Scores every joint prediction of a scenario (after checking it).
    pub fn add(&mut self, scenario: &ScenarioPredictions) -> Result<()> {
        scenario.check(&self.cfg)?;
        for prediction in &scenario.predictions {
            let group: Vec<&ObjectTrack> = prediction
                .object_ids
                .iter()
                .map(|id| scenario.objects.iter().find(|o| o.object_id == *id).expect("checked"))
                .collect();
            let object_type = ObjectType::rarest(group.iter().map(|o| o.object_type));
            let Some(type_index) = ObjectType::REPORTED.iter().position(|&t| t == object_type) else { continue };
            let history = self.cfg.track_history_samples;
            let trajectory_type = group
                .iter()
                .filter_map(|o| classify_track(&o.states, history))
                .max_by_key(|t| t.priority())
                .map(TrajectoryType::bucket);
            let modes = &prediction.modes[..prediction.modes.len().min(self.cfg.max_predictions)];
            let first_overlap = self.first_overlap_step(scenario, &group, prediction, modes);
            let track_step = |s: usize| self.cfg.track_step(s);
            // Each mode's distance from each agent's ground truth at each prediction step up
            // to the last measurement step (`None` where the truth is invalid), computed
            // once for every step configuration.
            let span = self.cfg.step_configurations.iter().map(|s| s.measurement_step + 1).max().unwrap_or(0);
            let mut distances: Vec<Option<f32>> = Vec::with_capacity(modes.len() * group.len() * span);
            for mode in modes {
                for (agent, o) in group.iter().enumerate() {
                    distances.extend((0..span).map(|s| {
                        let gt = o.states[track_step(s)];
                        let p = mode.trajectories[agent][s];
                        gt.valid.then(|| (p[0] - gt.x).hypot(p[1] - gt.y))
                    }));
                }
            }
            let displacement = |mode: usize, agent: usize, s: usize| distances[(mode * group.len() + agent) * span + s];
            for (step_index, step) in self.cfg.step_configurations.iter().enumerate() {
                let bucket = &mut self.buckets[type_index][step_index];
                bucket.n_groups += 1;
                let ms = step.measurement_step;
                // minADE: per agent, mean over its valid steps up to the measurement step
                // (summed in step order).
                let ade = |mode: usize| -> Option<f32> {
                    let mut sum = 0.0;
                    for agent in 0..group.len() {
                        let (mut total, mut count) = (0f32, 0usize);
                        for d in (0..=ms).filter_map(|s| displacement(mode, agent, s)) {
                            total += d;
                            count += 1;
                        }
                        if count == 0 {
                            return None;
                        }
                        sum += total / count as f32;
                    }
                    Some(sum / group.len() as f32)
                };
                if let Some(v) = (0..modes.len()).filter_map(ade).min_by(f32::total_cmp) {
                    bucket.min_ade.push(v);
                }
                bucket.overlap_rate.push(if first_overlap.is_some_and(|s| s <= ms) { 1.0 } else { 0.0 });
                // The rest needs every agent's ground truth at the measurement step.
                if !group.iter().all(|o| o.states[track_step(ms)].valid) {
                    continue;
                }
                let fde = |mode: usize| -> f32 {
                    (0..group.len()).map(|a| displacement(mode, a, ms).expect("valid")).sum::<f32>()
                        / group.len() as f32
                };
                if let Some(v) = (0..modes.len()).map(fde).min_by(f32::total_cmp) {
                    bucket.min_fde.push(v);
                }
                let matches: Vec<bool> = (0..modes.len())
                    .map(|m| {
                        group.iter().enumerate().all(|(a, o)| {
                            let gt = o.states[track_step(ms)];
                            let now = o.states[history];
                            let scale = self.cfg.speed_scale(now.vx.hypot(now.vy));
                            let p = modes[m].trajectories[a][ms];
                            let (s, c) = gt.heading.sin_cos();
                            let (ex, ey) = (p[0] - gt.x, p[1] - gt.y);
                            let (longitudinal, lateral) = (c * ex + s * ey, -s * ex + c * ey);
                            lateral.abs() <= step.lateral_miss_threshold * scale
                                && longitudinal.abs() <= step.longitudinal_miss_threshold * scale
                        })
                    })
                    .collect();
                bucket.miss_rate.push(if matches.iter().any(|&m| m) { 0.0 } else { 1.0 });
                if let Some(tt) = trajectory_type {
                    // Most confident first; equal confidences keep the given order.
                    let mut order: Vec<usize> = (0..modes.len()).collect();
                    order.sort_by(|&a, &b| modes[b].confidence.total_cmp(&modes[a].confidence));
                    let (map, soft) = (&mut bucket.map[tt.index()], &mut bucket.soft_map[tt.index()]);
                    let mut found = false;
                    for m in order {
                        let confidence = modes[m].confidence;
                        match (matches[m], found) {
                            (true, false) => {
                                found = true;
                                map.samples.push((confidence, true));
                                soft.samples.push((confidence, true));
                            }
                            (true, true) => map.samples.push((confidence, false)),
                            (false, _) => {
                                map.samples.push((confidence, false));
                                soft.samples.push((confidence, false));
                            }
                        }
                    }
                    map.n_trajectories += 1;
                    soft.n_trajectories += 1;
                }
            }
        }
        Ok(())
    }

    /// The first prediction step at which the most confident mode's box of any agent
    /// overlaps another object's ground-truth box, if any. Other objects are those valid at
    /// the current step, at their state of that track step (skipped where invalid). The
    /// predicted box has the agent's ground-truth size there and the heading of its
    /// predicted path.
    fn first_overlap_step(
        &self,
        scenario: &ScenarioPredictions,
        group: &[&ObjectTrack],
        prediction: &super::input::JointPrediction,
        modes: &[super::input::JointMode],
    ) -> Option<usize> {
        // The first most confident mode (normalising the confidences changes no order).
        let best = (0..modes.len()).fold(0, |b, m| if modes[m].confidence > modes[b].confidence { m } else { b });
        let history = self.cfg.track_history_samples;
        let last_step = self.cfg.step_configurations.iter().map(|s| s.measurement_step).max().unwrap_or(0);
        let others: Vec<&ObjectTrack> = scenario.objects.iter().filter(|o| o.states[history].valid).collect();
        for s in 0..=last_step {
            let ts = self.cfg.track_step(s);
            for (a, agent) in group.iter().enumerate() {
                let path = &modes[best].trajectories[a];
                let size: TrackState = agent.states[ts];
                let pred_box = OrientedBox {
                    x: path[s][0],
                    y: path[s][1],
                    length: size.length,
                    width: size.width,
                    heading: path_heading(path, s),
                };
                for other in others.iter().filter(|o| o.object_id != prediction.object_ids[a]) {
                    let st = other.states[ts];
                    if !st.valid {
                        continue;
                    }
                    let other_box =
                        OrientedBox { x: st.x, y: st.y, length: st.length, width: st.width, heading: st.heading };
                    if boxes_overlap(&pred_box, &other_box) {
                        return Some(s);
                    }
                }
            }
        }
        None
    }

    /// The numbers: a row per reported object type and measurement step.
    pub fn report(&self) -> MetricsReport {
        let mut breakdown = Vec::new();
        for (t, &object_type) in ObjectType::REPORTED.iter().enumerate() {
            for (s, step) in self.cfg.step_configurations.iter().enumerate() {
                let b = &self.buckets[t][s];
                let ap = |buckets: &[PrSamples; 8]| -> Option<f32> {
                    let aps: Vec<f32> =
                        buckets.iter().filter(|p| !p.samples.is_empty()).map(PrSamples::average_precision).collect();
                    (!aps.is_empty()).then(|| aps.iter().sum::<f32>() / aps.len() as f32)
                };
                let values = MetricValues {
                    min_ade: b.min_ade.value(),
                    min_fde: b.min_fde.value(),
                    miss_rate: b.miss_rate.value(),
                    overlap_rate: b.overlap_rate.value(),
                    map: ap(&b.map),
                    soft_map: ap(&b.soft_map),
                };
                breakdown.push(Breakdown {
                    object_type,
                    measurement_step: step.measurement_step,
                    n_groups: b.n_groups,
                    values,
                });
            }
        }
        let mean_of = |get: fn(&MetricValues) -> Option<f32>| -> Option<f32> {
            let vs: Vec<f32> = breakdown.iter().filter_map(|b| get(&b.values)).collect();
            (!vs.is_empty()).then(|| vs.iter().sum::<f32>() / vs.len() as f32)
        };
        let mean = MetricValues {
            min_ade: mean_of(|v| v.min_ade),
            min_fde: mean_of(|v| v.min_fde),
            miss_rate: mean_of(|v| v.miss_rate),
            overlap_rate: mean_of(|v| v.overlap_rate),
            map: mean_of(|v| v.map),
            soft_map: mean_of(|v| v.soft_map),
        };
        MetricsReport { breakdown, mean }
    }
}

/// Heading of a predicted path at step `s`: the forward segment at the start, the
/// backward one at the end, else the circular mean of the two.
fn path_heading(path: &[[f32; 2]], s: usize) -> f32 {
    let segment = |i: usize| (path[i + 1][1] - path[i][1]).atan2(path[i + 1][0] - path[i][0]);
    if path.len() < 2 {
        return 0.0;
    }
    if s == 0 {
        segment(0)
    } else if s + 1 >= path.len() {
        segment(path.len() - 2)
    } else {
        let (a, b) = (segment(s - 1), segment(s));
        (a.sin() + b.sin()).atan2(a.cos() + b.cos())
    }
}

/// Scores scenarios in one pass.
pub fn score(cfg: MotionMetricsConfig, scenarios: &[ScenarioPredictions]) -> Result<MetricsReport> {
    let mut acc = MetricsAccumulator::new(cfg)?;
    for s in scenarios {
        acc.add(s)?;
    }
    Ok(acc.report())
}
