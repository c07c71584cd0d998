//! The vector environment's spinning pool (`neuroretract::pool`): every
//! block runs exactly once per batch, whatever the thread and block counts,
//! jobs that yield or sleep past the spin window, workers that park between
//! batches, panics on the caller's side or a worker's, and a drop while the
//! workers are parked. `python/tsan.sh` runs this file under
//! ThreadSanitizer (nightly toolchain).

use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Duration;

use neuroretract::pool::{block_range, BatchPanicked, SendPtr, SpinPool, SPIN};

/// Runs `batches` batches of `blocks` blocks on `threads` threads, each
/// block counting itself and calling `extra(batch, block)`; asserts every
/// block ran exactly once in every batch.
fn exactly_once(
    threads: usize,
    blocks: usize,
    batches: usize,
    extra: impl Fn(usize, usize) + Sync,
) {
    let mut pool = SpinPool::new(threads).expect("pool");
    assert_eq!(pool.threads(), threads);
    let counts: Vec<AtomicUsize> = (0..blocks).map(|_| AtomicUsize::new(0)).collect();
    for batch in 0..batches {
        let job = |b: usize| {
            counts[b].fetch_add(1, Ordering::Relaxed);
            extra(batch, b);
        };
        pool.broadcast(blocks, &job).expect("no panic");
        for (b, c) in counts.iter().enumerate() {
            assert_eq!(
                c.load(Ordering::Relaxed),
                batch + 1,
                "{threads} threads, {blocks} blocks, batch {batch}: block {b}"
            );
        }
    }
}

#[test]
fn every_block_runs_once_per_batch_for_any_thread_and_block_count() {
    for threads in [1, 2, 3, 8] {
        for (blocks, batches) in [(0, 2000), (1, 2000), (2, 2000), (16, 2000), (1000, 200)] {
            exactly_once(threads, blocks, batches, |_, _| {});
        }
    }
}

#[test]
fn jobs_that_yield_or_sleep_past_the_spin_window() {
    // Some blocks yield, some sleep longer than a worker spins, so workers
    // park and are woken in the middle of batches.
    let nap = SPIN + Duration::from_micros(100);
    for threads in [2, 3, 8] {
        exactly_once(threads, 16, 60, |batch, b| {
            if (batch + b) % 7 == 0 {
                std::thread::sleep(nap);
            } else if b % 3 == 0 {
                std::thread::yield_now();
            }
        });
    }
}

#[test]
fn workers_parked_between_batches_join_the_next() {
    let mut pool = SpinPool::new(3).expect("pool");
    let counts: Vec<AtomicUsize> = (0..64).map(|_| AtomicUsize::new(0)).collect();
    for batch in 0..20 {
        // Longer than the spin window: every worker has parked.
        std::thread::sleep(SPIN * 3);
        pool.broadcast(64, &|b| {
            counts[b].fetch_add(1, Ordering::Relaxed);
        })
        .expect("no panic");
        assert!(counts
            .iter()
            .all(|c| c.load(Ordering::Relaxed) == batch + 1));
    }
}

#[test]
fn a_panicking_block_fails_the_batch_and_the_pool_goes_on() {
    for threads in [2, 3, 8] {
        let mut pool = SpinPool::new(threads).expect("pool");
        let blocks = 64;
        // Block 0 is the caller's first (its home range starts at 0); the
        // last block is a worker's first: both sides panic in turn.
        for bad in [0, blocks - 1, blocks / 2] {
            let ran: Vec<AtomicUsize> = (0..blocks).map(|_| AtomicUsize::new(0)).collect();
            let r = pool.broadcast(blocks, &|b| {
                ran[b].fetch_add(1, Ordering::Relaxed);
                if b == bad {
                    panic!("block {b} fails on purpose");
                }
            });
            assert_eq!(r, Err(BatchPanicked), "{threads} threads, block {bad}");
            // Every block was taken once: the panic stops only its own.
            assert!(
                ran.iter().all(|c| c.load(Ordering::Relaxed) == 1),
                "{threads} threads, block {bad}"
            );
            // The next batch is whole and succeeds.
            let again: Vec<AtomicUsize> = (0..blocks).map(|_| AtomicUsize::new(0)).collect();
            pool.broadcast(blocks, &|b| {
                again[b].fetch_add(1, Ordering::Relaxed);
            })
            .expect("the pool survives a panic");
            assert!(again.iter().all(|c| c.load(Ordering::Relaxed) == 1));
        }
    }
}

#[test]
fn dropping_a_pool_whose_workers_are_parked_joins_them() {
    for threads in [2, 8] {
        let mut pool = SpinPool::new(threads).expect("pool");
        pool.broadcast(8, &|_| {}).expect("no panic");
        std::thread::sleep(SPIN * 5);
        drop(pool);
    }
    // And a pool that never ran a batch.
    drop(SpinPool::new(4).expect("pool"));
}

#[test]
fn disjoint_blocks_write_through_a_send_pointer() {
    // The vector environment's use: each block writes its own index range
    // of one buffer through a `SendPtr`.
    let mut pool = SpinPool::new(3).expect("pool");
    for n in [0, 1, 5, 256, 1001] {
        let mut data = vec![0_u64; n];
        let blocks = n.clamp(1, 24);
        let p = SendPtr(data.as_mut_ptr());
        pool.broadcast(blocks, &|b| {
            for k in block_range(b, blocks, n) {
                // SAFETY: the blocks' ranges are disjoint and `data` outlives
                // the batch.
                unsafe { *p.get().add(k) += k as u64 + 1 };
            }
        })
        .expect("no panic");
        assert!(
            data.iter().enumerate().all(|(k, &v)| v == k as u64 + 1),
            "n = {n}"
        );
    }
}
