//! The bound on the contact map's peak-to-mean ratio over depth, for a
//! limit on the peak cell.

use crate::tissue::{Ogden, Randomization, Tissue, TissueLaw};

/// An upper bound on the contact map's peak-cell pressure over the blade's
/// mean pressure, by depth, over every tissue the envelope covers
/// ([`crate::pressure_map`]): the shield certifies the peak cell when it
/// has one, the blade's mean otherwise ([`PeakRatio::unit`]).
///
/// The map of each covered tissue (the nominal and actual tissues, and the
/// corners of the randomisation range in `alpha` and `L0` with the
/// literature sets at both ends of `L0`) is solved for a flat blade at
/// depths `d_0 < d_1 < ... < d_n` (`d_0` = 1 um, the small-strain limit),
/// and over each interval `[d_k, d_k+1]` the bound is the larger of its two
/// end ratios over the tissues, times `1 + MARGIN`. That assumes the ratio
/// is monotone between neighbouring depths (it is on every tissue here:
/// falling with depth on the clinical fold, rising on the seed's); the
/// tests search between the depths for a ratio above the bound. The
/// stiffness `mu` scales every cell's law and the shear layer alike
/// (`G = k lambda^2`), so it does not change the ratio. Past the last depth
/// the bound is infinite: nothing there is certified.
#[derive(Clone, Debug, PartialEq)]
pub struct PeakRatio {
    /// The map's cell edge, m (None: the unit ratio, the blade's mean).
    cell_m: Option<f64>,
    /// Depths `d_0 .. d_n`, m.
    depth_m: Vec<f64>,
    /// The bound over `[d_k, d_k+1]`, one per interval.
    upper: Vec<f64>,
}

impl PeakRatio {
    /// The relative margin over the tabulated ratios.
    pub const MARGIN: f64 = 0.01;

    /// Depths tabulated beyond `d_0`.
    pub const DEPTHS: usize = 24;

    /// Ratio 1 everywhere: the shield certifies the blade's mean pressure.
    pub fn unit() -> Self {
        Self {
            cell_m: None,
            depth_m: Vec::new(),
            upper: Vec::new(),
        }
    }

    /// The bound over `tissues` on maps of `map` (its cells, blade and
    /// margins), tabulated up to `max_depth_m` (m).
    pub(crate) fn of_tissues(
        tissues: &[Tissue],
        map: &crate::pressure_map::MapConfig,
        max_depth_m: f64,
    ) -> Self {
        use crate::pressure_map::RatioTable;
        let depths = RatioTable::contact_depths(max_depth_m, Self::DEPTHS);
        let mut nodes = vec![0.0_f64; depths.len()];
        for t in tissues {
            let table = RatioTable::at_depths(t, map, &depths);
            for (n, (_, r)) in nodes.iter_mut().zip(table.points()) {
                *n = n.max(r);
            }
        }
        let upper = nodes
            .windows(2)
            .map(|w| w[0].max(w[1]) * (1.0 + Self::MARGIN))
            .collect();
        Self {
            cell_m: Some(map.cell_m),
            depth_m: depths,
            upper,
        }
    }

    /// The tissues whose maps bound every tissue `envelope_tissues` and
    /// `randomization` allow: each given tissue, and with an enabled
    /// randomisation the corners of its `alpha` and `L0` ranges on the first
    /// tissue's law (and the literature sets at both ends of `L0`).
    pub(crate) fn covered_tissues(
        tissues: &[&Tissue],
        randomization: Option<&Randomization>,
    ) -> Vec<Tissue> {
        let mut out: Vec<Tissue> = tissues.iter().map(|t| (*t).clone()).collect();
        if let (Some(r), Some(nominal)) = (randomization.filter(|r| r.enabled), tissues.first()) {
            for l0 in r.l0_m {
                match &nominal.law {
                    TissueLaw::Ogden(o) => {
                        for alpha in r.alpha {
                            out.push(Tissue {
                                law: TissueLaw::Ogden(Ogden { alpha, ..*o }),
                                l0_m: l0,
                                ..(*nominal).clone()
                            });
                        }
                    }
                    TissueLaw::Table(_) => out.push(Tissue {
                        l0_m: l0,
                        ..(*nominal).clone()
                    }),
                }
                if r.literature_probability > 0.0 {
                    for s in &r.literature_sets {
                        out.push(Tissue {
                            law: TissueLaw::Ogden(s.ogden()),
                            l0_m: l0,
                            ..(*nominal).clone()
                        });
                    }
                }
            }
        }
        out
    }

    /// Whether this is the unit ratio (the mean is certified).
    pub fn is_unit(&self) -> bool {
        self.cell_m.is_none()
    }

    /// Deepest depth the bound covers, m (infinite for the unit ratio).
    pub fn max_depth_m(&self) -> f64 {
        self.depth_m.last().copied().unwrap_or(f64::INFINITY)
    }

    /// The bound on the peak-cell over mean pressure for a blade anywhere
    /// in `[lo_m, hi_m]` (m): exactly 1 for the unit ratio, infinite past
    /// the table.
    pub fn sup(&self, lo_m: f64, hi_m: f64) -> f64 {
        self.fold(lo_m, hi_m, |_, u| u)
    }

    /// The largest of `f(interval top, bound)` over the intervals that meet
    /// `[lo_m, hi_m]`, the top clipped to `hi_m`.
    pub(super) fn fold(&self, lo_m: f64, hi_m: f64, f: impl Fn(f64, f64) -> f64) -> f64 {
        if self.cell_m.is_none() {
            return f(hi_m, 1.0);
        }
        if hi_m.is_nan() || lo_m.is_nan() || hi_m > self.max_depth_m() {
            return f64::INFINITY;
        }
        // At or out of contact the first interval still counts.
        let (lo, hi_m) = (lo_m.max(0.0), hi_m.max(0.0));
        // The first interval whose top reaches `lo` (interval k spans
        // depth_m[k]..depth_m[k + 1], the first from 0).
        let mut k = self.depth_m[1..].partition_point(|&top| top < lo);
        let mut out = 0.0_f64;
        while k < self.upper.len() {
            let top = self.depth_m[k + 1];
            out = out.max(f(top.min(hi_m), self.upper[k]));
            if top >= hi_m {
                break;
            }
            k += 1;
        }
        out
    }
}
