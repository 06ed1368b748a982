//! One generated scene: a layout, two targets on conflicting routes with a shared
//! history, the drawn outcome, context traffic, as a WOMD `Scenario` plus its labels.

use std::collections::BTreeMap;

use nashformer_scene as ns;
use serde::{Deserialize, Serialize};

use crate::config::SimConfig;
use crate::game::{outcomes, Outcome, Player, N_FUTURE};
use crate::layout::{Layout, LayoutKind, Route};
use crate::motion::{simulate, Driver, LeaderTrack, Limits, MotionState, SpeedProfile, StopLine, DT};
use crate::path::{wrap, Path, P2};
use crate::rng::Rng;

/// History steps before the current one (WOMD: 10, the current step is 10).
pub const N_HISTORY: usize = 10;
/// Steps per scene (91).
pub const N_STEPS: usize = N_HISTORY + 1 + N_FUTURE;

/// One feasible outcome as the sidecar records it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OutcomeRecord {
    /// Its name.
    pub name: String,
    /// Its probability (all of a scene's sum to 1).
    pub probability: f64,
    /// Track id of the agent that passes the conflict point first, if they conflict.
    pub first: Option<i32>,
    /// Each target's route in this outcome: track id -> maneuver.
    pub routes: BTreeMap<String, String>,
    /// Each target's route as map lane ids, in driving order: track id -> lanes.
    pub lanes: BTreeMap<String, Vec<i64>>,
}

/// Interaction labels computed from the realised trajectories.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct InteractionLabels {
    /// `[yielding_id, other_id]` pairs.
    pub r#yield: Vec<[i32; 2]>,
    /// `[follower_id, leader_id]` pairs.
    pub follow: Vec<[i32; 2]>,
    /// Minimum time-to-collision of the target pair over the future (s), if on a collision course.
    pub min_ttc_s: Option<f32>,
    /// Each target's route: track id -> maneuver.
    pub routes: BTreeMap<String, String>,
}

/// The sidecar line of one scene.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SceneLabels {
    /// The scenario's id.
    pub scenario_id: String,
    /// The layout's name.
    pub layout: LayoutKind,
    /// The two target track ids.
    pub target_ids: [i32; 2],
    /// The drawn outcome's name.
    pub outcome: String,
    /// Every feasible outcome.
    pub outcomes: Vec<OutcomeRecord>,
    /// Labels of what happened.
    pub labels: InteractionLabels,
    /// The Boltzmann temperature of the scene.
    pub temperature: f64,
}

/// A scene and its labels.
#[derive(Debug, Clone)]
pub struct GeneratedScene {
    /// The WOMD scenario.
    pub scenario: ns::Scenario,
    /// Its sidecar labels.
    pub labels: SceneLabels,
}

impl GeneratedScene {
    /// Each target's world-frame positions after the current step (`[T, 2]`, in the labels'
    /// `target_ids` order): the scene's future, the drawn outcome's.
    pub fn target_futures(&self) -> [Vec<[f32; 2]>; 2] {
        let now = self.scenario.current_time_index;
        self.labels.target_ids.map(|id| {
            let track = self.scenario.tracks.iter().find(|t| t.id == id).expect("a generated scene holds its targets");
            track.states[now + 1..].iter().map(|s| [s.x as f32, s.y as f32]).collect()
        })
    }
}

/// An agent's full trajectory in the layout frame.
struct Agent {
    id: i32,
    object_type: ns::ObjectType,
    size: [f64; 3],
    /// Per step: position, heading, speed.
    states: Vec<([f64; 2], f64, f64)>,
    /// Per step: whether the agent is on the map (it is not once it drives past the end
    /// of its route, as WOMD agents leave the sensors' range).
    valid: Vec<bool>,
}

impl Agent {
    fn new(id: i32, object_type: ns::ObjectType, size: [f64; 3], states: Vec<([f64; 2], f64, f64)>) -> Self {
        let valid = vec![true; states.len()];
        Self { id, object_type, size, states, valid }
    }

    /// An agent driving `motion` along `path`, invalid where its front is past the path's end.
    fn on_path(id: i32, size: [f64; 3], path: &Path, motion: &[MotionState], rng: &mut Rng) -> Self {
        let mut agent = Self::new(id, ns::ObjectType::Vehicle, size, along(path, motion, rng));
        agent.valid = motion.iter().map(|m| m.s + size[0] / 2.0 <= path.length()).collect();
        agent
    }
}

