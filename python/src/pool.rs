//! A small fixed thread pool for the vector environment's lock-step batches.
//!
//! A batch is `f(b)` for every block `b` in `0..blocks`: the calling thread
//! and the workers take blocks (each its own share first, then the rest)
//! until none is left, and the call returns when every block is done. The caller never waits for
//! a worker that has not started (on a loaded machine it may not be
//! scheduled for milliseconds): it does the blocks itself, and waits only
//! for blocks a worker has taken. Workers spin for [`SPIN`] after a batch
//! before they park, so a training loop that steps again soon pays no
//! wake-up latency (tens of microseconds for a futex wake-up on a 2-core
//! virtual machine, more than a kinematic batch of 256 environments takes).

use std::cell::UnsafeCell;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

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
        let mut workers = Vec::with_capacity(n);
        for w in 0..n {
            let s = Arc::clone(&shared);
            let handle = std::thread::Builder::new()
                .name(format!("neuroretract-{}", w + 1))
                .spawn(move || worker(&s, w))?;
            workers.push(handle);
        }
        Ok(Self { shared, workers })
    }

    /// Threads a batch runs on, the caller included.
    pub fn threads(&self) -> usize {
        self.workers.len() + 1
    }

    /// Run `f(b)` for every block `b` in `0..blocks`, in parallel; returns
    /// when all are done. `Err` if any of them panicked.
    pub fn broadcast(&self, blocks: usize, f: &(dyn Fn(usize) + Sync)) -> Result<(), ()> {
        let run_all = || catch_unwind(AssertUnwindSafe(|| (0..blocks).for_each(f))).map_err(|_| ());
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
        let mine = catch_unwind(AssertUnwindSafe(|| take_blocks(s, f, 0)));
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
        let theirs = s.panicked.swap(false, Ordering::AcqRel);
        if mine.is_err() || theirs {
            Err(())
        } else {
            Ok(())
        }
    }
}

/// Take and run blocks until none is left: thread `me`'s own range first,
/// then the others'.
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
            f(b);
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
            if catch_unwind(AssertUnwindSafe(|| take_blocks(s, f, me))).is_err() {
                s.panicked.store(true, Ordering::Release);
            }
        }
    }
    s.active.fetch_sub(1, Ordering::SeqCst);
}

/// A raw pointer that may cross threads: each block touches its own range.
#[derive(Clone, Copy)]
pub struct SendPtr<T>(pub *mut T);

// SAFETY: used only to hand disjoint index ranges to the blocks of one
// `broadcast`, which ends before the pointee may be touched again.
unsafe impl<T> Send for SendPtr<T> {}
unsafe impl<T> Sync for SendPtr<T> {}

impl<T> SendPtr<T> {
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
