//! The interaction game: the feasible joint outcomes of the two targets, realised as
//! trajectories, their payoffs, and the Boltzmann choice among them.

use crate::layout::{Maneuver, Route};
use crate::motion::{drivable, simulate, Driver, LeaderTrack, Limits, MotionState, SpeedProfile, StopLine};
use crate::path::{conflict_point, dist};

/// Future steps simulated after the current one.
pub const N_FUTURE: usize = 80;

/// How the agent that goes second does it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Variant {
    /// Enters 0.3 s after the first agent clears the conflict zone.
    Tight,
    /// Leaves a comfortable 1.5 s gap.
    Gap,
    /// Comes to a full stop first and waits at least 1 s.
    Stop,
}

impl Variant {
    const ALL: [Variant; 3] = [Variant::Tight, Variant::Gap, Variant::Stop];

    fn name(self) -> &'static str {
        match self {
            Variant::Tight => "tight",
            Variant::Gap => "gap",
            Variant::Stop => "stop",
        }
    }

    fn release(self) -> (f64, f64) {
        match self {
            Variant::Tight => (0.3, 0.0),
            Variant::Gap => (1.5, 0.0),
            Variant::Stop => (1.0, 1.0),
        }
    }

    /// At a merge the second agent slots in behind the first: the variants are time
    /// headways (tight 0.6 s, gap 1.5 s, wide 2.5 s) instead of a held line.
    fn merge_headway(self) -> (&'static str, f64) {
        match self {
            Variant::Tight => ("tight", 0.6),
            Variant::Gap => ("gap", 1.5),
            Variant::Stop => ("wide", 2.5),
        }
    }
}

/// One target agent as the game sees it.
#[derive(Debug, Clone)]
pub struct Player<'a> {
    /// Its candidate routes with prior preferences (summing to 1).
    pub routes: Vec<(&'a Route, f64)>,
    /// Its state at the current step (arc length along any of its routes: they share the approach).
    pub now: MotionState,
    /// Desired speed (m/s).
    pub desired_speed: f64,
    /// Half its length (m).
    pub half_length: f64,
    /// Half its width (m).
    pub half_width: f64,
}

impl Player<'_> {
    fn profiles(&self, limits: &Limits) -> Vec<SpeedProfile> {
        self.routes.iter().map(|(r, _)| SpeedProfile::new(r.path(), self.desired_speed, limits)).collect()
    }
}

/// A realised joint outcome.
#[derive(Debug, Clone)]
pub struct Outcome {
    /// Its name, e.g. `a_first_gap` or `a_left_b_straight:b_first_stop`.
    pub name: String,
    /// Index of each player's route in its `routes`.
    pub routes: [usize; 2],
    /// Which player passes the conflict point first (`None`: the paths do not conflict).
    pub first: Option<usize>,
    /// Each player's future motion, `[N_FUTURE + 1]` from the current step.
    pub motion: [Vec<MotionState>; 2],
    /// Joint payoff.
    pub payoff: f64,
    /// Boltzmann probability.
    pub probability: f64,
}

/// The conflict zone of two routes: arc lengths of the conflict point on each, and
/// whether the paths run together after it (a merge).
#[derive(Debug, Clone, Copy)]
struct Conflict {
    s: [f64; 2],
    merges: bool,
}

fn find_conflict(a: &Route, b: &Route) -> Option<Conflict> {
    let (sa, sb) = conflict_point(a.path(), b.path(), 1.0)?;
    let ahead = 10.0;
    let merges = dist(a.path().position(sa + ahead), b.path().position(sb + ahead)) < 1.0;
    Some(Conflict { s: [sa, sb], merges })
}

/// Stop lines every realisation of a route keeps (stop signs: stand still 1 s).
fn base_stops(route: &Route) -> Vec<StopLine> {
    route.stop_line.map(|s| StopLine { s, until: 0.0, hold_stopped: 1.0 }).into_iter().collect()
}

fn free_motion(p: &Player, route: &Route, profile: &SpeedProfile, limits: &Limits) -> Vec<MotionState> {
    simulate(
        p.now,
        N_FUTURE,
        &Driver { profile, half_length: p.half_length, stops: &base_stops(route), leader: None, limits },
        &mut || 0.0,
    )
}

/// The first step at which the player's rear has passed the conflict zone.
fn clear_step(motion: &[MotionState], conflict_s: f64, half_length: f64, zone: f64) -> Option<usize> {
    motion.iter().position(|m| m.s - half_length > conflict_s + zone)
}

