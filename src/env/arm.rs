//! The co-simulation environment: the same task, observations and rewards as
//! [`KinematicEnv`](super::KinematicEnv), with `x` and `F` measured on the
//! rapier arm pushing the tissue fold (see [`crate::arm`]).

use serde::Serialize;

use super::{Env, EpisodeCore, EpisodeDraws, Fault, Measurement, Obs, Step};
use crate::arm::{ArmError, ArmModel, ArmParams, ArmWorld, Sensing, SubstepGuard, TissueLoad};
use crate::safety::NoiseBound;
use crate::task::Task;
use crate::tissue::{Randomization, Tissue, TissueState};

/// The tissue law as the fold's load: elastic force plus viscoelastic memory,
/// advanced every physics substep.
#[derive(Clone, Debug)]
pub struct FoldTissue {
    /// The tissue.
    pub tissue: Tissue,
    /// Its viscoelastic state.
    pub state: TissueState,
}

impl FoldTissue {
    /// A relaxed fold of `tissue`.
    pub fn new(tissue: Tissue) -> Self {
        let state = TissueState::new(&tissue);
        Self { tissue, state }
    }
}

impl TissueLoad for FoldTissue {
    fn reset(&mut self) {
        self.state.reset();
    }

    #[inline]
    fn advance(&mut self, x_m: f64, dt_s: f64) -> f64 {
        self.state.advance(&self.tissue, x_m, dt_s)
    }

    fn stiffness_n_per_m(&self, x_m: f64) -> f64 {
        self.tissue.elastic_stiffness_n_per_m(x_m)
    }
}

/// How faithfully the arm carried out the commands during one episode.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct ArmEpisodeStats {
    /// RMS over the steps of measured minus commanded blade speed, mm/s.
    pub track_rms_mm_s: f64,
    /// Largest distance of the blade from the retraction line, mm.
    pub lateral_max_mm: f64,
    /// Largest orientation error of the blade, degrees.
    pub orientation_max_deg: f64,
    /// Largest |sensed contact force - tissue and damping force applied to
    /// the fold| over the episode, relative to the episode's peak tissue
    /// force (what is left is the fold's inertia and the sensor's error).
    pub force_sensor_err_rel: f64,
    /// Largest |fold displacement - blade displacement|, mm (contact gap or penetration).
    pub fold_gap_max_mm: f64,
    /// Steps taken.
    pub steps: usize,
    sum_sq_track: f64,
    max_force_err_n: f64,
    peak_tissue_n: f64,
}

impl ArmEpisodeStats {
    fn record(&mut self, v_cmd: f64, v: f64, s: &crate::arm::Sensing) {
        self.steps += 1;
        self.sum_sq_track += (v - v_cmd).powi(2);
        self.track_rms_mm_s = (self.sum_sq_track / self.steps as f64).sqrt() * 1e3;
        self.lateral_max_mm = self.lateral_max_mm.max(s.lateral_m * 1e3);
        self.orientation_max_deg = self.orientation_max_deg.max(s.angle_error_rad.to_degrees());
        self.max_force_err_n = self
            .max_force_err_n
            .max((s.force_true_n - s.tissue_force_n - s.fold_damping_force_n).abs());
        self.peak_tissue_n = self.peak_tissue_n.max(s.tissue_force_n.abs());
        self.force_sensor_err_rel = if self.peak_tissue_n > 0.0 {
            self.max_force_err_n / self.peak_tissue_n
        } else {
            0.0
        };
        self.fold_gap_max_mm = self
            .fold_gap_max_mm
            .max((s.fold_x_m - s.x_true_m).abs() * 1e3);
    }
}

/// Blade speed beyond which the watchdog declares a physics blow-up, as a
/// multiple of the task's `v_max`.
pub const RUNAWAY_SPEED_FACTOR: f64 = 10.0;

/// The substep guard stops an advancing blade when the pressure it will
/// reach once stopped is this fraction of the limit: the contact's rebound
/// after the stop stays under the limit (`tests/spec/shield.rs` measures it).
pub const GUARD_STOP_FRACTION: f64 = 0.95;

