//! Patching a preset with a user's file: every key must exist and keep its
//! type, a preset's unset optional keys and tables may be given, and a
//! renamed key is refused by a message that names the new one.

/// Float keys a preset may leave unset (an `Option` that is None is not
/// written), which a config may still set.
const OPTIONAL_FLOAT_KEYS: &[&str] = &[
    "task.shield.peak_cell_m",
    "task.clinical.harm_cell_m",
    "task.tilt.surface_incline_rad",
];

/// `[lo, hi]` float ranges a preset may leave unset, which a config may
/// still set.
const OPTIONAL_RANGE_KEYS: &[&str] = &[
    "task.tilt.surface_incline_range_rad",
    "randomization.mean_arterial_mmhg",
];

/// Tables every preset leaves unset (an optional feature that is off is not
/// written), which a config may still give: the user's table is taken
/// whole, and reading it checks its keys and types, naming the path.
const OPTIONAL_TABLE_KEYS: &[&str] = &[
    "task.shield",
    "task.tilt",
    "task.clinical.surgery.literature",
];

/// Keys that were renamed, old dotted path to new: a file that uses an old
/// key is refused by a message that names the new one (never read
/// silently as something else).
pub const RENAMED_KEYS: &[(&str, &str)] = &[
    ("randomization.map_mmhg", "randomization.mean_arterial_mmhg"),
    (
        "task.clinical.ischaemia.map_mmhg",
        "task.clinical.ischaemia.mean_arterial_mmhg",
    ),
    (
        "task.clinical.surgery.map_normal_mmhg",
        "task.clinical.surgery.mean_arterial_normal_mmhg",
    ),
    (
        "task.clinical.surgery.map_ramp_s",
        "task.clinical.surgery.mean_arterial_ramp_s",
    ),
    (
        "task.clinical.surgery.relaxation_slowdown_per_release",
        "task.clinical.surgery.relaxation_slowdown_per_reretraction",
    ),
    ("task.shield_peak_cell_m", "task.shield.peak_cell_m"),
    ("task.tilt_max_rad", "task.tilt.max_rad"),
    ("task.surface_incline_rad", "task.tilt.surface_incline_rad"),
    (
        "task.surface_incline_range_rad",
        "task.tilt.surface_incline_range_rad",
    ),
];

/// Patch `base` with `user`, checking every key exists and keeps its type.
/// A table holding one key is an enum variant: the user may switch it.
pub(super) fn merge(
    base: &mut toml::Table,
    user: &toml::Table,
    prefix: &str,
) -> std::result::Result<(), String> {
    for key in user.keys() {
        let path = if prefix.is_empty() {
            key.clone()
        } else {
            format!("{prefix}.{key}")
        };
        if let Some((_, new)) = RENAMED_KEYS.iter().find(|(old, _)| *old == path) {
            return Err(format!("`{path}` is now `{new}`: rename the key"));
        }
    }
    let is_variant = base.len() == 1;
    if is_variant && user.len() == 1 && !base.contains_key(user.keys().next().unwrap()) {
        base.clear();
        base.extend(user.clone());
        return Ok(());
    }
    for (key, value) in user {
        let path = if prefix.is_empty() {
            key.clone()
        } else {
            format!("{prefix}.{key}")
        };
        // Unset in the preset (None is not written): the user sets it.
        let number = |v: &toml::Value| match v {
            toml::Value::Float(f) => Some(*f),
            toml::Value::Integer(i) => Some(*i as f64),
            _ => None,
        };
        if !base.contains_key(key) && OPTIONAL_FLOAT_KEYS.contains(&path.as_str()) {
            let Some(v) = number(value) else {
                return Err(format!(
                    "`{path}` expects a float, found {} `{value}`",
                    value.type_str()
                ));
            };
            base.insert(key.clone(), toml::Value::Float(v));
            continue;
        }
        if !base.contains_key(key) && OPTIONAL_TABLE_KEYS.contains(&path.as_str()) {
            let toml::Value::Table(table) = value else {
                return Err(format!(
                    "`{path}` expects a table, found {} `{value}`",
                    value.type_str()
                ));
            };
            base.insert(key.clone(), toml::Value::Table(table.clone()));
            continue;
        }
        if !base.contains_key(key) && OPTIONAL_RANGE_KEYS.contains(&path.as_str()) {
            let range = match value {
                toml::Value::Array(a) if a.len() == 2 => a.iter().map(number).collect(),
                _ => None,
            };
            let Some(range) = range.filter(|r: &Vec<f64>| r.len() == 2) else {
                return Err(format!(
                    "`{path}` expects two numbers [lo, hi], found {} `{value}`",
                    value.type_str()
                ));
            };
            base.insert(
                key.clone(),
                toml::Value::Array(range.into_iter().map(toml::Value::Float).collect()),
            );
            continue;
        }
        let Some(slot) = base.get_mut(key) else {
            let known: Vec<&String> = base.keys().collect();
            return Err(format!("unknown key `{path}` (known here: {known:?})"));
        };
        match (slot, value) {
            (toml::Value::Table(b), toml::Value::Table(u)) => merge(b, u, &path)?,
            (slot @ toml::Value::Float(_), toml::Value::Integer(i)) => {
                *slot = toml::Value::Float(*i as f64)
            }
            (slot, value) if slot.same_type(value) => *slot = value.clone(),
            (slot, value) => {
                return Err(format!(
                    "`{path}` expects a {}, found {} `{value}`",
                    slot.type_str(),
                    value.type_str()
                ))
            }
        }
    }
    Ok(())
}
