//! One agent's candidate trajectories: the straightest route of each class with each
//! profile.

use super::routes::{routes, LaneGraph};
use super::templates::{AgentTemplate, LaneTemplateParams, ProfileKind, RouteClass};
use crate::path::roll;
use crate::start::AgentStart;

/// An agent's trajectory along each of its routes with each profile.
pub(crate) struct AgentCandidates {
    /// Per [`RouteClass::ALL`]: the index of the straightest route of that class.
    by_class: [Option<usize>; 3],
    /// `[n_routes][ProfileKind::ALL.len()]` trajectories of `N_FUTURE_STEPS` points, routes
    /// ranked straightest first (at least one).
    trajectories: Vec<Vec<Vec<[f64; 2]>>>,
}

impl AgentCandidates {
    pub(crate) fn new(graph: &LaneGraph, start: &AgentStart, params: &LaneTemplateParams) -> Self {
        let routes = routes(graph, start, params);
        let by_class =
            RouteClass::ALL.map(|c| routes.iter().position(|r| RouteClass::of(r.heading_change, params) == c));
        let trajectories = routes
            .iter()
            .map(|route| {
                ProfileKind::ALL
                    .iter()
                    .map(|kind| {
                        let profile = kind.speed_profile(start.speed(), params);
                        roll(&route.path, route.start_arc, route.lateral, &profile)
                    })
                    .collect()
            })
            .collect();
        Self { by_class, trajectories }
    }

    /// The templates the agent has (a route of the class exists), in type order.
    pub(crate) fn available(&self) -> impl Iterator<Item = AgentTemplate> + '_ {
        RouteClass::ALL
            .into_iter()
            .filter(|&c| self.by_class[class_index(c)].is_some())
            .flat_map(|route| ProfileKind::ALL.map(|profile| AgentTemplate { route, profile }))
    }

    /// The trajectory of a template, `None` when the agent has no route of its class.
    pub(crate) fn trajectory(&self, template: AgentTemplate) -> Option<&[[f64; 2]]> {
        let route = self.by_class[class_index(template.route)]?;
        Some(&self.trajectories[route][profile_index(template.profile)])
    }

    /// The trajectory along the straightest route (rank 0) with a profile.
    pub(crate) fn straightest(&self, profile: ProfileKind) -> &[[f64; 2]] {
        &self.trajectories[0][profile_index(profile)]
    }
}

fn class_index(class: RouteClass) -> usize {
    RouteClass::ALL.iter().position(|&c| c == class).unwrap_or(0)
}

fn profile_index(profile: ProfileKind) -> usize {
    ProfileKind::ALL.iter().position(|&p| p == profile).unwrap_or(0)
}
