//! The policy interface the evaluation runner drives. It lives in the core so that the simulator
//! and the neural policies depend on it without depending on each other.

/// One camera's image at a control step.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct CameraImage {
    /// Camera name (`top`).
    pub name: String,
    /// Rows.
    pub height: usize,
    /// Columns.
    pub width: usize,
    /// `height × width × 3` RGB bytes, top row first.
    pub rgb: Vec<u8>,
}

/// What a policy sees at one control step.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Observation {
    /// Control steps since the reset (0 at the first call).
    pub step: usize,
    /// Proprioception: ALOHA's 14-D joint positions with normalised grippers.
    pub qpos: Vec<f64>,
    /// Joint velocities.
    pub qvel: Vec<f64>,
    /// Object poses (privileged; replay and scripted policies use them, learned ones need not).
    pub env_state: Vec<f64>,
    /// Camera images, when the runner renders them (image policies).
    pub images: Vec<CameraImage>,
}

/// A controller for one rollout at a time. `act` returns the action to execute now; a policy that
/// predicts chunks decides itself how to execute them (queue, temporal ensembling, …).
pub trait Policy: Send {
    /// Short name for reports.
    fn name(&self) -> String;
    /// Called before each episode with its index; clears any queue or ensemble.
    fn reset(&mut self, episode: usize) -> Result<(), String>;
    /// The action for this step.
    fn act(&mut self, observation: &Observation) -> Result<Vec<f64>, String>;
}
