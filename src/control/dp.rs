//! The discrete-time optimum of a task on the kinematic model (seed Eq. 2),
//! by backward dynamic programming over a position grid.
//!
//! States are grid positions `x_i = i h` on `[0, x_d + dx]` with `x_d` on the
//! grid; an action moves the blade from `x_i` to any `x_j`, `j >= i`, with
//! `(x_j - x_i) / Ts <= v_max`, so transitions are exact (no interpolation)
//! and the action grid is `h / Ts`. The step cost is the task's
//! `Ts (g(x_j) + 2 lambda_v v^2)`; after the horizon the end condition
//! `|x_T - x_d| <= success tolerance` is a hard constraint.

use crate::task::Task;
use crate::tissue::Tissue;

/// Grid resolution of the dynamic program.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DpGrid {
    /// Grid cells between 0 and `x_d` (the grid continues to `x_d + dx`).
    pub cells_to_target: usize,
}

impl Default for DpGrid {
    /// 2000 cells: 5 um at `x_d` = 10 mm, actions in 0.25 mm/s steps.
    fn default() -> Self {
        Self {
            cells_to_target: 2000,
        }
    }
}

/// The optimum and the trajectory that attains it.
#[derive(Clone, Debug, PartialEq)]
pub struct DpSolution {
    /// Optimal cost `J_opt`.
    pub j_opt: f64,
    /// Optimal positions `x_0 .. x_T`, m.
    pub x_m: Vec<f64>,
    /// Grid spacing, m.
    pub cell_m: f64,
}

/// Solve `task` at target `x_d_m` on the elastic response of `tissue`.
pub fn optimum(task: &Task, tissue: &Tissue, x_d_m: f64, grid: DpGrid) -> DpSolution {
    let n_d = grid.cells_to_target.max(1);
    let h = x_d_m / n_d as f64;
    let n = n_d + (task.overshoot_tolerance_m / h).floor() as usize + 1; // states 0..n
    let ts = task.ts_s;
    let k_max = ((task.v_max_m_s * ts / h) + 1e-9).floor() as usize;
    let a = task.weights.lambda_v * 2.0 * h * h / ts; // Ts * 2 lambda_v (k h / Ts)^2 = a k^2
    let g: Vec<f64> = (0..n)
        .map(|j| {
            let x = j as f64 * h;
            ts * task.weights.g(x_d_m - x, tissue.elastic_force_n(x))
        })
        .collect();
    let tol_cells = (task.success_tolerance_m / h + 1e-9).floor() as usize;
    let mut value: Vec<f64> = (0..n)
        .map(|j| {
            if j.abs_diff(n_d) <= tol_cells {
                0.0
            } else {
                f64::INFINITY
            }
        })
        .collect();
    let mut next = vec![0.0; n];
    let horizon = task.horizon_steps;
    let mut choice = vec![0u32; horizon * n];
    for t in (0..horizon).rev() {
        for i in 0..n {
            let top = (i + k_max).min(n - 1);
            let mut best = f64::INFINITY;
            let mut best_j = i;
            for j in i..=top {
                let k = (j - i) as f64;
                let c = g[j] + a * k * k + value[j];
                if c < best {
                    best = c;
                    best_j = j;
                }
            }
            next[i] = best;
            choice[t * n + i] = best_j as u32;
        }
        std::mem::swap(&mut value, &mut next);
    }
    let mut x_m = Vec::with_capacity(horizon + 1);
    let mut i = 0usize;
    x_m.push(0.0);
    for t in 0..horizon {
        i = choice[t * n + i] as usize;
        x_m.push(i as f64 * h);
    }
    DpSolution {
        j_opt: value[0],
        x_m,
        cell_m: h,
    }
}
