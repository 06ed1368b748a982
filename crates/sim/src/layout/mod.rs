//! Road layouts: lanes with topology, lines, edges, stop signs and crosswalks, and the
//! routes agents can drive through them. Built in a local frame (the junction at the
//! origin); the scene places it in the world.

mod four_way;
mod merge;
mod t_junction;

pub use four_way::four_way;
pub use merge::merge;
pub use t_junction::t_junction;

use serde::{Deserialize, Serialize};

use crate::path::{Path, P2};
use crate::rng::Rng;

/// Point spacing of every lane and route (m).
pub const SPACING: f64 = 0.5;

/// The layouts the generator knows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LayoutKind {
    /// A four-way unsignalized intersection of two two-lane roads.
    FourWay,
    /// A major road with right of way and a minor road with a stop sign.
    TJunction,
    /// A highway on-ramp merging into the right lane.
    Merge,
}

impl LayoutKind {
    /// All layouts.
    pub const ALL: [LayoutKind; 3] = [LayoutKind::FourWay, LayoutKind::TJunction, LayoutKind::Merge];

    /// The snake_case name (`four_way`, `t_junction`, `merge`).
    pub fn name(self) -> &'static str {
        match self {
            LayoutKind::FourWay => "four_way",
            LayoutKind::TJunction => "t_junction",
            LayoutKind::Merge => "merge",
        }
    }

    /// The layout with this name.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|k| k.name() == name)
    }

    /// A random instance of this layout.
    pub fn build(self, rng: &mut Rng) -> Layout {
        match self {
            LayoutKind::FourWay => four_way(rng),
            LayoutKind::TJunction => t_junction(rng),
            LayoutKind::Merge => merge(rng),
        }
    }
}

/// What a route does at the junction.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Maneuver {
    /// Goes straight through.
    Straight,
    /// Turns left.
    Left,
    /// Turns right.
    Right,
    /// Merges from a ramp.
    Merge,
    /// Stays in its highway lane.
    Through,
}

impl Maneuver {
    /// The snake_case name.
    pub fn name(self) -> &'static str {
        match self {
            Maneuver::Straight => "straight",
            Maneuver::Left => "left",
            Maneuver::Right => "right",
            Maneuver::Merge => "merge",
            Maneuver::Through => "through",
        }
    }
}

/// A lane centreline of the map.
#[derive(Debug, Clone)]
pub struct LaneGeom {
    /// Map feature id.
    pub id: i64,
    /// The centreline.
    pub path: Path,
    /// Speed limit (m/s).
    pub speed_limit: f64,
    /// WOMD lane type code (1 freeway, 2 surface street).
    pub lane_type: i32,
    /// A connector through the junction.
    pub interpolating: bool,
    /// Lanes flowing in.
    pub entry: Vec<i64>,
    /// Lanes flowing out.
    pub exit: Vec<i64>,
}

/// A drivable route: a chain of lanes from an entry to an exit.
#[derive(Debug, Clone)]
pub struct Route {
    /// The lanes driven, in order.
    pub lanes: Vec<i64>,
    /// The lanes' centrelines, joined into [`Route::path`] when first needed (a layout
    /// has many routes and a scene drives few).
    pub parts: Vec<Path>,
    joined: std::cell::OnceCell<Path>,
    /// What it does at the junction.
    pub maneuver: Maneuver,
    /// Which approach (arm) it enters from.
    pub approach: usize,
    /// Whether it has right of way over crossing traffic (major road, highway).
    pub has_priority: bool,
    /// Arc length of a stop sign's stop line on the path, if the approach has one.
    pub stop_line: Option<f64>,
    /// Where the route enters the junction (arc length): the end of its approach lane.
    pub junction_entry: f64,
    /// Speed limit of the approach (m/s).
    pub speed_limit: f64,
    /// Tightest turn speed: the path's speed limit from curvature is computed from this.
    pub lane_width: f64,
}

/// A built layout.
#[derive(Debug, Clone)]
pub struct Layout {
    /// Which layout.
    pub kind: LayoutKind,
    /// Lane width (m).
    pub lane_width: f64,
    /// Lane centrelines.
    pub lanes: Vec<LaneGeom>,
    /// Painted lines: (WOMD road-line type code, points).
    pub road_lines: Vec<(i32, Vec<P2>)>,
    /// Kerbs: (WOMD road-edge type code, points).
    pub road_edges: Vec<(i32, Vec<P2>)>,
    /// Stop signs: position and controlled lane ids.
    pub stop_signs: Vec<(P2, Vec<i64>)>,
    /// Crosswalk polygons.
    pub crosswalks: Vec<Vec<P2>>,
    /// Every route.
    pub routes: Vec<Route>,
    /// Pairs of approaches whose routes can conflict: the targets come from these.
    pub conflicting_approaches: Vec<(usize, usize)>,
    /// Offset (m, to the right of a lane centre, positive) where parked cars stand.
    pub parking_offset: f64,
}

impl Route {
    /// A route over the given lanes.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        lanes: Vec<i64>,
        parts: Vec<Path>,
        maneuver: Maneuver,
        approach: usize,
        has_priority: bool,
        stop_line: Option<f64>,
        speed_limit: f64,
        lane_width: f64,
    ) -> Self {
        let junction_entry = parts[0].length();
        Self {
            lanes,
            parts,
            joined: std::cell::OnceCell::new(),
            maneuver,
            approach,
            has_priority,
            stop_line,
            junction_entry,
            speed_limit,
            lane_width,
        }
    }

    /// The joined centreline.
    pub fn path(&self) -> &Path {
        self.joined.get_or_init(|| Path::join(&self.parts.iter().collect::<Vec<_>>(), SPACING))
    }
}

impl Layout {
    /// The routes entering from an approach.
    pub fn routes_from(&self, approach: usize) -> Vec<usize> {
        (0..self.routes.len()).filter(|&r| self.routes[r].approach == approach).collect()
    }

    /// The lane with an id.
    pub fn lane(&self, id: i64) -> &LaneGeom {
        self.lanes.iter().find(|l| l.id == id).expect("lane ids come from the layout")
    }
}

/// Miles per hour to metres per second.
pub fn mph(v: f64) -> f64 {
    v * 0.44704
}
