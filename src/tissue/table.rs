//! Tabulated tissue law: normalised force against stretch, read from CSV and
//! linearly interpolated (the seed's `OgdenModelData` route, its Eqs. 3-5:
//! `F = F_max * F_norm(l)`, `F_max = A * P_max`).

use std::path::Path;

use crate::error::Error;

/// Normalised force `F_norm(l)` at increasing stretches, from a CSV file.
#[derive(Clone, Debug, PartialEq)]
pub struct ForceTable {
    /// Stretch values, dimensionless, strictly increasing.
    pub stretch: Vec<f64>,
    /// Normalised force at each stretch, dimensionless.
    pub force_norm: Vec<f64>,
    /// The peak pressure `P_max` that scales the table, Pa.
    pub p_max_pa: f64,
    /// Where the table came from (for messages).
    pub source: String,
}

impl ForceTable {
    /// Load a two-column CSV (`stretch,force_norm`; a header line and `#`
    /// comments are allowed) scaled by `p_max_pa`.
    pub fn load(path: &Path, p_max_pa: f64) -> Result<Self, Error> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::Io {
            path: path.display().to_string(),
            message: e.to_string(),
        })?;
        Self::parse(&text, &path.display().to_string(), p_max_pa)
    }

    /// Parse CSV text; `source` names it in errors.
    pub fn parse(text: &str, source: &str, p_max_pa: f64) -> Result<Self, Error> {
        let bad = |line: usize, message: String| Error::Csv {
            path: source.to_string(),
            line,
            message,
        };
        let mut stretch = Vec::new();
        let mut force_norm = Vec::new();
        let mut header_seen = false;
        for (i, raw) in text.lines().enumerate() {
            let line = raw.trim();
            if line.is_empty() || line.starts_with('#') {
                continue;
            }
            let fields: Vec<&str> = line.split(',').map(str::trim).collect();
            let parsed: Result<Vec<f64>, _> = fields.iter().map(|f| f.parse::<f64>()).collect();
            let values = match parsed {
                Ok(v) => v,
                Err(_) if stretch.is_empty() && !header_seen => {
                    header_seen = true; // one header line before the data
                    continue;
                }
                Err(_) => return Err(bad(i + 1, format!("expected two numbers, found `{line}`"))),
            };
            if values.len() != 2 {
                return Err(bad(
                    i + 1,
                    format!(
                        "expected 2 columns (stretch,force_norm), found {}",
                        values.len()
                    ),
                ));
            }
            if !values.iter().all(|v| v.is_finite()) {
                return Err(bad(i + 1, format!("non-finite value in `{line}`")));
            }
            if let Some(&prev) = stretch.last() {
                if values[0] <= prev {
                    return Err(bad(
                        i + 1,
                        format!("stretch {} is not above the previous {prev}", values[0]),
                    ));
                }
            }
            stretch.push(values[0]);
            force_norm.push(values[1]);
        }
        if stretch.len() < 2 {
            return Err(bad(
                0,
                format!("needs at least 2 rows, found {}", stretch.len()),
            ));
        }
        if !(p_max_pa.is_finite() && p_max_pa > 0.0) {
            return Err(Error::Invalid {
                field: "tissue.table_p_max_pa".into(),
                value: p_max_pa.to_string(),
                reason: "must be a positive pressure in Pa".into(),
            });
        }
        Ok(Self {
            stretch,
            force_norm,
            p_max_pa,
            source: source.to_string(),
        })
    }

    /// Normalised force at stretch `l`, linearly interpolated, held constant
    /// beyond the table's ends.
    pub(crate) fn force_norm_at(&self, stretch: f64) -> f64 {
        let s = &self.stretch;
        let n = s.len();
        if stretch <= s[0] {
            return self.force_norm[0];
        }
        if stretch >= s[n - 1] {
            return self.force_norm[n - 1];
        }
        let j = s.partition_point(|&v| v <= stretch);
        let (x0, x1) = (s[j - 1], s[j]);
        let (y0, y1) = (self.force_norm[j - 1], self.force_norm[j]);
        y0 + (y1 - y0) * (stretch - x0) / (x1 - x0)
    }
}
