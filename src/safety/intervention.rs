//! Why the shield changed a command, and the bounds on the sensors' errors
//! it assumes.

use serde::Serialize;

use super::NOISE_BOUND_SIGMAS;

/// Why the shield changed a command.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Intervention {
    /// NaN command: stopped.
    NanCommand,
    /// Negative command on a task without releases: stopped.
    Negative,
    /// Beyond `v_max` (either way): clamped.
    OverSpeed,
    /// The certified pressure bound would pass the limit: slowed or stopped.
    Pressure,
    /// The step would pass the deformation limit: shortened.
    Deformation,
    /// The pressure is over the limit, or standing still cannot be certified:
    /// the shield backs the blade off.
    Retreat,
}

impl Intervention {
    /// Every intervention, in code order (code `k + 1`; 0 is none).
    pub const ALL: [Intervention; 6] = [
        Self::NanCommand,
        Self::Negative,
        Self::OverSpeed,
        Self::Pressure,
        Self::Deformation,
        Self::Retreat,
    ];

    /// Its name, as serialised.
    pub fn name(self) -> &'static str {
        match self {
            Self::NanCommand => "nan_command",
            Self::Negative => "negative",
            Self::OverSpeed => "over_speed",
            Self::Pressure => "pressure",
            Self::Deformation => "deformation",
            Self::Retreat => "retreat",
        }
    }

    /// The code of an optional intervention: 0 for none, else its position
    /// in [`Intervention::ALL`] plus 1.
    pub fn code(i: Option<Self>) -> u8 {
        i.map_or(0, |i| {
            Self::ALL.iter().position(|&a| a == i).unwrap_or(0) as u8 + 1
        })
    }
}

/// Bounds on the sensors' errors, as the shield assumes them.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct NoiseBound {
    /// Largest displacement error, m.
    pub x_m: f64,
    /// Largest force error, N.
    pub force_n: f64,
}

impl NoiseBound {
    /// The bound of Gaussian sensors with these standard deviations,
    /// truncated at [`NOISE_BOUND_SIGMAS`].
    pub(crate) fn of_std(position_std_m: f64, force_std_n: f64) -> Self {
        Self {
            x_m: NOISE_BOUND_SIGMAS * position_std_m,
            force_n: NOISE_BOUND_SIGMAS * force_std_n,
        }
    }

    /// The larger of two bounds, component by component.
    pub fn max(self, other: Self) -> Self {
        Self {
            x_m: self.x_m.max(other.x_m),
            force_n: self.force_n.max(other.force_n),
        }
    }
}
