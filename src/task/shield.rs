//! The task's shield settings (`[task.shield]`): what the shield between
//! every command and the blade certifies.

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};

/// The shield's settings (`[task.shield]`). The default (every preset)
/// certifies the blade's mean pressure.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ShieldSpec {
    /// The shield certifies the contact map's peak cell, on cells of this
    /// edge (m; the map's other settings its defaults,
    /// [`crate::pressure_map::MapConfig`]), instead of the blade's mean
    /// pressure ([`crate::safety::PeakRatio`]). In [0.5, 10] mm. None
    /// (default): the mean.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub peak_cell_m: Option<f64>,
}

impl ShieldSpec {
    /// Whether these are the default settings (a task then writes no
    /// `[task.shield]` table).
    pub(crate) fn is_default(&self) -> bool {
        *self == Self::default()
    }

    /// Check every field, naming it under `task.shield`.
    pub fn validate(&self) -> Result<()> {
        if let Some(c) = self.peak_cell_m {
            if !(0.5e-3..=10e-3).contains(&c) {
                return Err(Error::invalid(
                    "task.shield.peak_cell_m",
                    c,
                    "must be in [0.0005, 0.01] m (the map's cell edge)",
                ));
            }
        }
        Ok(())
    }
}