/// Whether two players' boxes ever come within `margin` of touching (a conservative
/// circle-pair test along each box's length).
fn boxes_clash(a: (&Route, &[MotionState], &Player), b: (&Route, &[MotionState], &Player), margin: f64) -> bool {
    let discs = |route: &Route, m: &MotionState, p: &Player| {
        let h = route.path().heading(m.s);
        let c = route.path().position(m.s);
        let offset = (p.half_length - p.half_width).max(0.0);
        [-offset, 0.0, offset].map(|d| [c[0] + d * h.cos(), c[1] + d * h.sin()])
    };
    a.1.iter().zip(b.1).any(|(ma, mb)| {
        let (da, db) = (discs(a.0, ma, a.2), discs(b.0, mb, b.2));
        let reach = a.2.half_width + b.2.half_width + margin;
        da.iter().any(|p| db.iter().any(|q| dist(*p, *q) < reach))
    })
}

/// Payoff weights.
const W_PROGRESS: f64 = 3.0;
const W_ACCEL: f64 = 0.25;
const W_JERK: f64 = 0.02;
const W_SAFETY: f64 = 2.0;

fn agent_payoff(motion: &[MotionState], speed_limit: f64) -> f64 {
    let n = motion.len() - 1;
    let progress = (motion[n].s - motion[0].s) / (speed_limit * n as f64 * crate::motion::DT);
    let accel = motion.iter().map(|m| m.a * m.a).sum::<f64>() / motion.len() as f64;
    let jerk = motion.windows(2).map(|w| ((w[1].a - w[0].a) / crate::motion::DT).powi(2)).sum::<f64>() / n as f64;
    W_PROGRESS * progress - W_ACCEL * accel - W_JERK * jerk
}

/// Which player has right of way on this pair of routes: the one whose route has
/// priority (major road, highway); between equals, the one not turning left across the
/// other; then the one that would arrive first.
fn right_of_way(routes: [&Route; 2], free_arrival: [f64; 2]) -> usize {
    match (routes[0].has_priority, routes[1].has_priority) {
        (true, false) => return 0,
        (false, true) => return 1,
        _ => {}
    }
    match (routes[0].maneuver == Maneuver::Left, routes[1].maneuver == Maneuver::Left) {
        (true, false) => return 1,
        (false, true) => return 0,
        _ => {}
    }
    usize::from(free_arrival[1] < free_arrival[0])
}

