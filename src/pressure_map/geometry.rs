//! The blade's pose over the fold and each cell's penetration: parry3d ray
//! casts against a box with rounded edges.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rapier3d::math::Vector as G3;
use rapier3d::parry::query::{Ray, RayCast};
use rapier3d::parry::shape::{Capsule, Cuboid};

use super::MapConfig;

/// Where the blade is: its contact face's centre pressed `depth_m` (m)
/// into the fold along the retraction axis, tilted by `tilt_along_rad`
/// (rad, about the across axis x: positive presses the tip, +z, deeper) and
/// `tilt_across_rad` (rad, about the length axis z: positive presses the
/// +x edge deeper).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct BladePose {
    /// Depth of the face's centre below the undeformed surface, m.
    pub depth_m: f64,
    /// Tilt about the across axis, rad.
    pub tilt_along_rad: f64,
    /// Tilt about the length axis, rad.
    pub tilt_across_rad: f64,
}

impl BladePose {
    /// The blade body's pose in the fold's surface frame (the box's centre
    /// half a thickness behind its face).
    pub(crate) fn isometry(&self, cfg: &MapConfig) -> Isometry3<f64> {
        // Tilting about the face's centre: +tilt_along moves +z into +y.
        let rot = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), -self.tilt_along_rad)
            * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), self.tilt_across_rad);
        let face = Vector3::new(0.0, self.depth_m, 0.0);
        let centre = face + rot * Vector3::new(0.0, -0.5 * cfg.blade_thickness_m, 0.0);
        Isometry3::from_parts(Translation3::from(centre), rot)
    }
}

/// The blade's penetration below the fold's undeformed surface per cell, m,
/// by a parry3d ray cast along the retraction axis (`-inf` where the blade
/// is not over the cell).
pub fn penetration(cfg: &MapConfig, pose: &BladePose) -> (usize, usize, Vec<f64>) {
    let (nx, nz) = cfg.cells();
    let blade = RoundedBox::new(cfg);
    let iso = pose.isometry(cfg);
    // Cast in the blade's own frame (f32 near the origin keeps sub-um
    // precision): from deep in the tissue back along -y.
    let inv = iso.inverse();
    // From just beyond the blade's deepest point (short rays: f32 keeps
    // nanometres).
    let lean = pose.tilt_along_rad.sin().abs() + pose.tilt_across_rad.sin().abs();
    let reach = pose.depth_m.abs()
        + cfg.blade_thickness_m
        + 0.5 * (cfg.blade_width_m + cfg.blade_length_m) * lean
        + 1e-3;
    let h = cfg.cell_m;
    let mut out = vec![f64::NEG_INFINITY; nx * nz];
    let dir = inv * Vector3::new(0.0, -1.0, 0.0);
    let dir = G3::new(dir.x as f32, dir.y as f32, dir.z as f32);
    for k in 0..nz {
        for i in 0..nx {
            let x = -0.5 * nx as f64 * h + (i as f64 + 0.5) * h;
            let z = -0.5 * nz as f64 * h + (k as f64 + 0.5) * h;
            let surface_y = surface_height_m(cfg, x);
            let origin = inv * nalgebra::Point3::new(x, surface_y + reach, z);
            let ray = Ray::new(
                G3::new(origin.x as f32, origin.y as f32, origin.z as f32),
                dir,
            );
            if let Some(t) = blade.cast(&ray, (3.0 * reach) as f32) {
                // The blade's deepest surface point over the cell, below
                // the undeformed surface.
                let hit_y = surface_y + reach - t as f64;
                out[k * nx + i] = hit_y - surface_y;
            }
        }
    }
    (nx, nz, out)
}

/// The blade: a box with rounded edges, as the union of three boxes and
/// twelve capsules (the Minkowski sum of its inner box and a ball), so that
/// each part's ray cast is parry3d's exact one (a `RoundShape` goes through
/// GJK, whose tolerance is tens of micrometres at this scale).
struct RoundedBox {
    boxes: Vec<Cuboid>,
    capsules: Vec<Capsule>,
}

impl RoundedBox {
    fn new(cfg: &MapConfig) -> Self {
        let r = cfg.edge_radius_m;
        let a = (0.5 * cfg.blade_width_m - r).max(0.0) as f32;
        let b = (0.5 * cfg.blade_thickness_m - r).max(0.0) as f32;
        let c = (0.5 * cfg.blade_length_m - r).max(0.0) as f32;
        let rf = r as f32;
        let boxes = vec![
            Cuboid::new(G3::new(a + rf, b, c)),
            Cuboid::new(G3::new(a, b + rf, c)),
            Cuboid::new(G3::new(a, b, c + rf)),
        ];
        let mut capsules = Vec::new();
        if r > 0.0 {
            for s in [-1.0f32, 1.0] {
                for t in [-1.0f32, 1.0] {
                    capsules.push(Capsule::new(
                        G3::new(-a, s * b, t * c),
                        G3::new(a, s * b, t * c),
                        rf,
                    ));
                    capsules.push(Capsule::new(
                        G3::new(s * a, -b, t * c),
                        G3::new(s * a, b, t * c),
                        rf,
                    ));
                    capsules.push(Capsule::new(
                        G3::new(s * a, t * b, -c),
                        G3::new(s * a, t * b, c),
                        rf,
                    ));
                }
            }
        }
        Self { boxes, capsules }
    }

    /// The first hit of `ray` (in the blade's frame), if any.
    fn cast(&self, ray: &Ray, max_toi: f32) -> Option<f32> {
        let id = rapier3d::math::Pose::IDENTITY;
        let boxes = self
            .boxes
            .iter()
            .filter_map(|s| s.cast_ray(&id, ray, max_toi, true));
        let caps = self
            .capsules
            .iter()
            .filter_map(|s| s.cast_ray(&id, ray, max_toi, true));
        boxes.chain(caps).reduce(f32::min)
    }
}

/// The undeformed surface's height at `x`, m: 0 at the crown, receding
/// (negative y) across a curved fold.
fn surface_height_m(cfg: &MapConfig, x_m: f64) -> f64 {
    let r = cfg.surface_radius_m;
    if r.is_finite() {
        -(r - (r * r - x_m * x_m).max(0.0).sqrt())
    } else {
        0.0
    }
}
