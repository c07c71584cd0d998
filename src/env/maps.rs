//! What an episode's shield covers and the contact-map tables the step
//! reads: the envelope widened to the tissues, ranges and sensors met, the
//! peak cell's ratio, the worst region's harm maps and the tilt table.

use super::core::EpisodeCore;
use crate::safety::{NoiseBound, PeakRatio, SafetyEnvelope, Shield};
use crate::task::Task;
use crate::tissue::{Randomization, Tissue};

/// Depth the peak cell's ratio is tabulated to beyond the deformation
/// limit and one step at `v_max`, m: the sensors' bound and the arm's
/// stopping distance fit in it.
const PEAK_RATIO_EXTRA_DEPTH_M: f64 = 5e-3;

/// The peak cell's ratio over `tissues` (and `randomization`'s range) when
/// `task` has the shield certify the peak cell; the unit ratio otherwise.
pub(super) fn peak_ratio(
    task: &Task,
    tissues: &[&Tissue],
    randomization: Option<&Randomization>,
) -> PeakRatio {
    let Some(cell_m) = task.shield.peak_cell_m else {
        return PeakRatio::unit();
    };
    let map = crate::pressure_map::MapConfig {
        cell_m,
        ..Default::default()
    };
    let depth = map_depth_m(task) + PEAK_RATIO_EXTRA_DEPTH_M;
    PeakRatio::of_tissues(
        &PeakRatio::covered_tissues(tissues, randomization),
        &map,
        depth,
    )
}

/// The deepest the blade can be at a step's end, m: the deformation limit
/// plus one step at `v_max` (the depth the maps are tabulated to).
pub(super) fn map_depth_m(task: &Task) -> f64 {
    task.deformation_limit_m + task.v_max_m_s * task.ts_s
}

/// The tilt table of the tissue the blade meets ([`Task::tilt_max_rad`]).
#[derive(Clone, Debug)]
pub struct TiltMaps {
    /// The tissue it was solved for.
    pub(super) tissue: Tissue,
    /// Its map by depth and relative tilt.
    pub table: crate::pressure_map::TiltTable,
}

/// Depths (the worst region's: at no tilt the two tables agree to the bit)
/// and non-negative relative tilts the tilt table holds.
const TILT_TABLE_DEPTHS: usize = HARM_TABLE_DEPTHS;
const TILT_TABLE_TILTS: usize = 7;

/// The contact maps the worst region's harm reads: the actual tissue's (the
/// truth) and the nominal one's (the controller's estimate).
#[derive(Clone, Debug)]
pub struct HarmMaps {
    /// The tissue `actual` was solved for.
    pub(super) tissue: Tissue,
    /// The actual tissue's peak-to-mean ratio by depth.
    pub actual: crate::pressure_map::RatioTable,
    /// The nominal tissue's.
    pub nominal: crate::pressure_map::RatioTable,
}

/// Depths the worst region's ratio tables hold beyond contact.
const HARM_TABLE_DEPTHS: usize = 16;

impl EpisodeCore {
    /// A new shield over what is covered; `tissues_changed`: the tissues
    /// or their range widened (the peak cell's ratio is solved again).
    pub(super) fn rebuild_shield(&mut self, tissues_changed: bool) {
        let mut tissues = vec![&self.nominal];
        tissues.extend(self.covered.iter());
        if tissues_changed {
            self.peak = peak_ratio(&self.task, &tissues, self.covered_randomization.as_ref());
        }
        let mut noise = self.covered_noise;
        if let Some(l) = self.literature() {
            // The literature's sensor error adds to the randomised one.
            let drawn = self.covered_randomization.as_ref().map_or(0.0, |r| {
                crate::safety::NOISE_BOUND_SIGMAS * r.force_noise_std_n
            });
            noise.force_n = noise.force_n.max(drawn) + l.force_error_bound_n();
        }
        let envelope = SafetyEnvelope::new(
            &self.task,
            &tissues,
            self.covered_randomization.as_ref(),
            noise,
        );
        self.shield = Shield::new(envelope).with_peak_ratio(self.peak.clone());
    }

    /// Widen the shield's envelope to an actual tissue besides the nominal one.
    pub(crate) fn cover_tissue(&mut self, tissue: &Tissue) {
        if *tissue != self.nominal && !self.covered.contains(tissue) {
            self.covered.push(tissue.clone());
            self.rebuild_shield(true);
        }
    }

    /// Widen the shield's envelope to a randomisation range and its sensors.
    pub(crate) fn cover_randomization(&mut self, randomization: &Randomization) {
        self.covered_randomization = Some(randomization.clone());
        self.rebuild_shield(true);
    }

    /// Widen the shield's sensor bound (the arm's own sensors).
    pub(crate) fn cover_noise(&mut self, noise: NoiseBound) {
        self.covered_noise = self.covered_noise.max(noise);
        self.rebuild_shield(false);
    }

    /// The tissue the blade meets this episode, for the worst region's
    /// harm: its contact map is solved when the task scores that harm and
    /// the tissue is new (about 0.2 s at 2 mm cells). Environments call it
    /// at every reset.
    pub(crate) fn set_harm_tissue(&mut self, tissue: &Tissue) {
        self.set_tilt_tissue(tissue);
        let Some(cell_m) = self.task.clinical.and_then(|c| c.harm_cell_m) else {
            return;
        };
        if self.harm.as_ref().is_some_and(|h| h.tissue == *tissue) {
            return;
        }
        let cfg = crate::pressure_map::MapConfig {
            cell_m,
            ..Default::default()
        };
        let depth = map_depth_m(&self.task);
        let table = |t: &Tissue| {
            crate::pressure_map::RatioTable::from_contact(t, &cfg, depth, HARM_TABLE_DEPTHS)
        };
        let nominal = match &self.harm {
            Some(h) => h.nominal.clone(),
            None => table(&self.nominal),
        };
        let actual = if *tissue == self.nominal {
            nominal.clone()
        } else {
            table(tissue)
        };
        self.harm = Some(HarmMaps {
            tissue: tissue.clone(),
            actual,
            nominal,
        });
    }

    /// The contact maps the worst region's harm reads, when the task scores
    /// it.
    pub fn harm_maps(&self) -> Option<&HarmMaps> {
        self.harm.as_ref()
    }

    /// With the task's tilt control, the tilt table of `tissue` (solved
    /// when the tissue is new: about 1 s at 2 mm cells), on the worst
    /// region's cells when the task scores it, else 2 mm ones.
    pub(super) fn set_tilt_tissue(&mut self, tissue: &Tissue) {
        let Some(tilt_max) = self.task.tilt_max_rad() else {
            return;
        };
        if self.tilt.as_ref().is_some_and(|t| t.tissue == *tissue) {
            return;
        }
        let cfg = crate::pressure_map::MapConfig {
            cell_m: self
                .task
                .clinical
                .and_then(|c| c.harm_cell_m)
                .unwrap_or(crate::pressure_map::MapConfig::default().cell_m),
            ..Default::default()
        };
        let depth = map_depth_m(&self.task);
        let table = crate::pressure_map::TiltTable::new(
            tissue,
            &cfg,
            depth,
            TILT_TABLE_DEPTHS,
            tilt_max + self.task.max_incline_rad(),
            TILT_TABLE_TILTS,
        );
        self.tilt = Some(TiltMaps {
            tissue: tissue.clone(),
            table,
        });
    }

    /// The tilt table of the episode's tissue, with the task's tilt control.
    pub fn tilt_maps(&self) -> Option<&TiltMaps> {
        self.tilt.as_ref()
    }
}
