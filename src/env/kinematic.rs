//! The seed's environment, Eq. 2: the blade and the fold move together,
//! `x' = x + v Ts`, and the force is the tissue's at `x'`.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::{Env, EpisodeCore, Obs, Step};
use crate::task::Task;
use crate::tissue::{Tissue, TissueState};

/// Kinematic retraction (seed Eq. 2). Microseconds per episode.
#[derive(Clone, Debug)]
pub struct KinematicEnv {
    core: EpisodeCore,
    tissue: Tissue,
    state: TissueState,
    x_m: f64,
}

impl KinematicEnv {
    /// An environment where the actual tissue is the nominal one.
    pub fn new(task: Task, tissue: Tissue) -> Self {
        Self::with_nominal(task, tissue.clone(), tissue)
    }

    /// An environment whose actual `tissue` may differ from the `nominal`
    /// one the reward's shaping and the observation's scale assume.
    pub fn with_nominal(task: Task, tissue: Tissue, nominal: Tissue) -> Self {
        let state = TissueState::new(&tissue);
        Self {
            core: EpisodeCore::new(task, nominal),
            tissue,
            state,
            x_m: 0.0,
        }
    }

    /// Replace the actual tissue (takes effect at the next reset).
    pub fn set_tissue(&mut self, tissue: Tissue) {
        self.state = TissueState::new(&tissue);
        self.tissue = tissue;
    }

    /// The actual tissue.
    pub fn tissue(&self) -> &Tissue {
        &self.tissue
    }

    /// Start an episode with a given target, m.
    pub fn reset_to(&mut self, x_d_m: f64) -> Obs {
        self.x_m = 0.0;
        self.state.reset();
        self.core.begin(x_d_m, 0.0, 0.0)
    }
}

impl Env for KinematicEnv {
    fn task(&self) -> &Task {
        self.core.task()
    }

    fn reset(&mut self, seed: u64) -> Obs {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let x_d = self.core.task().draw_target(&mut rng);
        self.reset_to(x_d)
    }

    #[inline]
    fn step(&mut self, action_m_s: f64) -> Step {
        let (v, fault) = self.core.clamp_action(action_m_s);
        let ts = self.core.task().ts_s;
        self.x_m += v * ts;
        let force = self.state.advance(&self.tissue, self.x_m, ts);
        self.core.finish_step(self.x_m, force, v, fault)
    }

    fn x_d_m(&self) -> f64 {
        self.core.x_d_m()
    }

    fn core(&self) -> &EpisodeCore {
        &self.core
    }
}
