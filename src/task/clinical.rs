//! The clinical task's specification: the working window, the pressure
//! limit, the release rule and the harm weight.

use serde::{Deserialize, Serialize};

/// The clinical retraction: open the fold to a working exposure, hold it for
/// the surgeon's working time, release when it pays, and score lost time and
/// ischaemic harm. The episode ends when the working time is done.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ClinicalSpec {
    /// Working exposure, m: the surgeon works while the blade is at least
    /// `exposure_m - exposure_tolerance_m` open. Default 10 mm.
    pub exposure_m: f64,
    /// How far under the exposure still counts as working, m. Default 0.5 mm.
    pub exposure_tolerance_m: f64,
    /// Working time the surgeon needs at the exposure, s. Default 900
    /// (15 min, the retraction time of Rosenorn & Diemer's experiments).
    pub hold_s: f64,
    /// Weight of the ischaemic harm, s of working time per unit of infarct
    /// probability. Default 3600: a certain infarct costs as much as an hour
    /// of lost working time (a modelling choice; sweep it with `--config`).
    pub harm_weight_s: f64,
    /// The model of what pressure over time does to the tissue.
    pub ischaemia: crate::ischaemia::IschaemiaParams,
    /// The surgery benchmark (preset `surgery`): the procedure's demand,
    /// blood pressure and harm criterion. None on the clinical presets.
    #[serde(default)]
    pub surgery: Option<super::SurgerySpec>,
    /// The harm is the worst region's: the ischaemia models (and on the
    /// surgery benchmark the human criterion) run on the contact map's peak
    /// cell, of this edge (m), instead of the blade's mean pressure, and `J`
    /// scores it. The map is the actual tissue's, for a flat blade
    /// ([`crate::pressure_map`]); the controller's own estimate (its
    /// observation) uses the nominal tissue's. In [0.5, 10] mm. None
    /// (default): the blade's mean.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub harm_cell_m: Option<f64>,
}

impl ClinicalSpec {
    /// Whether the surgeon can work with the blade at `x_m`, m: at least
    /// `exposure_m - exposure_tolerance_m` open.
    #[inline]
    pub fn working(&self, x_m: f64) -> bool {
        x_m >= self.exposure_m - self.exposure_tolerance_m
    }
}

impl Default for ClinicalSpec {
    fn default() -> Self {
        Self {
            exposure_m: 0.010,
            exposure_tolerance_m: 5e-4,
            hold_s: 900.0,
            harm_weight_s: 3600.0,
            ischaemia: crate::ischaemia::IschaemiaParams::default(),
            surgery: None,
            harm_cell_m: None,
        }
    }
}
