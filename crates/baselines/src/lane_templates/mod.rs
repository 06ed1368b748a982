//! `lane-templates`: map-aware joint templates along the lane graph.
//!
//! Each target gets candidate routes ([`agent_routes`]: matched lanes followed through
//! `exit_lanes`, straightest first, a straight line when no lane is near), classed
//! straight / left / right ([`RouteClass`]), and three speed profiles along each
//! ([`ProfileKind`]: keep, slow, stop), rolled along the route by arc length. An
//! [`AgentTemplate`] is a (route class, profile): the straightest route of that class
//! with that profile. A [`JointTemplate`] pairs one per agent; [`fit_templates`] ranks
//! them by how often they are the nearest to the logged future, and [`lane_templates()`]
//! takes a scene's six modes from that ranking.

mod candidates;
mod fit;
mod routes;
mod templates;

pub use fit::fit_templates;
pub use routes::{agent_routes, Route};
pub use templates::{
    AgentTemplate, JointTemplate, LaneTemplateParams, ProfileKind, RouteClass, Templates, MAX_TEMPLATES,
};

use nashformer_scene::Scenario;

use crate::braking::BRAKING_MODES;
use crate::error::Result;
use crate::prediction::{JointPrediction, MAX_MODES};
use crate::start::target_starts;
use candidates::AgentCandidates;
use routes::LaneGraph;

/// The scene's joint modes, at most [`MAX_MODES`]:
///
/// 1. the ranked templates of `templates`, in order, that the scene has (both agents have
///    a route of the template's class), each with its confidence;
/// 2. while fewer than six, fill modes: the `cv-braking` pairs ([`BRAKING_MODES`], keep /
///    slow / stop for 0 / 1.5 / 3 m/s^2) along both agents' straightest routes, with
///    `cv-braking`'s confidences times the smallest confidence of step 1 (1 when step 1
///    took none), so that they rank below every fitted mode.
///
/// A mode within `params.duplicate_distance` at every step of one already taken (a
/// standing agent's profiles coincide) is skipped. [`Templates::default`] has no
/// templates: every mode is a fill mode.
pub fn lane_templates(scenario: &Scenario, templates: &Templates) -> Result<Vec<JointPrediction>> {
    templates.check()?;
    let (_, starts) = target_starts(scenario)?;
    let graph = LaneGraph::new(scenario);
    let candidates = starts.map(|s| AgentCandidates::new(&graph, &s, &templates.params));
    let mut modes = Modes { modes: Vec::new(), duplicate_distance: templates.params.duplicate_distance };
    for t in &templates.templates {
        if let (Some(a), Some(b)) = (candidates[0].trajectory(t.agents[0]), candidates[1].trajectory(t.agents[1])) {
            modes.push(t.confidence, a, b);
        }
    }
    let scale = modes.modes.iter().map(|m| m.confidence).reduce(f64::min).unwrap_or(1.0);
    for &([a, b], confidence) in &BRAKING_MODES {
        let [pa, pb] = [a, b].map(|i| ProfileKind::ALL[i]);
        modes.push(confidence * scale, candidates[0].straightest(pa), candidates[1].straightest(pb));
    }
    Ok(modes.modes)
}

/// The modes taken so far.
struct Modes {
    modes: Vec<JointPrediction>,
    duplicate_distance: f64,
}

impl Modes {
    /// Takes a mode unless six are taken or it repeats one.
    fn push(&mut self, confidence: f64, a: &[[f64; 2]], b: &[[f64; 2]]) {
        let near = |p: &[[f64; 2]], q: &[[f64; 2]]| {
            p.iter().zip(q).all(|(p, q)| (p[0] - q[0]).hypot(p[1] - q[1]) <= self.duplicate_distance)
        };
        let repeats = self.modes.iter().any(|m| near(&m.trajectories[0], a) && near(&m.trajectories[1], b));
        if self.modes.len() < MAX_MODES && !repeats {
            self.modes.push(JointPrediction { confidence, trajectories: [a.to_vec(), b.to_vec()] });
        }
    }
}
