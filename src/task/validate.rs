//! A task's validation: every field checked, by name, before an environment trusts it.

use super::*;

impl Task {
    /// Check every field; the core trusts a validated task.
    pub fn validate(&self) -> Result<()> {
        let positive = |field: &str, v: f64| -> Result<()> {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(Error::Invalid {
                    field: field.into(),
                    value: v.to_string(),
                    reason: "must be a positive finite number".into(),
                })
            }
        };
        positive("task.ts_s", self.ts_s)?;
        positive("task.v_max_m_s", self.v_max_m_s)?;
        positive("task.overshoot_tolerance_m", self.overshoot_tolerance_m)?;
        positive("task.success_tolerance_m", self.success_tolerance_m)?;
        positive("task.pressure_limit_pa", self.pressure_limit_pa)?;
        positive("task.deformation_limit_m", self.deformation_limit_m)?;
        self.shield.validate()?;
        if let Some(tilt) = &self.tilt {
            tilt.validate()?;
            if let Some(c) = self.shield.peak_cell_m {
                return Err(Error::invalid(
                    "task.tilt.max_rad",
                    tilt.max_rad,
                    format!(
                        "the peak-cell shield (task.shield.peak_cell_m = {c}) is certified for \
                         a square blade: a tilted blade needs the mean's shield"
                    ),
                ));
            }
        }
        positive("task.weights.lambda_v", self.weights.lambda_v)?;
        for (field, v) in [
            ("task.weights.lambda_f", self.weights.lambda_f),
            ("task.weights.lambda_err", self.weights.lambda_err),
            ("task.closing_tolerance_m", self.closing_tolerance_m),
            ("task.position_resolution_m", self.position_resolution_m),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(Error::Invalid {
                    field: field.into(),
                    value: v.to_string(),
                    reason: "must be a non-negative finite number".into(),
                });
            }
        }
        if self.horizon_steps == 0 || self.horizon_steps > MAX_HORIZON_STEPS {
            return Err(Error::Invalid {
                field: "task.horizon_steps".into(),
                value: self.horizon_steps.to_string(),
                reason: format!(
                    "must be from 1 to {MAX_HORIZON_STEPS} (an episode's steps are recorded)"
                ),
            });
        }
        let (hi, field) = match self.target {
            Target::Fixed { x_d_m } => {
                positive("task.target.fixed.x_d_m", x_d_m)?;
                (x_d_m, "task.target.fixed.x_d_m")
            }
            Target::Uniform { min_m, max_m } => {
                positive("task.target.uniform.min_m", min_m)?;
                positive("task.target.uniform.max_m", max_m)?;
                if min_m > max_m {
                    return Err(Error::invalid(
                        "task.target.uniform.max_m",
                        max_m,
                        format!("must be at least task.target.uniform.min_m ({min_m} m)"),
                    ));
                }
                (max_m, "task.target.uniform.max_m")
            }
        };
        if hi + self.overshoot_tolerance_m > self.deformation_limit_m {
            return Err(Error::Invalid {
                field: field.into(),
                value: format!("{hi} m"),
                reason: format!(
                    "x_d + dx = {} m is beyond the deformation limit {} m",
                    hi + self.overshoot_tolerance_m,
                    self.deformation_limit_m
                ),
            });
        }
        if let Some(c) = &self.clinical {
            positive("task.clinical.exposure_m", c.exposure_m)?;
            positive("task.clinical.exposure_tolerance_m", c.exposure_tolerance_m)?;
            positive("task.clinical.hold_s", c.hold_s)?;
            if let Some(h) = c.harm_cell_m {
                if !(0.5e-3..=10e-3).contains(&h) {
                    return Err(Error::invalid(
                        "task.clinical.harm_cell_m",
                        h,
                        "must be in [0.0005, 0.01] m (the map's cell edge)",
                    ));
                }
            }
            if let Some(s) = &c.surgery {
                s.validate()?;
                let horizon_s = self.horizon_steps as f64 * self.ts_s;
                if s.duration_s > horizon_s + 1e-9 {
                    return Err(Error::invalid(
                        "task.clinical.surgery.duration_s",
                        s.duration_s,
                        format!(
                            "the procedure must fit the task's horizon ({} steps of {} s = {horizon_s} s)",
                            self.horizon_steps, self.ts_s
                        ),
                    ));
                }
                for (name, r) in [("work_phase_s", s.work_phase_s), ("pause_s", s.pause_s)] {
                    if r[0] < self.ts_s {
                        return Err(Error::invalid(
                            format!("task.clinical.surgery.{name}"),
                            format!("[{}, {}]", r[0], r[1]),
                            format!(
                                "a phase must last at least one control period ({} s)",
                                self.ts_s
                            ),
                        ));
                    }
                }
                if s.ceiling_pa != self.pressure_limit_pa {
                    return Err(Error::invalid(
                        "task.clinical.surgery.ceiling_pa",
                        s.ceiling_pa,
                        format!(
                            "must equal task.pressure_limit_pa ({} Pa): the shield certifies the ceiling",
                            self.pressure_limit_pa
                        ),
                    ));
                }
                if s.exposure_m[1] > self.target.nominal_m() + 1e-12 {
                    return Err(Error::invalid(
                        "task.clinical.surgery.exposure_m",
                        format!("[{}, {}]", s.exposure_m[0], s.exposure_m[1]),
                        format!(
                            "the deepest exposure must not pass the task's target ({} m)",
                            self.target.nominal_m()
                        ),
                    ));
                }
            }
            if !(c.harm_weight_s.is_finite() && c.harm_weight_s >= 0.0) {
                return Err(Error::Invalid {
                    field: "task.clinical.harm_weight_s".into(),
                    value: c.harm_weight_s.to_string(),
                    reason: "must be a non-negative finite number".into(),
                });
            }
            c.ischaemia.validate().map_err(|e| match e {
                Error::Invalid {
                    field,
                    value,
                    reason,
                } => Error::Invalid {
                    field: format!("task.clinical.{field}"),
                    value,
                    reason,
                },
                e => e,
            })?;
        }
        if matches!(self.reward, RewardMode::Clinical) != self.clinical.is_some() {
            return Err(Error::Invalid {
                field: "task.reward".into(),
                value: format!("{:?}", self.reward),
                reason: "the clinical reward and a [task.clinical] table go together".into(),
            });
        }
        match self.reward {
            RewardMode::Clinical => {}
            RewardMode::Paper(p) => {
                positive("task.reward.paper.length_unit_m", p.length_unit_m)?;
                for (field, v) in [
                    ("task.reward.paper.l1", p.l1),
                    ("task.reward.paper.l2", p.l2),
                    ("task.reward.paper.l3", p.l3),
                    ("task.reward.paper.penalty", p.penalty),
                ] {
                    if !v.is_finite() {
                        return Err(Error::invalid(field, v, "must be finite"));
                    }
                }
            }
            RewardMode::Variational(v) => {
                if !(v.end_weight.is_finite() && v.end_weight >= 0.0) {
                    return Err(Error::Invalid {
                        field: "task.reward.variational.end_weight".into(),
                        value: v.end_weight.to_string(),
                        reason: "must be a non-negative finite number".into(),
                    });
                }
                if !v.penalty.is_finite() {
                    return Err(Error::Invalid {
                        field: "task.reward.variational.penalty".into(),
                        value: v.penalty.to_string(),
                        reason: "must be finite".into(),
                    });
                }
            }
        }
        Ok(())
    }
}