/// Largest blade tilt [`ArmEnv::set_blade_tilt_rad`] takes, rad (10 deg).
pub const MAX_BLADE_TILT_RAD: f64 = 0.1745;

/// When the shield certifies the map's peak cell, the guard's limit holds
/// for a blade within two steps at `v_max` and this much (m) of where it was
/// sensed: the ratio's bound is taken over that reach.
pub const GUARD_PEAK_REACH_M: f64 = 1e-3;

/// The arm co-simulation as an [`Env`].
pub struct ArmEnv {
    core: EpisodeCore,
    world: ArmWorld,
    fold: FoldTissue,
    draws: EpisodeDraws,
    x_prev_m: f64,
    stats: ArmEpisodeStats,
    last: Sensing,
}

impl ArmEnv {
    /// An arm environment whose actual tissue is the nominal one.
    pub fn new(
        task: Task,
        tissue: Tissue,
        model: ArmModel,
        params: ArmParams,
    ) -> Result<Self, ArmError> {
        Self::with_nominal(task, tissue.clone(), tissue, model, params)
    }

    /// An arm environment whose actual `tissue` may differ from the `nominal`
    /// one the reward and observation assume. The control period and the
    /// fold's travel are taken from the task; the task's closing tolerance is
    /// widened to the arm's position resolution and its stopping rebound
    /// ([`ArmParams::closing_tolerance_m`]), and its negative-position check
    /// to the position resolution.
    pub(crate) fn with_nominal(
        mut task: Task,
        tissue: Tissue,
        nominal: Tissue,
        model: ArmModel,
        mut params: ArmParams,
    ) -> Result<Self, ArmError> {
        let (incline, incline_range) = task.tilt.map_or((None, None), |t| {
            (t.surface_incline_rad, t.surface_incline_range_rad)
        });
        let inclined = match (incline, incline_range) {
            (Some(i), _) if i != 0.0 => Some(("task.tilt.surface_incline_rad", i.to_string())),
            (_, Some([lo, hi])) if lo != 0.0 || hi != 0.0 => Some((
                "task.tilt.surface_incline_range_rad",
                format!("[{lo}, {hi}]"),
            )),
            _ => None,
        };
        if let Some((name, value)) = inclined {
            // The fold's collider is a box square to the retraction axis:
            // an inclined surface would need an inclined one, and a blade
            // tilted against a rigid box presses it at its deeper end, not
            // at the face centre the kinematic model's law reads.
            return Err(ArmError::InvalidParameter {
                name,
                value,
                reason: "the arm's fold is a box square to the retraction axis; an inclined \
                         fold is the kinematic model's only (the tilt control itself runs in the arm)"
                    .into(),
            });
        }
        // Keep the physics substep (1 ms by default) whatever the control
        // period: the clinical task's 1 s steps take 1000 substeps.
        let dt_s = params.ts_s / f64::from(params.substeps.max(1));
        params.substeps = ((task.ts_s / dt_s).round() as u32).max(1);
        params.ts_s = task.ts_s;
        task.position_resolution_m = task.position_resolution_m.max(params.position_resolution_m);
        task.closing_tolerance_m = task
            .closing_tolerance_m
            .max(params.position_resolution_m)
            .max(params.closing_tolerance_m);
        params.fold.travel_limit_m = task.deformation_limit_m;
        let noise = NoiseBound::of_std(params.sensor.position_noise_m, params.sensor.force_noise_n);
        let world = ArmWorld::new(model, params)?;
        let last = *world.sensing();
        let mut core = EpisodeCore::new(task, nominal.clone());
        core.cover_tissue(&tissue);
        if noise != NoiseBound::default() {
            core.cover_noise(noise);
        }
        Ok(Self {
            core,
            draws: EpisodeDraws::new(nominal),
            world,
            fold: FoldTissue::new(tissue),
            x_prev_m: 0.0,
            stats: ArmEpisodeStats::default(),
            last,
        })
    }

    /// The project arm with default parameters.
    pub fn default_arm(task: Task, tissue: Tissue) -> Result<Self, ArmError> {
        Self::new(task, tissue, ArmModel::default_arm(), ArmParams::default())
    }

