//! Benchmark of the local sweep backend: one 8-job sweep (`variational`,
//! seeds 0-7) run with 1 worker, then again with 2, and the speed-up.
//!
//! ```sh
//! cargo build --release && cargo run --release -p experiments -- sweep_bench
//! ```

use std::path::PathBuf;
use std::time::Instant;

use neuroretract::run::sweep::{plan, run_workers};

pub fn main() {
    // The `neuroretract` binary beside this one (both in target/release).
    let exe = std::env::current_exe()
        .ok()
        .and_then(|p| p.parent().map(|d| d.join("neuroretract")))
        .filter(|p| p.is_file())
        .unwrap_or_else(|| {
            eprintln!("sweep_bench: build the binary first: cargo build --release");
            std::process::exit(2);
        });
    let dir = std::env::temp_dir().join(format!("neuroretract-sweep-bench-{}", std::process::id()));
    let file = dir.join("bench.toml");
    std::fs::create_dir_all(&dir).expect("a temporary folder");
    std::fs::write(
        &file,
        "preset = \"variational\"\nseeds = [0, 1, 2, 3, 4, 5, 6, 7]\neval_episodes = 4\n\
         [grid]\n\"train.max_episodes\" = [40]\n\"train.stop_eval_j_ratio\" = [0.5]\n",
    )
    .expect("the sweep file");
    let out: PathBuf = dir.join("sweep");
    let jobs = plan(&file, &out, true).expect("a plan");
    let mut walls = Vec::new();
    for workers in [1, 2] {
        let t0 = Instant::now();
        run_workers(&exe, &out, workers, true).expect("the sweep runs");
        let wall = t0.elapsed().as_secs_f64();
        println!("{} jobs, {workers} worker(s): {wall:.2} s", jobs.len());
        walls.push(wall);
    }
    println!(
        "speed-up with 2 workers: {:.2}x (goal 1.7x)",
        walls[0] / walls[1]
    );
    let _ = std::fs::remove_dir_all(&dir);
}