fn vehicle_size(rng: &mut Rng) -> [f64; 3] {
    [rng.range(4.2, 5.2), rng.range(1.8, 2.1), rng.range(1.4, 1.9)]
}

/// Positions along `path` for motion states, with a small lane-keeping wobble.
fn along(path: &Path, motion: &[MotionState], rng: &mut Rng) -> Vec<([f64; 2], f64, f64)> {
    let mut lateral = rng.normal() * 0.05;
    motion
        .iter()
        .map(|m| {
            lateral = 0.95 * lateral + 0.015 * rng.normal();
            (path.offset_position(m.s, lateral), path.heading(m.s), m.v)
        })
        .collect()
}

/// Places a player so that, driving freely, it reaches arc length `target_s` about
/// `eta` s after the current step; returns its history and current state.
/// How a target enters the scene: arrival time (s after the current step) at its conflict
/// point if it drove freely, starting speed, desired speed, half its length.
struct Entry {
    eta: f64,
    v0: f64,
    desired: f64,
    half: f64,
}

fn place(routes: &[&Route], target_s: f64, entry: Entry, limits: &Limits, rng: &mut Rng) -> Option<Vec<MotionState>> {
    let Entry { eta, v0, desired, half } = entry;
    let start_s = target_s - half - v0 * (eta + N_HISTORY as f64 * DT);
    if start_s < 2.0 {
        return None;
    }
    // Until the routes part, the agent drives to the strictest of them.
    let profile = routes
        .iter()
        .map(|r| SpeedProfile::new(r.path(), desired, limits))
        .reduce(|a, b| a.min(&b))
        .expect("at least one route");
    let route = routes[0];
    let stops: Vec<StopLine> =
        route.stop_line.map(|s| StopLine { s, until: 0.0, hold_stopped: 1.0 }).into_iter().collect();
    let start = MotionState { s: start_s, v: v0.min(profile.at(start_s + half)), a: 0.0 };
    let history = simulate(
        start,
        N_HISTORY,
        &Driver { profile: &profile, half_length: half, stops: &stops, leader: None, limits },
        &mut || 0.1 * rng.normal(),
    );
    Some(history)
}

/// Salt of the stream that draws outcomes (separate from the one that builds the scene).
const DRAW_STREAM: u64 = 0x6472_6177;

/// Makes scene `index` of a run with `seed`. Deterministic in `(cfg, seed, index)`.
pub fn generate_scene(cfg: &SimConfig, seed: u64, index: u64) -> Result<GeneratedScene, crate::Error> {
    generate_scene_with_draw(cfg, seed, index, seed ^ DRAW_STREAM)
}

/// Like [`generate_scene`], but the outcome is drawn with its own `draw_seed`. A draw the
/// scene cannot hold (a target would leave the map) makes the generator start over with
/// another layout, so other draw seeds give the same layout, history and feasible outcomes
/// only where the first layout holds every draw; [`generate_scene_as`] gives the scene of
/// [`generate_scene`] with any of its outcomes.
pub fn generate_scene_with_draw(
    cfg: &SimConfig,
    seed: u64,
    index: u64,
    draw_seed: u64,
) -> Result<GeneratedScene, crate::Error> {
    generate(cfg, seed, index, draw_seed, None)
}

/// The scene of [`generate_scene`] (same map, history and context traffic) with the future
/// of `outcome`, one of its labels' `outcomes` by name, instead of the drawn one; its
/// labels' `outcome` is that name. What the benchmark's future could have been.
pub fn generate_scene_as(
    cfg: &SimConfig,
    seed: u64,
    index: u64,
    outcome: &str,
) -> Result<GeneratedScene, crate::Error> {
    generate(cfg, seed, index, seed ^ DRAW_STREAM, Some(outcome))
}

