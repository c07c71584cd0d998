//! A small fixed thread pool for the vector environment's lock-step batches
//! (the Python package's `RetractVectorEnv`).
//!
//! A batch is `f(b)` for every block `b` in `0..blocks`: the calling thread
//! and the workers take blocks (each its own share first, then the rest)
//! until none is left. [`SpinPool::broadcast`] returns when every block has
//! run, each exactly once, and every worker has left the batch: the caller
//! waits for the blocks a worker has taken (and for nothing else: a worker
//! that has not started, which on a loaded machine may not be scheduled
//! for milliseconds, finds the batch done), so nothing of `f` is used after
//! it returns. A panicking block makes it return `Err` after the rest have
//! run. It takes the pool by `&mut`, so batches never nest or overlap. Workers spin for [`SPIN`] after a batch
//! before they park, so a training loop that steps again soon pays no
//! wake-up latency (tens of microseconds for a futex wake-up on a 2-core
//! virtual machine, more than a kinematic batch of 256 environments takes).

use std::cell::UnsafeCell;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// A block of a batch panicked (the other blocks still ran).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BatchPanicked;

impl std::fmt::Display for BatchPanicked {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("a block of the batch panicked")
    }
}

impl std::error::Error for BatchPanicked {}

/// How long an idle worker spins for the next batch before it parks.
pub const SPIN: Duration = Duration::from_micros(200);

