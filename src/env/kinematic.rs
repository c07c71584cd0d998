//! The seed's environment, Eq. 2: the blade and the fold move together,
//! `x' = x + v Ts`, and the force is the tissue's at `x'`.

use super::{Env, EpisodeCore, EpisodeDraws, Measurement, Obs, Step};
use crate::arm::FoldParams;
use crate::task::Task;
use crate::tissue::{Randomization, Tissue, TissueState};

/// Kinematic retraction (seed Eq. 2). Microseconds per episode.
#[derive(Clone, Debug)]
pub struct KinematicEnv {
    core: EpisodeCore,
    tissue: Tissue,
    state: TissueState,
    draws: EpisodeDraws,
    x_m: f64,
    /// The arm fold whose viscous damping joins the tissue's force, if any.
    damping: Option<FoldParams>,
}

impl KinematicEnv {
    /// An environment whose tissue is `tissue`, every episode.
    pub fn new(task: Task, tissue: Tissue) -> Self {
        let state = TissueState::new(&tissue);
        Self {
            core: EpisodeCore::new(task, tissue.clone()),
            draws: EpisodeDraws::new(tissue.clone()),
            tissue,
            state,
            x_m: 0.0,
            damping: None,
        }
    }

    /// The arm fold's viscous damping force joins the tissue's: the force
    /// on the blade gains `c(x) v`, `c` the fold's damping at the tissue's
    /// elastic tangent stiffness there (`FoldParams::damping_n_s_m_at`,
    /// `docs/fold_damping.md`) and `v` the step's speed, as the arm's fold
    /// joint carries it. Off in the seed's model (Eq. 2 has none).
    pub fn with_fold_damping(mut self, fold: FoldParams) -> Self {
        self.damping = Some(fold);
        self
    }

    /// Draw a new tissue and sensor noise around the nominal one at every
    /// reset (when `randomization.enabled`). The reward's shaping and the
    /// observation's scale keep assuming the nominal tissue.
    pub fn with_randomization(mut self, randomization: Randomization) -> Self {
        if randomization.enabled {
            self.core.cover_randomization(&randomization);
        }
        self.draws.randomize(randomization);
        self
    }

    /// The tissue the blade really meets is `tissue`, and the shield is not
    /// told: a model that is wrong (a patient outside the configured range).
    /// Replaced by a randomised draw at the next reset when randomised.
    pub fn with_actual_tissue(mut self, tissue: Tissue) -> Self {
        self.set_tissue(tissue);
        self
    }

    /// Use `tissue` from the next reset on (until a randomised draw replaces
    /// it), widening the shield's envelope to it.
    pub fn use_tissue(&mut self, tissue: Tissue) {
        self.core.cover_tissue(&tissue);
        self.set_tissue(tissue);
    }

    fn set_tissue(&mut self, tissue: Tissue) {
        self.state = TissueState::new(&tissue);
        self.tissue = tissue;
    }
}

impl Env for KinematicEnv {
    fn task(&self) -> &Task {
        self.core.task()
    }

    /// The tissue is drawn from `seed` when randomised.
    fn reset_to(&mut self, x_d_m: f64, seed: u64) -> Obs {
        if let Some(tissue) = self.draws.begin(seed) {
            self.set_tissue(tissue);
        }
        self.core.set_harm_tissue(&self.tissue);
        self.x_m = 0.0;
        self.state.reset();
        let truth = Measurement::default();
        let obs = self.core.begin(x_d_m, truth, truth);
        self.core
            .set_mean_arterial_mmhg(self.draws.mean_arterial_mmhg());
        self.core.set_episode_seed(seed);
        // The first observation as the drawn procedure shows it.
        self.core.observe(obs.x_m, obs.force_n)
    }

    #[inline]
    fn step(&mut self, action_m_s: f64) -> Step {
        let command = self.core.command(action_m_s);
        let ts = self.core.task().ts_s;
        // A retreat leaves the fold at its rest position, not below it.
        let x_before_m = self.x_m;
        self.x_m = (self.x_m + command.v_m_s * ts).max(0.0);
        self.state
            .set_relaxation_slowdown(self.core.relaxation_slowdown());
        // The tissue is compressed by the blade's position less the drift
        // of the fold's rest position (0 but with the literature's drift).
        let compression_m = (self.x_m - self.core.rest_offset_m()).max(0.0);
        let mut force_n = self.state.advance(&self.tissue, compression_m, ts);
        if let Some(d) = &self.damping {
            // The fold moves with the blade; the contact cannot pull.
            let v_m_s = (self.x_m - x_before_m) / ts;
            let c = d.damping_n_s_m_at(self.tissue.elastic_stiffness_n_per_m(compression_m));
            force_n = (force_n + c * v_m_s).max(0.0);
        }
        let truth = Measurement {
            x_m: self.x_m,
            force_n,
        };
        let sensed = self.draws.sense(truth);
        self.core.finish_step(truth, sensed, command, None, None)
    }

    fn step_tilted(&mut self, action_m_s: f64, tilt_rad: f64) -> Step {
        // The kinematic blade takes its tilt at once.
        let tilt = self.core.clamp_tilt_rad(tilt_rad);
        self.core.set_tilt_rad(tilt);
        self.step(action_m_s)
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