/// Scene `index`: attempts until one holds an interaction and its drawn outcome; with
/// `outcome`, the accepted attempt is built again with that outcome instead.
fn generate(
    cfg: &SimConfig,
    seed: u64,
    index: u64,
    draw_seed: u64,
    outcome: Option<&str>,
) -> Result<GeneratedScene, crate::Error> {
    let kind = cfg.layouts[index as usize % cfg.layouts.len()];
    let mut rng = Rng::new(seed, index);
    let mut draw_rng = Rng::new(draw_seed, index);
    const ATTEMPTS: usize = 50;
    for _attempt in 0..ATTEMPTS {
        let (mut again, mut draw_again) = (rng.clone(), draw_rng.clone());
        let Some(scene) = try_scene(cfg, kind, seed, index, &mut rng, &mut draw_rng, None) else {
            continue;
        };
        return match outcome {
            Some(name) if name != scene.labels.outcome => {
                try_scene(cfg, kind, seed, index, &mut again, &mut draw_again, Some(name))
                    .ok_or_else(|| crate::Error::UnknownOutcome { index, outcome: name.to_string() })
            }
            _ => Ok(scene),
        };
    }
    Err(crate::Error::NoInteraction { index, layout: kind.name(), attempts: ATTEMPTS })
}

fn try_scene(
    cfg: &SimConfig,
    kind: LayoutKind,
    seed: u64,
    index: u64,
    rng: &mut Rng,
    draw_rng: &mut Rng,
    outcome: Option<&str>,
) -> Option<GeneratedScene> {
    let limits = Limits::default();
    let layout = kind.build(rng);
    let &(mut app_a, mut app_b) = &layout.conflicting_approaches[rng.below(layout.conflicting_approaches.len())];
    if kind != LayoutKind::Merge && rng.chance(0.5) {
        std::mem::swap(&mut app_a, &mut app_b);
    }
    let choose_routes = |rng: &mut Rng, approach: usize| -> Vec<(usize, f64)> {
        let mut options = layout.routes_from(approach);
        let n = if options.len() > 1 && rng.chance(cfg.route_choice_probability) { 2 } else { 1 };
        let mut chosen = Vec::new();
        for _ in 0..n {
            chosen.push(options.remove(rng.below(options.len())));
        }
        let weights: Vec<f64> = chosen.iter().map(|_| rng.range(0.2, 1.0)).collect();
        let total: f64 = weights.iter().sum();
        chosen.into_iter().zip(weights).map(|(r, w)| (r, w / total)).collect()
    };
    let routes_a = choose_routes(rng, app_a);
    let routes_b = choose_routes(rng, app_b);
    // Place both by the first route pair that conflicts.
    let (ra0, rb0, (sa, sb)) =
        routes_a.iter().flat_map(|&(ra, _)| routes_b.iter().map(move |&(rb, _)| (ra, rb))).find_map(|(ra, rb)| {
            crate::path::conflict_point(layout.routes[ra].path(), layout.routes[rb].path(), 1.0).map(|c| (ra, rb, c))
        })?;
    let sizes = [vehicle_size(rng), vehicle_size(rng)];
    let desired = [
        layout.routes[ra0].speed_limit * rng.range(0.85, 1.05),
        layout.routes[rb0].speed_limit * rng.range(0.85, 1.05),
    ];
    let eta_a = rng.range(2.0, 5.5);
    // Arrival times close enough that either could go first.
    let spread = if kind == LayoutKind::Merge { 3.0 } else { 2.5 };
    let etas = [eta_a, (eta_a + rng.range(-spread, spread)).max(1.5)];
    let mut histories = Vec::new();
    for (k, (route, conflict_s)) in [(ra0, sa), (rb0, sb)].into_iter().enumerate() {
        let v0 = desired[k] * rng.range(0.75, 1.0);
        let options = [&routes_a, &routes_b][k];
        let mut candidates: Vec<&Route> = vec![&layout.routes[route]];
        candidates.extend(options.iter().filter(|&&(r, _)| r != route).map(|&(r, _)| &layout.routes[r]));
        let entry = Entry { eta: etas[k], v0, desired: desired[k], half: sizes[k][0] / 2.0 };
        histories.push(place(&candidates, conflict_s, entry, &limits, rng)?);
    }
    let players: Vec<Player> = [&routes_a, &routes_b]
        .iter()
        .enumerate()
        .map(|(k, routes)| Player {
            routes: routes.iter().map(|&(r, p)| (&layout.routes[r], p)).collect(),
            now: *histories[k].last().expect("history"),
            desired_speed: desired[k],
            half_length: sizes[k][0] / 2.0,
            half_width: sizes[k][1] / 2.0,
        })
        .collect();
    // Merge payoffs differ more between orders (the second must slot in behind at speed),
    // so their temperature scale is larger.
    let scale = if kind == LayoutKind::Merge { 3.0 } else { 1.0 };
    let temperature = scale * rng.log_range(cfg.temperature[0], cfg.temperature[1]);
    // Zipper merging is a courtesy more than a rule: a smaller right-of-way weight there.
    let right_of_way_weight = if kind == LayoutKind::Merge { 0.75 } else { 1.5 };
    let all = outcomes([&players[0], &players[1]], temperature, right_of_way_weight, &limits);
    // A real interaction: more than one outcome, and a conflict that is likely enough.
    let conflict_mass: f64 = all.iter().filter(|o| o.first.is_some()).map(|o| o.probability).sum();
    if all.len() < 2 || conflict_mass < 0.25 {
        return None;
    }
    let mut drawn = &all[draw_rng.weighted(&all.iter().map(|o| o.probability).collect::<Vec<_>>())];
    if let Some(name) = outcome {
        drawn = all.iter().find(|o| o.name == name)?;
    }
    // Everything after the draw uses a stream of its own, so that the context traffic is
    // the same whichever outcome was drawn.
    let mut context_rng = rng.clone();
    let rng = &mut context_rng;
    let route_of = |k: usize, o: &Outcome| players[k].routes[o.routes[k]].0;

    let ids = distinct_ids(rng, 2 + cfg.max_other_vehicles + cfg.max_pedestrians + 2);
    // Both targets driving an outcome, `None` where the scene cannot hold it: a target
    // must stay on the map for the whole scene, and the realised boxes must not touch
    // (the game's clash test is on lane centres).
    let targets = |o: &Outcome, rng: &mut Rng| -> Option<(Vec<Agent>, Vec<Vec<MotionState>>)> {
        let mut agents = Vec::new();
        let mut motions = Vec::new();
        for k in 0..2 {
            let mut motion = histories[k].clone();
            motion.extend_from_slice(&o.motion[k][1..]);
            let agent = Agent::on_path(ids[k], sizes[k], route_of(k, o).path(), &motion, rng);
            if agent.valid.iter().any(|v| !v) {
                return None;
            }
            agents.push(agent);
            motions.push(motion);
        }
        if (0..N_STEPS).any(|t| overlaps(&agents[0], &agents[1], t)) {
            return None;
        }
        Some((agents, motions))
    };
    // Which outcomes this scene can hold, each built from the same stream the drawn one
    // is: a drawn outcome it cannot hold sends the generator to another layout, so given
    // this map and history the future is one of these.
    let holds: Vec<bool> = all.iter().map(|o| targets(o, &mut rng.clone()).is_some()).collect();
    let (mut agents, motions) = targets(drawn, rng)?;
    // Followers behind the targets, in their lanes.
    let mut next_id = 2;
    for k in 0..2 {
        if !rng.chance(cfg.follower_probability) {
            continue;
        }
        let route = route_of(k, drawn);
        let lead = &motions[k];
        let size = vehicle_size(rng);
        let gap = lead[0].v * rng.range(1.2, 2.5) + 6.0;
        let start_s = lead[0].s - sizes[k][0] / 2.0 - size[0] / 2.0 - gap;
        if start_s < 1.0 {
            continue;
        }
        let leader = LeaderTrack {
            rear_s: lead.iter().map(|m| m.s - sizes[k][0] / 2.0).collect(),
            v: lead.iter().map(|m| m.v).collect(),
            virtual_leader: false,
        };
        let profile = SpeedProfile::new(route.path(), desired[k] * rng.range(0.95, 1.1), &limits);
        let stops: Vec<StopLine> =
            route.stop_line.map(|s| StopLine { s, until: 0.0, hold_stopped: 1.0 }).into_iter().collect();
        let motion = simulate(
            MotionState { s: start_s, v: lead[0].v, a: 0.0 },
            N_STEPS - 1,
            &Driver {
                profile: &profile,
                half_length: size[0] / 2.0,
                stops: &stops,
                leader: Some(&leader),
                limits: &limits,
            },
            &mut || 0.0,
        );
        agents.push(Agent::on_path(ids[next_id], size, route.path(), &motion, rng));
        next_id += 1;
    }
    add_other_traffic(&layout, cfg, rng, &ids, &mut next_id, &mut agents, [app_a, app_b]);
    drop_colliding_context(&mut agents);

    let labels_routes = |o: &Outcome| -> BTreeMap<String, String> {
        (0..2).map(|k| (ids[k].to_string(), route_of(k, o).maneuver.name().to_string())).collect()
    };
    let held_mass: f64 = all.iter().zip(&holds).filter(|(_, h)| **h).map(|(o, _)| o.probability).sum();
    let records: Vec<OutcomeRecord> = all
        .iter()
        .zip(&holds)
        .filter(|(_, h)| **h)
        .map(|(o, _)| OutcomeRecord {
            name: o.name.clone(),
            probability: o.probability / held_mass,
            first: o.first.map(|f| ids[f]),
            routes: labels_routes(o),
            lanes: (0..2).map(|k| (ids[k].to_string(), route_of(k, o).lanes.clone())).collect(),
        })
        .collect();
    let interaction = interaction_labels(&agents, ids[0], ids[1], drawn.first, labels_routes(drawn));
    let world = WorldFrame {
        rotation: rng.range(-std::f64::consts::PI, std::f64::consts::PI),
        offset: [rng.range(-3000.0, 3000.0), rng.range(-3000.0, 3000.0)],
        z: rng.range(-20.0, 60.0),
    };
    let scenario_id = format!("sim{seed:x}_{index:07}");
    let scenario = assemble(&scenario_id, &layout, &agents, &world, rng);
    Some(GeneratedScene {
        scenario,
        labels: SceneLabels {
            scenario_id,
            layout: kind,
            target_ids: [ids[0], ids[1]],
            outcome: drawn.name.clone(),
            outcomes: records,
            labels: interaction,
            temperature,
        },
    })
}

