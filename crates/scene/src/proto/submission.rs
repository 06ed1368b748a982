//! `motion_submission.proto`: a Waymo Open Motion challenge submission
//! (`MotionChallengeSubmission` and the predictions it holds).

/// `MotionChallengeSubmission.SubmissionType.INTERACTION_PREDICTION`.
pub const INTERACTION_PREDICTION: i32 = 2;

/// `MotionChallengeSubmission.SubmissionType.MOTION_PREDICTION`.
pub const MOTION_PREDICTION: i32 = 1;

#[derive(Clone, PartialEq, prost::Message)]
pub struct MotionChallengeSubmission {
    #[prost(message, repeated, tag = "1")]
    pub scenario_predictions: Vec<ChallengeScenarioPredictions>,
    #[prost(int32, optional, tag = "2")]
    pub submission_type: Option<i32>,
    #[prost(string, optional, tag = "3")]
    pub account_name: Option<String>,
    #[prost(string, optional, tag = "4")]
    pub unique_method_name: Option<String>,
    #[prost(string, repeated, tag = "5")]
    pub authors: Vec<String>,
    #[prost(string, optional, tag = "6")]
    pub affiliation: Option<String>,
    #[prost(string, optional, tag = "7")]
    pub description: Option<String>,
    #[prost(string, optional, tag = "8")]
    pub method_link: Option<String>,
    #[prost(bool, optional, tag = "9")]
    pub uses_lidar_data: Option<bool>,
    #[prost(bool, optional, tag = "10")]
    pub uses_camera_data: Option<bool>,
    #[prost(bool, optional, tag = "11")]
    pub uses_public_model_pretraining: Option<bool>,
    #[prost(string, optional, tag = "12")]
    pub num_model_parameters: Option<String>,
    #[prost(string, repeated, tag = "13")]
    pub public_model_names: Vec<String>,
}

#[derive(Clone, PartialEq, prost::Message)]
pub struct ChallengeScenarioPredictions {
    #[prost(string, optional, tag = "1")]
    pub scenario_id: Option<String>,
    #[prost(message, optional, tag = "2")]
    pub single_predictions: Option<PredictionSet>,
    #[prost(message, optional, tag = "3")]
    pub joint_prediction: Option<JointPrediction>,
}

#[derive(Clone, PartialEq, prost::Message)]
pub struct PredictionSet {
    #[prost(message, repeated, tag = "1")]
    pub predictions: Vec<SingleObjectPrediction>,
}

#[derive(Clone, PartialEq, prost::Message)]
pub struct SingleObjectPrediction {
    #[prost(int32, optional, tag = "1")]
    pub object_id: Option<i32>,
    #[prost(message, repeated, tag = "2")]
    pub trajectories: Vec<ScoredTrajectory>,
}

#[derive(Clone, PartialEq, prost::Message)]
pub struct ScoredTrajectory {
    #[prost(message, optional, tag = "1")]
    pub trajectory: Option<Trajectory>,
    #[prost(float, optional, tag = "2")]
    pub confidence: Option<f32>,
}

#[derive(Clone, PartialEq, prost::Message)]
pub struct JointPrediction {
    #[prost(message, repeated, tag = "1")]
    pub joint_trajectories: Vec<ScoredJointTrajectory>,
}

#[derive(Clone, PartialEq, prost::Message)]
pub struct ScoredJointTrajectory {
    #[prost(message, repeated, tag = "2")]
    pub trajectories: Vec<ObjectTrajectory>,
    #[prost(float, optional, tag = "3")]
    pub confidence: Option<f32>,
}

#[derive(Clone, PartialEq, prost::Message)]
pub struct ObjectTrajectory {
    #[prost(int32, optional, tag = "1")]
    pub object_id: Option<i32>,
    #[prost(message, optional, tag = "2")]
    pub trajectory: Option<Trajectory>,
}

#[derive(Clone, PartialEq, prost::Message)]
pub struct Trajectory {
    #[prost(float, repeated, packed = "true", tag = "2")]
    pub center_x: Vec<f32>,
    #[prost(float, repeated, packed = "true", tag = "3")]
    pub center_y: Vec<f32>,
}
