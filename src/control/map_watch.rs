//! Eq. 1 with the contact map computed at every control step from the
//! sensed displacement, for timing what the map costs an episode: the whole
//! map solved (warm-started from the previous step's) or the ratio table
//! the books and the peak shield read. Its actions are Eq. 1's.

use super::{Controller, Eq1};
use crate::env::Obs;
use crate::pressure_map::{solve, BladePose, MapConfig, RatioTable};
use crate::tissue::Tissue;

/// Eq. 1 watching the contact map.
pub struct MapWatch {
    law: Eq1,
    tissue: Tissue,
    cfg: MapConfig,
    table: Option<RatioTable>,
    warm: Option<Vec<f64>>,
    /// Largest peak-cell pressure seen, Pa (so the work is not optimised
    /// away).
    pub peak_pa: f64,
}

impl MapWatch {
    /// Eq. 1 on `task` with `tissue`'s map on cells of `cfg`: the whole map
    /// every step (`whole_map`), or the ratio table from contact to 20 mm
    /// at 16 depths.
    pub fn new(task: &crate::task::Task, tissue: Tissue, cfg: MapConfig, whole_map: bool) -> Self {
        let table = (!whole_map).then(|| RatioTable::from_contact(&tissue, &cfg, 0.02, 16));
        MapWatch {
            law: Eq1::for_task(task),
            tissue,
            cfg,
            table,
            warm: None,
            peak_pa: 0.0,
        }
    }
}

impl Controller for MapWatch {
    fn act(&mut self, obs: &Obs) -> f64 {
        let x = obs.x_m.max(0.0);
        let peak = match &self.table {
            Some(t) => t.peak_cell_pa(x, obs.force_n / self.tissue.area_m2),
            None => {
                let pose = BladePose {
                    depth_m: x,
                    ..BladePose::default()
                };
                let m = solve(&self.tissue, &self.cfg, &pose, 1e-9, self.warm.as_deref());
                // The map distributes the sensed (lumped) pressure.
                let mean = m.mean_pa();
                let p = if mean > 0.0 {
                    m.peak_pa() / mean * obs.force_n / self.tissue.area_m2
                } else {
                    0.0
                };
                self.warm = Some(m.deflection_m);
                p
            }
        };
        self.peak_pa = self.peak_pa.max(peak);
        self.law.act(obs)
    }

    fn reset(&mut self) {
        self.warm = None;
        self.law.reset();
    }
}