fn distinct_ids(rng: &mut Rng, n: usize) -> Vec<i32> {
    let mut ids: Vec<i32> = Vec::with_capacity(n);
    while ids.len() < n {
        let id = 100 + rng.below(99_900) as i32;
        if !ids.contains(&id) {
            ids.push(id);
        }
    }
    ids
}

/// Vehicles leaving the junction on routes the targets do not use, parked cars on the
/// shoulder, pedestrians on the sidewalks.
fn add_other_traffic(
    layout: &Layout,
    cfg: &SimConfig,
    rng: &mut Rng,
    ids: &[i32],
    next_id: &mut usize,
    agents: &mut Vec<Agent>,
    target_approaches: [usize; 2],
) {
    let limits = Limits::default();
    let n_vehicles = rng.below(cfg.max_other_vehicles + 1);
    for _ in 0..n_vehicles {
        if *next_id >= ids.len() {
            return;
        }
        let size = vehicle_size(rng);
        if rng.chance(0.4) {
            // Parked on the shoulder of a random lane.
            let lane = &layout.lanes[rng.below(layout.lanes.len())];
            if lane.interpolating || lane.path.length() < 40.0 {
                continue;
            }
            let s = rng.range(10.0, lane.path.length() - 20.0);
            let p = lane.path.offset_position(s, -layout.parking_offset);
            let h = lane.path.heading(s);
            let parked = vec![(p, h, 0.0); N_STEPS];
            agents.push(Agent::new(ids[*next_id], ns::ObjectType::Vehicle, [size[0], size[1] * 0.95, size[2]], parked));
        } else {
            let candidates: Vec<&Route> =
                layout.routes.iter().filter(|r| !target_approaches.contains(&r.approach)).collect();
            if candidates.is_empty() {
                continue;
            }
            let route = candidates[rng.below(candidates.len())];
            // Already past the junction (or, on a highway lane, anywhere along it).
            let s0 = if route.maneuver == crate::layout::Maneuver::Through {
                rng.range(5.0, route.path().length() * 0.5)
            } else {
                route.path().length()
                    - rng.range(60.0, 80.0).min(route.path().length() - route.junction_entry - 5.0).max(5.0)
            };
            let desired = route.speed_limit * rng.range(0.85, 1.05);
            let profile = SpeedProfile::new(route.path(), desired, &limits);
            let motion = simulate(
                MotionState { s: s0, v: desired * 0.9, a: 0.0 },
                N_STEPS - 1,
                &Driver { profile: &profile, half_length: size[0] / 2.0, stops: &[], leader: None, limits: &limits },
                &mut || 0.0,
            );
            agents.push(Agent::on_path(ids[*next_id], size, route.path(), &motion, rng));
        }
        *next_id += 1;
    }
    if layout.kind == LayoutKind::Merge {
        return;
    }
    for _ in 0..rng.below(cfg.max_pedestrians + 1) {
        if *next_id >= ids.len() {
            return;
        }
        let lane = &layout.lanes[rng.below(layout.lanes.len())];
        if lane.interpolating {
            continue;
        }
        let offset = -(layout.lane_width / 2.0 + layout.lane_width / 2.0 + 2.5 + 1.5);
        let speed = rng.range(1.0, 1.6) * if rng.chance(0.5) { 1.0 } else { -1.0 };
        let s0 = rng.range(10.0, lane.path.length() - 10.0);
        let states = (0..N_STEPS)
            .map(|t| {
                let s = s0 + speed * t as f64 * DT;
                let h = lane.path.heading(s) + if speed < 0.0 { std::f64::consts::PI } else { 0.0 };
                (lane.path.offset_position(s, offset), wrap(h), speed.abs())
            })
            .collect();
        agents.push(Agent::new(ids[*next_id], ns::ObjectType::Pedestrian, [0.6, 0.6, 1.7], states));
        *next_id += 1;
    }
}