/// A job with its lifetime erased: valid only while `broadcast` runs.
type Job = *const (dyn Fn(usize) + Sync + 'static);

struct Shared {
    /// `2 epoch + open`: the batch number, and whether it is open (blocks
    /// may still be taken, the job is valid). One word, so a worker checks
    /// both at once.
    state: AtomicU64,
    /// Workers inside the current batch (joined and not yet left).
    active: AtomicUsize,
    /// Per thread (0: the caller): the next block of its home range, the
    /// `t`-th of `threads` equal ranges of `0..blocks`. A thread takes its
    /// own blocks first, so an environment stays on the core whose caches
    /// hold it, then takes what is left of the others'.
    cursors: Vec<AtomicUsize>,
    blocks: AtomicUsize,
    stop: AtomicBool,
    panicked: AtomicBool,
    /// Per worker: parked (or about to), so the caller must unpark it.
    sleeping: Vec<AtomicBool>,
    /// Written by the caller before it opens a batch; read by a worker only
    /// while it counts in `active` and has seen the batch open.
    job: UnsafeCell<Option<Job>>,
}

// SAFETY: `job` is written only by the thread in `broadcast`, while no
// worker can read it (see `join`), and the pointee is `Sync`.
unsafe impl Sync for Shared {}
unsafe impl Send for Shared {}

/// The pool: `threads - 1` workers besides the calling thread.
pub struct SpinPool {
    shared: Arc<Shared>,
    workers: Vec<JoinHandle<()>>,
}

impl SpinPool {
    /// A pool running batches on `threads` threads (the caller included).
    /// If a worker cannot be started, the ones already started are stopped
    /// and joined before the error is returned.
    pub fn new(threads: usize) -> std::io::Result<Self> {
        let n = threads.max(1) - 1;
        let shared = Arc::new(Shared {
            state: AtomicU64::new(0),
            active: AtomicUsize::new(0),
            cursors: (0..=n).map(|_| AtomicUsize::new(0)).collect(),
            blocks: AtomicUsize::new(0),
            stop: AtomicBool::new(false),
            panicked: AtomicBool::new(false),
            sleeping: (0..n).map(|_| AtomicBool::new(false)).collect(),
            job: UnsafeCell::new(None),
        });
        let mut pool = Self {
            shared,
            workers: Vec::with_capacity(n),
        };
        for w in 0..n {
            let s = Arc::clone(&pool.shared);
            // On an error `pool` is dropped here: its drop stops and joins
            // the workers started so far.
            let handle = std::thread::Builder::new()
                .name(format!("neuroretract-{}", w + 1))
                .spawn(move || worker(&s, w))?;
            pool.workers.push(handle);
        }
        Ok(pool)
    }

    /// Threads a batch runs on, the caller included.
    pub fn threads(&self) -> usize {
        self.workers.len() + 1
    }

    /// Run `f(b)` for every block `b` in `0..blocks`, in parallel; returns
    /// when all are done and no worker is inside the batch. `Err` if any of
    /// them panicked (the others still ran).
    pub fn broadcast(
        &mut self,
        blocks: usize,
        f: &(dyn Fn(usize) + Sync),
    ) -> Result<(), BatchPanicked> {
        let run_all = || {
            let failed = (0..blocks)
                .filter(|&b| catch_unwind(AssertUnwindSafe(|| f(b))).is_err())
                .count();
            if failed == 0 {
                Ok(())
            } else {
                Err(BatchPanicked)
            }
        };
        if self.workers.is_empty() || blocks <= 1 {
            return run_all();
        }
        let s = &*self.shared;
        // SAFETY: a worker reads the job only while it counts in `active`
        // and after it saw this batch open (checked after counting in), and
        // this function returns only after closing the batch and then
        // seeing `active` at 0: the erased lifetime is never exceeded.
        unsafe {
            let job: Job = std::mem::transmute::<*const (dyn Fn(usize) + Sync + '_), Job>(f);
            *s.job.get() = Some(job);
        }
        s.blocks.store(blocks, Ordering::Relaxed);
        let threads = s.cursors.len();
        for (t, c) in s.cursors.iter().enumerate() {
            c.store(t * blocks / threads, Ordering::Relaxed);
        }
        let epoch = (s.state.load(Ordering::Relaxed) >> 1) + 1;
        s.state.store(2 * epoch + 1, Ordering::SeqCst);
        for (w, h) in self.workers.iter().enumerate() {
            if s.sleeping[w].load(Ordering::SeqCst) {
                h.thread().unpark();
            }
        }
        take_blocks(s, f, 0);
        s.state.store(2 * epoch, Ordering::SeqCst);
        let mut k: u32 = 0;
        while s.active.load(Ordering::SeqCst) > 0 {
            k = k.wrapping_add(1);
            if k.is_multiple_of(64) {
                std::thread::yield_now();
            } else {
                std::hint::spin_loop();
            }
        }
        // SAFETY: no worker is inside the batch, and none can enter it.
        unsafe {
            *s.job.get() = None;
        }
        if s.panicked.swap(false, Ordering::AcqRel) {
            Err(BatchPanicked)
        } else {
            Ok(())
        }
    }
}

/// Take and run blocks until none is left: thread `me`'s own range first,
/// then the others'. A panicking block is caught and noted in `panicked`;
/// the thread goes on taking blocks, so every block runs.
fn take_blocks(s: &Shared, f: &(dyn Fn(usize) + Sync), me: usize) {
    let blocks = s.blocks.load(Ordering::Relaxed);
    let threads = s.cursors.len();
    for j in 0..threads {
        let r = (me + j) % threads;
        let end = (r + 1) * blocks / threads;
        loop {
            let b = s.cursors[r].fetch_add(1, Ordering::AcqRel);
            if b >= end {
                break;
            }
            if catch_unwind(AssertUnwindSafe(|| f(b))).is_err() {
                s.panicked.store(true, Ordering::Release);
            }
        }
    }
}

impl Drop for SpinPool {
    fn drop(&mut self) {
        self.shared.stop.store(true, Ordering::SeqCst);
        for h in &self.workers {
            h.thread().unpark();
        }
        for h in self.workers.drain(..) {
            let _ = h.join();
        }
    }
}

fn worker(s: &Shared, w: usize) {
    let mut seen = 0_u64;
    // A batch this worker has not joined yet, open.
    let fresh = |st: u64, seen: u64| st & 1 == 1 && st >> 1 != seen;
    loop {
        let mut start = Instant::now();
        let mut k: u32 = 0;
        let st = loop {
            if s.stop.load(Ordering::Acquire) {
                return;
            }
            let st = s.state.load(Ordering::Acquire);
            if fresh(st, seen) {
                break st;
            }
            k = k.wrapping_add(1);
            if !k.is_multiple_of(64) {
                std::hint::spin_loop();
                continue;
            }
            if start.elapsed() < SPIN {
                // Let another thread have the core if it wants it.
                std::thread::yield_now();
                continue;
            }
            // Announce the nap, then look again: the caller opens a batch
            // before it reads `sleeping` (both SeqCst), so either we see the
            // batch here or it sees us asleep and unparks us.
            s.sleeping[w].store(true, Ordering::SeqCst);
            if !fresh(s.state.load(Ordering::SeqCst), seen) && !s.stop.load(Ordering::SeqCst) {
                std::thread::park_timeout(Duration::from_millis(100));
            }
            s.sleeping[w].store(false, Ordering::SeqCst);
            // Woken (perhaps for a batch the others have finished already):
            // spin again, or a short batch would always be over before this
            // worker wakes, and it would park again at once.
            start = Instant::now();
        };
        seen = st >> 1;
        join(s, st, w + 1);
    }
}

/// Join the batch whose state was `st` (open), if it still is.
fn join(s: &Shared, st: u64, me: usize) {
    // Count in, then look again (both SeqCst): if the batch is still open,
    // its close comes later in the total order, so the caller's wait sees
    // us in `active` and keeps the job alive until we leave.
    s.active.fetch_add(1, Ordering::SeqCst);
    if s.state.load(Ordering::SeqCst) == st {
        // SAFETY: see above.
        if let Some(job) = unsafe { *s.job.get() } {
            let f = unsafe { &*job };
            take_blocks(s, f, me);
        }
    }
    s.active.fetch_sub(1, Ordering::SeqCst);
}

/// A raw pointer that may cross threads: each block touches its own range.
/// Only for `T: Send` (the blocks move access to their items to other
/// threads).
pub struct SendPtr<T: Send>(pub *mut T);

impl<T: Send> Clone for SendPtr<T> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<T: Send> Copy for SendPtr<T> {}

// SAFETY: used only to hand disjoint index ranges to the blocks of one
// `broadcast`, which ends before the pointee may be touched again; the
// items themselves may be sent to another thread (`T: Send`).
unsafe impl<T: Send> Send for SendPtr<T> {}
unsafe impl<T: Send> Sync for SendPtr<T> {}

impl<T: Send> SendPtr<T> {
    /// The pointer (a method, so closures capture the whole `SendPtr`).
    #[inline]
    pub fn get(&self) -> *mut T {
        self.0
    }
}

/// The index range of block `b` of `blocks` over `n` items.
#[inline]
pub fn block_range(b: usize, blocks: usize, n: usize) -> std::ops::Range<usize> {
    (b * n / blocks)..((b + 1) * n / blocks)
}
