//! The seed's environment, Eq. 2: the blade and the fold move together,
//! `x' = x + v Ts`, and the force is the tissue's at `x'`.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::{Env, EpisodeCore, Measurement, Obs, Step};
use crate::task::Task;
use crate::tissue::{Randomization, SensorNoise, Tissue, TissueState};

/// Kinematic retraction (seed Eq. 2). Microseconds per episode.
#[derive(Clone, Debug)]
pub struct KinematicEnv {
    core: EpisodeCore,
    nominal: Tissue,
    tissue: Tissue,
    state: TissueState,
    randomization: Option<Randomization>,
    noise: SensorNoise,
    rng: ChaCha8Rng,
    x_m: f64,
}

impl KinematicEnv {
    /// An environment whose tissue is `tissue`, every episode.
    pub fn new(task: Task, tissue: Tissue) -> Self {
        let state = TissueState::new(&tissue);
        Self {
            core: EpisodeCore::new(task, tissue.clone()),
            nominal: tissue.clone(),
            tissue,
            state,
            randomization: None,
            noise: SensorNoise::default(),
            rng: ChaCha8Rng::seed_from_u64(0),
            x_m: 0.0,
        }
    }

    /// Draw a new tissue and sensor noise around the nominal one at every
    /// reset (when `randomization.enabled`). The reward's shaping and the
    /// observation's scale keep assuming the nominal tissue.
    pub fn with_randomization(mut self, randomization: Randomization) -> Self {
        self.randomization = randomization.enabled.then_some(randomization);
        self
    }

    /// Use `tissue` from the next reset on (until a randomised draw replaces it).
    pub fn set_tissue(&mut self, tissue: Tissue) {
        self.state = TissueState::new(&tissue);
        self.tissue = tissue;
    }

    /// Start an episode with a given target, m (the tissue is drawn from
    /// `seed` when randomised).
    pub fn reset_to(&mut self, x_d_m: f64, seed: u64) -> Obs {
        self.rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5eed_5eed);
        if let Some(r) = &self.randomization {
            let (tissue, noise) = r.draw(&mut self.rng, &self.nominal);
            self.set_tissue(tissue);
            self.noise = noise;
        }
        self.x_m = 0.0;
        self.state.reset();
        let truth = Measurement::default();
        self.core.begin(x_d_m, truth, truth)
    }
}

impl Env for KinematicEnv {
    fn task(&self) -> &Task {
        self.core.task()
    }

    fn reset(&mut self, seed: u64) -> Obs {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let x_d = self.core.task().draw_target(&mut rng);
        self.reset_to(x_d, seed)
    }

    #[inline]
    fn step(&mut self, action_m_s: f64) -> Step {
        let command = self.core.command(action_m_s);
        let ts = self.core.task().ts_s;
        self.x_m += command.v_m_s * ts;
        let force_n = self.state.advance(&self.tissue, self.x_m, ts);
        let truth = Measurement {
            x_m: self.x_m,
            force_n,
        };
        let sensed = truth.sensed(&self.noise, &mut self.rng);
        self.core.finish_step(truth, sensed, command, None)
    }

    fn x_d_m(&self) -> f64 {
        self.core.x_d_m()
    }

    fn core(&self) -> &EpisodeCore {
        &self.core
    }

    fn tissue(&self) -> Option<&Tissue> {
        Some(&self.tissue)
    }
}