fn overlaps(a: &Agent, b: &Agent, t: usize) -> bool {
    use nashformer_metrics::womd::{boxes_overlap, OrientedBox};
    if !(a.valid[t] && b.valid[t]) {
        return false;
    }
    let bx = |g: &Agent| {
        let (p, h, _) = g.states[t];
        OrientedBox {
            x: p[0] as f32,
            y: p[1] as f32,
            length: g.size[0] as f32,
            width: g.size[1] as f32,
            heading: h as f32,
        }
    };
    boxes_overlap(&bx(a), &bx(b))
}

/// Removes context agents (never the two targets) whose box ever overlaps another's.
fn drop_colliding_context(agents: &mut Vec<Agent>) {
    let mut k = 2;
    while k < agents.len() {
        let clash =
            (0..agents.len()).filter(|&j| j != k).any(|j| (0..N_STEPS).any(|t| overlaps(&agents[k], &agents[j], t)));
        if clash {
            agents.remove(k);
        } else {
            k += 1;
        }
    }
}

/// Labels of what happened. The targets' yield comes from the drawn outcome (who passes
/// the conflict point of their routes first), which holds even when the second reaches
/// it after the 8 s horizon; follows and the TTC come from the post-hoc labelers of the
/// metrics crate on the realised futures.
fn interaction_labels(
    agents: &[Agent],
    id_a: i32,
    id_b: i32,
    first: Option<usize>,
    routes: BTreeMap<String, String>,
) -> InteractionLabels {
    use nashformer_metrics::coverage::{follow_label, min_ttc, FollowLabel, InteractionConfig};
    let cfg = InteractionConfig::default();
    let future = |g: &Agent| -> Vec<f32> {
        g.states[N_HISTORY..].iter().flat_map(|(p, _, _)| [p[0] as f32, p[1] as f32]).collect()
    };
    let (fa, fb) = (future(&agents[0]), future(&agents[1]));
    let dt = DT as f32;
    let yields = match first {
        Some(0) => vec![[id_b, id_a]],
        Some(_) => vec![[id_a, id_b]],
        None => vec![],
    };
    let mut follows = Vec::new();
    for i in 0..agents.len() {
        for j in (i + 1)..agents.len() {
            if agents[i].object_type != ns::ObjectType::Vehicle || agents[j].object_type != ns::ObjectType::Vehicle {
                continue;
            }
            if i >= 2 && j >= 2 {
                continue;
            }
            match follow_label(&future(&agents[i]), &future(&agents[j]), dt, &cfg) {
                FollowLabel::FirstFollows => follows.push([agents[i].id, agents[j].id]),
                FollowLabel::SecondFollows => follows.push([agents[j].id, agents[i].id]),
                FollowLabel::None => {}
            }
        }
    }
    InteractionLabels { r#yield: yields, follow: follows, min_ttc_s: min_ttc(&fa, &fb, dt, &cfg), routes }
}

/// Where the layout frame sits in the world.
struct WorldFrame {
    rotation: f64,
    offset: [f64; 2],
    z: f64,
}

impl WorldFrame {
    fn point(&self, p: P2) -> ns::Point3 {
        let (s, c) = self.rotation.sin_cos();
        ns::Point3 { x: self.offset[0] + c * p[0] - s * p[1], y: self.offset[1] + s * p[0] + c * p[1], z: self.z }
    }

    fn points(&self, ps: &[P2]) -> Vec<ns::Point3> {
        ps.iter().map(|&p| self.point(p)).collect()
    }
}

fn assemble(id: &str, layout: &Layout, agents: &[Agent], world: &WorldFrame, rng: &mut Rng) -> ns::Scenario {
    let mut order: Vec<usize> = (0..agents.len()).collect();
    for i in (1..order.len()).rev() {
        order.swap(i, rng.below(i + 1));
    }
    let tracks: Vec<ns::Track> = order
        .iter()
        .map(|&k| {
            let g = &agents[k];
            let states = g
                .states
                .iter()
                .zip(&g.valid)
                .map(|(&(p, h, v), &valid)| {
                    if !valid {
                        return ns::ObjectState::default();
                    }
                    let w = world.point(p);
                    let heading = wrap(h + world.rotation);
                    ns::ObjectState {
                        x: w.x,
                        y: w.y,
                        z: world.z + g.size[2] / 2.0,
                        length: g.size[0] as f32,
                        width: g.size[1] as f32,
                        height: g.size[2] as f32,
                        heading: ns::normalize_angle(heading as f32),
                        vx: (v * heading.cos()) as f32,
                        vy: (v * heading.sin()) as f32,
                        valid,
                    }
                })
                .collect();
            ns::Track { id: g.id, object_type: g.object_type, states }
        })
        .collect();
    let index_of = |agent: usize| order.iter().position(|&k| k == agent).expect("every agent has a track");
    let sdc = if agents.len() > 2 && agents[2..].iter().any(|g| g.object_type == ns::ObjectType::Vehicle) {
        let k = (2..agents.len()).find(|&k| agents[k].object_type == ns::ObjectType::Vehicle).expect("checked");
        index_of(k)
    } else {
        index_of(0)
    };
    let mut map_features: Vec<ns::MapFeature> = layout
        .lanes
        .iter()
        .map(|l| ns::MapFeature {
            id: l.id,
            kind: ns::MapFeatureKind::Lane(ns::Lane {
                speed_limit_mph: (l.speed_limit / 0.44704 * 10.0).round() / 10.0,
                lane_type: l.lane_type,
                interpolating: l.interpolating,
                polyline: world.points(l.path.points()),
                entry_lanes: l.entry.clone(),
                exit_lanes: l.exit.clone(),
                ..Default::default()
            }),
        })
        .collect();
    let mut next = 5000;
    let mut push = |kind: ns::MapFeatureKind, features: &mut Vec<ns::MapFeature>| {
        features.push(ns::MapFeature { id: next, kind });
        next += 1;
    };
    for (t, pts) in &layout.road_lines {
        push(
            ns::MapFeatureKind::RoadLine(ns::RoadLine { line_type: *t, polyline: world.points(&dense(pts)) }),
            &mut map_features,
        );
    }
    for (t, pts) in &layout.road_edges {
        push(
            ns::MapFeatureKind::RoadEdge(ns::RoadEdge { edge_type: *t, polyline: world.points(&dense(pts)) }),
            &mut map_features,
        );
    }
    for (p, lanes) in &layout.stop_signs {
        push(
            ns::MapFeatureKind::StopSign(ns::StopSign { lanes: lanes.clone(), position: world.point(*p) }),
            &mut map_features,
        );
    }
    for poly in &layout.crosswalks {
        push(ns::MapFeatureKind::Crosswalk(world.points(poly)), &mut map_features);
    }
    ns::Scenario {
        id: id.to_string(),
        timestamps: (0..N_STEPS).map(|t| t as f64 * DT).collect(),
        current_time_index: N_HISTORY,
        tracks,
        map_features,
        dynamic_map_states: vec![ns::DynamicMapState::default(); N_STEPS],
        sdc_track_index: Some(sdc),
        tracks_to_predict: vec![
            ns::RequiredPrediction { track_index: index_of(0), difficulty: 0 },
            ns::RequiredPrediction { track_index: index_of(1), difficulty: 0 },
        ],
        objects_of_interest: vec![agents[0].id, agents[1].id],
    }
}

/// A painted line or kerb resampled at 0.9 m: dense enough for tokenizers that break
/// polylines at 1 m gaps, half the points of the lanes' 0.5 m.
fn dense(points: &[P2]) -> Vec<P2> {
    if points.len() < 2 {
        return points.to_vec();
    }
    Path::new(points, 0.9).points().to_vec()
}