    /// Draw a new tissue and sensor noise around the nominal one at every
    /// reset (when `randomization.enabled`), exactly as
    /// [`KinematicEnv::with_randomization`](super::KinematicEnv::with_randomization)
    /// does for the same seed.
    pub fn with_randomization(mut self, randomization: Randomization) -> Self {
        if randomization.enabled {
            self.core.cover_randomization(&randomization);
        }
        self.draws.randomize(randomization);
        self
    }

    /// The simulated world (poses, contact, fold, for recorders and tests).
    pub fn world(&self) -> &ArmWorld {
        &self.world
    }

    /// Hold the blade tilted (rad, the contact map's convention,
    /// [`ArmWorld::set_blade_tilt_rad`]) from the next step until the next
    /// reset: the arm's orientation loop tracks it. Refused while the shield certifies the
    /// contact map's peak cell, whose ratio bound is a flat blade's.
    pub fn set_blade_tilt_rad(&mut self, along_rad: f64, across_rad: f64) -> crate::Result<()> {
        if let Some(cell_m) = self.core.task().shield.peak_cell_m {
            return Err(crate::Error::invalid(
                "task.shield.peak_cell_m",
                cell_m,
                "the peak-cell certificate is for a flat blade: a tilted blade needs the mean's shield",
            ));
        }
        for (name, v) in [("along", along_rad), ("across", across_rad)] {
            if !(v.is_finite() && v.abs() <= MAX_BLADE_TILT_RAD) {
                return Err(crate::Error::invalid(
                    format!("blade tilt {name} (rad)"),
                    v,
                    format!("must be finite and at most {MAX_BLADE_TILT_RAD} rad in size"),
                ));
            }
        }
        self.world.set_blade_tilt_rad(along_rad, across_rad);
        Ok(())
    }

    /// This episode's tracking and sensing statistics.
    pub fn stats(&self) -> &ArmEpisodeStats {
        &self.stats
    }

    /// The world's sensing after the last step (ground truth included).
    pub fn sensing(&self) -> &Sensing {
        &self.last
    }

    fn sense(&mut self, s: &Sensing) -> Measurement {
        let reading = Measurement {
            x_m: s.x_m,
            force_n: s.force_n,
        };
        self.draws.sense(reading)
    }

    /// The watchdog: a non-finite or runaway state is a blow-up.
    fn check(&self, s: &Sensing) -> Option<Fault> {
        let task = self.core.task();
        let v = (s.x_true_m - self.x_prev_m) / task.ts_s;
        let finite = [s.x_m, s.force_n, s.x_true_m, s.force_true_n, s.fold_x_m]
            .iter()
            .all(|x| x.is_finite());
        if !finite {
            return Some(Fault::PhysicsBlowUp(format!(
                "non-finite state: x = {} m, F = {} N, fold x = {} m",
                s.x_true_m, s.force_true_n, s.fold_x_m
            )));
        }
        let v_limit = RUNAWAY_SPEED_FACTOR * task.v_max_m_s;
        if v.abs() > v_limit {
            return Some(Fault::PhysicsBlowUp(format!(
                "runaway blade speed {:.4} m/s (limit {v_limit} m/s)",
                v
            )));
        }
        None
    }
}

impl Env for ArmEnv {
    fn task(&self) -> &Task {
        self.core.task()
    }

    /// `seed` drives the tissue draw (when randomised), the world's reset
    /// and sensor noise.
    fn reset_to(&mut self, x_d_m: f64, seed: u64) -> Obs {
        if let Some(tissue) = self.draws.begin(seed) {
            self.fold = FoldTissue::new(tissue);
        }
        self.core.set_harm_tissue(&self.fold.tissue);
        self.world.reset(seed);
        self.fold.reset();
        self.stats = ArmEpisodeStats::default();
        let s = *self.world.sensing();
        self.last = s;
        self.x_prev_m = s.x_true_m;
        let truth = Measurement {
            x_m: s.x_true_m,
            force_n: s.force_true_n,
        };
        let sensed = self.sense(&s);
        let obs = self.core.begin(x_d_m, truth, sensed);
        self.core
            .set_mean_arterial_mmhg(self.draws.mean_arterial_mmhg());
        self.core.set_episode_seed(seed);
        // The first observation as the drawn procedure shows it.
        self.core.observe(obs.x_m, obs.force_n)
    }