/// Every feasible joint outcome of the two players, with probabilities: each pair of
/// routes has the product of the players' route priors (their intents), shared among
/// its outcomes by a Boltzmann choice over their payoffs at `temperature`. Empty when
/// none is feasible.
pub fn outcomes(players: [&Player; 2], temperature: f64, right_of_way_weight: f64, limits: &Limits) -> Vec<Outcome> {
    let mut out: Vec<Outcome> = Vec::new();
    let mut route_prior: Vec<f64> = Vec::new();
    let profiles = [players[0].profiles(limits), players[1].profiles(limits)];
    let uncertain = players.iter().any(|p| p.routes.len() > 1);
    for (ia, &(ra, prior_a)) in players[0].routes.iter().enumerate() {
        for (ib, &(rb, prior_b)) in players[1].routes.iter().enumerate() {
            let prefix =
                if uncertain { format!("a_{}_b_{}:", ra.maneuver.name(), rb.maneuver.name()) } else { String::new() };
            let route = [ra, rb];
            let free = [
                free_motion(players[0], ra, &profiles[0][ia], limits),
                free_motion(players[1], rb, &profiles[1][ib], limits),
            ];
            let prior = prior_a * prior_b;
            if !(drivable(ra.path(), &free[0]) && drivable(rb.path(), &free[1])) {
                // A route the history cannot take at its speed (a turn from too fast).
                continue;
            }
            let Some(conflict) = find_conflict(ra, rb) else {
                if !boxes_clash((ra, &free[0], players[0]), (rb, &free[1], players[1]), 0.3) {
                    let payoff = agent_payoff(&free[0], ra.speed_limit) + agent_payoff(&free[1], rb.speed_limit);
                    route_prior.push(prior);
                    out.push(Outcome {
                        name: format!("{prefix}no_conflict"),
                        routes: [ia, ib],
                        first: None,
                        motion: free,
                        payoff,
                        probability: 0.0,
                    });
                }
                continue;
            };
            let zone = ra.lane_width / 2.0 + 1.0;
            let arrival = |k: usize| {
                let p = players[k];
                free[k]
                    .iter()
                    .position(|m| m.s + p.half_length >= conflict.s[k] - zone)
                    .map_or(f64::INFINITY, |i| i as f64)
            };
            let priority = right_of_way(route, [arrival(0), arrival(1)]);
            let mut seen: Vec<(usize, Vec<MotionState>)> = Vec::new();
            for leader in [0, 1] {
                let follower = 1 - leader;
                let (pl, pf) = (players[leader], players[follower]);
                let leader_motion = free[leader].clone();
                let clear = clear_step(&leader_motion, conflict.s[leader], pl.half_length, zone)
                    .map_or(f64::INFINITY, |i| i as f64 * crate::motion::DT);
                for variant in Variant::ALL {
                    let (gap, hold) = variant.release();
                    let mut stops = base_stops(route[follower]);
                    let line = conflict.s[follower] - zone;
                    let mut follower_limits = *limits;
                    let variant_name = if conflict.merges {
                        let (name, headway) = variant.merge_headway();
                        follower_limits.headway = headway;
                        name
                    } else {
                        stops.push(StopLine { s: line, until: clear + gap, hold_stopped: hold });
                        variant.name()
                    };
                    // At a merge the leader is projected onto the follower's path by its
                    // distance to the merge point, before and after it.
                    let leader_track = conflict.merges.then(|| LeaderTrack {
                        rear_s: leader_motion
                            .iter()
                            .map(|m| conflict.s[follower] + (m.s - conflict.s[leader]) - pl.half_length)
                            .collect(),
                        v: leader_motion.iter().map(|m| m.v).collect(),
                        virtual_leader: true,
                    });
                    let profile = &profiles[follower][[ia, ib][follower]];
                    let follower_motion = simulate(
                        pf.now,
                        N_FUTURE,
                        &Driver {
                            profile,
                            half_length: pf.half_length,
                            stops: &stops,
                            leader: leader_track.as_ref(),
                            limits: &follower_limits,
                        },
                        &mut || 0.0,
                    );
                    let clear = if conflict.merges {
                        leader_motion
                            .iter()
                            .position(|m| m.s - pl.half_length > conflict.s[leader])
                            .map_or(f64::INFINITY, |i| i as f64 * crate::motion::DT)
                    } else {
                        clear
                    };
                    let line = if conflict.merges { conflict.s[follower] - 0.6 } else { line };
                    // The follower must not have entered the zone before the leader cleared it.
                    let entered = follower_motion.iter().position(|m| m.s + pf.half_length > line + 0.6);
                    if entered.is_some_and(|i| (i as f64 * crate::motion::DT) < clear)
                        || !drivable(route[follower].path(), &follower_motion)
                    {
                        continue;
                    }
                    let motion = if leader == 0 {
                        [leader_motion.clone(), follower_motion]
                    } else {
                        [follower_motion, leader_motion.clone()]
                    };
                    if boxes_clash((ra, &motion[0], players[0]), (rb, &motion[1], players[1]), 0.2) {
                        continue;
                    }
                    // Variants that realise the same motion are one outcome.
                    let duplicate = seen.iter().any(|(l, m)| {
                        *l == leader && m.iter().zip(&motion[follower]).all(|(x, y)| (x.s - y.s).abs() < 0.3)
                    });
                    if duplicate {
                        continue;
                    }
                    seen.push((leader, motion[follower].clone()));
                    let follower_arrives = entered.map_or(f64::INFINITY, |i| i as f64 * crate::motion::DT);
                    let pet = (follower_arrives - clear).max(0.0);
                    let mut payoff =
                        agent_payoff(&motion[0], ra.speed_limit) + agent_payoff(&motion[1], rb.speed_limit);
                    payoff -= W_SAFETY * (-pet / 1.0).exp();
                    if leader != priority {
                        payoff -= right_of_way_weight;
                    }
                    route_prior.push(prior);
                    out.push(Outcome {
                        name: format!("{prefix}{}_first_{variant_name}", ["a", "b"][leader]),
                        routes: [ia, ib],
                        first: Some(leader),
                        motion,
                        payoff,
                        probability: 0.0,
                    });
                }
            }
        }
    }
    // Within each route pair, a Boltzmann choice; across pairs, the route priors, renormalised
    // over the pairs that have a feasible outcome.
    let mut prior_mass = 0.0;
    let mut seen_pairs: Vec<[usize; 2]> = Vec::new();
    for (o, &prior) in out.iter().zip(&route_prior) {
        if !seen_pairs.contains(&o.routes) {
            seen_pairs.push(o.routes);
            prior_mass += prior;
        }
    }
    for pair in &seen_pairs {
        let members: Vec<usize> = (0..out.len()).filter(|&i| out[i].routes == *pair).collect();
        let best = members.iter().map(|&i| out[i].payoff).fold(f64::NEG_INFINITY, f64::max);
        let total: f64 = members.iter().map(|&i| ((out[i].payoff - best) / temperature).exp()).sum();
        for &i in &members {
            out[i].probability = route_prior[i] / prior_mass * ((out[i].payoff - best) / temperature).exp() / total;
        }
    }
    out
}
