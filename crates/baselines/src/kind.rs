//! The baselines by name, and one entry point for all of them.

use std::fmt;
use std::str::FromStr;

use nashformer_scene::Scenario;
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::lane_templates::{lane_templates, Templates};
use crate::prediction::JointPrediction;

/// Which baseline.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum BaselineKind {
    /// Constant velocity, one mode ([`crate::constant_velocity`]).
    Cv,
    /// Constant heading with three braking profiles per agent, six joint modes
    /// ([`crate::constant_heading_braking`]).
    CvBraking,
    /// Lane-graph routes with keep / slow / stop profiles, six joint templates per scene
    /// ([`crate::lane_templates()`]).
    LaneTemplates,
}

impl BaselineKind {
    /// Every baseline, in the order tables list them.
    pub const ALL: [BaselineKind; 3] = [BaselineKind::Cv, BaselineKind::CvBraking, BaselineKind::LaneTemplates];

    /// The name on the command line and in reports: `cv`, `cv-braking`, `lane-templates`.
    pub fn name(self) -> &'static str {
        match self {
            BaselineKind::Cv => "cv",
            BaselineKind::CvBraking => "cv-braking",
            BaselineKind::LaneTemplates => "lane-templates",
        }
    }
}

impl fmt::Display for BaselineKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for BaselineKind {
    type Err = Error;

    fn from_str(s: &str) -> Result<Self> {
        BaselineKind::ALL.into_iter().find(|k| k.name() == s).ok_or_else(|| Error::UnknownKind { given: s.into() })
    }
}

/// The joint modes of `kind` for the scenario's target pair (agents in
/// [`nashformer_scene::target_pair`] order), at most six.
///
/// `fitted` is used by `lane-templates` only; without it, [`Templates::default`].
pub fn predict(kind: BaselineKind, scenario: &Scenario, fitted: Option<&Templates>) -> Result<Vec<JointPrediction>> {
    match kind {
        BaselineKind::Cv => crate::cv::constant_velocity(scenario),
        BaselineKind::CvBraking => crate::braking::constant_heading_braking(scenario),
        BaselineKind::LaneTemplates => match fitted {
            Some(templates) => lane_templates(scenario, templates),
            None => lane_templates(scenario, &Templates::default()),
        },
    }
}