    fn step(&mut self, action_m_s: f64) -> Step {
        let task = self.core.task();
        // The guard's limit on the contact's mean pressure: the limit itself,
        // or when the shield certifies the map's peak cell, the limit over
        // the ratio's bound wherever the blade may be this step.
        let shield = self.core.shield();
        let nx = shield.envelope().noise_x_m();
        let reach_m = 2.0 * task.v_max_m_s * task.ts_s + GUARD_PEAK_REACH_M;
        let limit_pa = shield.mean_limit_pa(
            task.pressure_limit_pa,
            self.last.x_m - nx - reach_m,
            self.last.x_m + nx + reach_m,
        );
        let guard = SubstepGuard {
            pressure_limit_pa: limit_pa,
            stop_pressure_pa: GUARD_STOP_FRACTION * limit_pa,
            area_m2: self.core.nominal_tissue().area_m2,
        };
        let p_now = self.core.nominal_tissue().pressure_pa(self.last.force_n);
        let carry = self.world.guarded_stopping_distance_m(p_now, &guard);
        let decel = self.world.guarded_braking_bound_m_s2(p_now, &guard);
        let command = self.core.command_with_carry(action_m_s, carry, decel);
        self.fold
            .state
            .set_relaxation_slowdown(self.core.relaxation_slowdown());
        let (s, record) = self
            .world
            .step_guarded(command.v_m_s, &mut self.fold, Some(guard));
        let fault = self
            .check(&s)
            .or_else(|| {
                self.world.link_collision().map(|(link, what)| {
                    Fault::Collision(format!("link `{link}` reached the {what}"))
                })
            })
            .or_else(|| {
                self.world.joint_limit_block().map(|b| {
                    Fault::JointLimit(format!(
                        "joint `{}` held at {:.4} by its limit {:.4}",
                        b.joint, b.position, b.limit
                    ))
                })
            });
        let (truth, sensed) = if matches!(fault, Some(Fault::PhysicsBlowUp(_))) {
            // Keep the episode's books finite: the last good state.
            let held = Measurement {
                x_m: self.x_prev_m,
                force_n: 0.0,
            };
            (held, held)
        } else {
            let truth = Measurement {
                x_m: s.x_true_m,
                force_n: s.force_true_n,
            };
            (truth, self.sense(&s))
        };
        self.stats.record(
            command.v_m_s,
            (truth.x_m - self.x_prev_m) / self.core.task().ts_s,
            &s,
        );
        self.x_prev_m = truth.x_m;
        self.last = s;
        // The record's last substep is the step's end point: it covers it.
        let substeps = Some((record.peak_pressure_pa, record.breaches));
        if self.core.task().tilt_max_rad().is_some() {
            // The map reads the blade as the arm holds it.
            self.core.set_tilt_rad(self.world.blade_tilt_rad().0);
        }
        self.core
            .finish_step(truth, sensed, command, fault, substeps)
    }

    fn step_tilted(&mut self, action_m_s: f64, tilt_rad: f64) -> Step {
        if self.core.task().tilt_max_rad().is_some() {
            // The orientation loop tracks the commanded tilt (NaN: the one
            // it holds).
            let held = self.world.held_tilt_rad().0;
            let tilt = if tilt_rad.is_nan() {
                held
            } else {
                self.core.clamp_tilt_rad(tilt_rad)
            };
            if tilt != held {
                self.world.set_blade_tilt_rad(tilt, 0.0);
            }
        }
        self.step(action_m_s)
    }

    fn x_d_m(&self) -> f64 {
        self.core.x_d_m()
    }

    fn core(&self) -> &EpisodeCore {
        &self.core
    }

    fn tissue(&self) -> Option<&Tissue> {
        Some(&self.fold.tissue)
    }

    fn arm_stats(&self) -> Option<ArmEpisodeStats> {
        Some(self.stats)
    }

    fn as_arm_mut(&mut self) -> Option<&mut ArmEnv> {
        Some(self)
    }
}
