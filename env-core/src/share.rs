//! Work shared between the calling thread and a rayon pool, without waiting for idle threads.
//!
//! [`share_runs`] steps the runs of a batch on the calling thread and on `threads − 1` helper
//! jobs of the pool together, all taking the next run from one queue. Two ways of handing work
//! to rayon were measured and dropped:
//!
//! - `ThreadPool::install` parks the calling thread on a condition variable while the pool
//!   works and wakes it at the end: two thread hand-offs per step, tens of microseconds each on
//!   a virtual machine, so that two threads were slower than one at N = 256.
//! - A rayon scope (`in_place_scope`) with the caller draining too cannot end before every
//!   spawned job has run, so a step waits for a helper thread to be scheduled even when the
//!   caller has stepped every run itself: on a loaded machine (a compiler or torch's threads on
//!   the same cores) two threads fell to a fifth of one.
//!
//! Here the helpers are detached jobs (`ThreadPool::spawn`) that reach the step through a shared
//! record ([`SharedRuns`]): the calling thread closes it when the queue is empty and then waits
//! only for the runs in progress on other threads; a helper that starts after that finds it
//! closed and returns without touching anything.

use std::any::Any;
use std::panic::{catch_unwind, resume_unwind, AssertUnwindSafe};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, MutexGuard, PoisonError};

/// "Step the next run; false when none is left", with its borrows' lifetime erased (see
/// [`SharedRuns`] for why dereferencing it is sound).
#[derive(Clone, Copy)]
struct StepNext(*const (dyn Fn() -> bool + Sync));

// SAFETY: the pointee is `Sync` (callable from any thread by shared reference); the pointer is
// only dereferenced under the protocol of `SharedRuns`, while the calling thread keeps it alive.
unsafe impl Send for StepNext {}
// SAFETY: as above.
unsafe impl Sync for StepNext {}

/// What the helper jobs of one [`share_runs`] call share with the calling thread (behind an
/// `Arc`: a helper may outlive the call).
///
/// The protocol that makes [`StepNext`] safe to call: a helper reads `open` and raises `active`
/// under the lock, and lowers `active` after its run; the calling thread sets `open` to `None`
/// under the lock and then waits until `active` is zero before the closure (and everything it
/// borrows) goes out of scope. So every call of the closure happens while it is alive.
struct SharedRuns {
    /// The step of the call, until the calling thread closes it.
    open: Mutex<Option<StepNext>>,
    /// Runs being stepped by helpers now.
    active: AtomicUsize,
    /// The first panic of a helper's run, resumed on the calling thread.
    panic: Mutex<Option<Box<dyn Any + Send>>>,
}

/// Locks `mutex`, taking over a poisoned one: every critical section here only reads or
/// writes one value, so a panic elsewhere cannot leave it half updated.
fn lock<T>(mutex: &Mutex<T>) -> MutexGuard<'_, T> {
    mutex.lock().unwrap_or_else(PoisonError::into_inner)
}

impl SharedRuns {
    /// A helper job: steps runs until the queue is empty or the call has closed.
    fn help(&self) {
        loop {
            let step = {
                let open = lock(&self.open);
                let Some(step) = *open else { return };
                self.active.fetch_add(1, Ordering::AcqRel);
                step
            };
            // SAFETY: `active` was raised while `open` was set, under its lock; the calling
            // thread keeps the closure alive until it has cleared `open` and seen `active` at
            // zero (`SharedRuns` docs).
            let outcome = catch_unwind(AssertUnwindSafe(|| unsafe { (*step.0)() }));
            self.active.fetch_sub(1, Ordering::Release);
            match outcome {
                Ok(true) => {}
                Ok(false) => return,
                Err(payload) => {
                    lock(&self.panic).get_or_insert(payload);
                    return;
                }
            }
        }
    }

    /// Closes the call and waits, yielding the core, for the runs still in progress elsewhere
    /// (one run at most per helper).
    fn close(&self) {
        *lock(&self.open) = None;
        while self.active.load(Ordering::Acquire) != 0 {
            std::thread::yield_now();
        }
    }
}

/// Closes the call when dropped, on the normal path and when the calling thread's own run
/// panics alike, so that no helper can use the closure after it is gone.
struct CloseOnDrop<'a>(&'a SharedRuns);

impl Drop for CloseOnDrop<'_> {
    fn drop(&mut self) {
        self.0.close();
    }
}

/// Steps the runs `runs` hands out with `step`, on the calling thread and on the other threads
/// of `pool` (rayon's global pool for `None`) together: each takes the next run from one shared
/// queue until none is left, so the runs balance over the threads however long each takes.
/// Returns the smallest environment index a run reported (an environment stepped after its
/// episode ended); every run is stepped either way. A panic in any run is resumed on the calling
/// thread once no run is in progress.
pub(crate) fn share_runs<I, F>(pool: Option<&rayon::ThreadPool>, runs: I, step: F) -> Result<(), usize>
where
    I: Iterator + Send,
    I::Item: Send,
    F: Fn(I::Item) -> Result<(), usize> + Sync,
{
    let threads = pool.map_or_else(rayon::current_num_threads, rayon::ThreadPool::current_num_threads);
    let helpers = threads.saturating_sub(1).max(1);
    let queue = Mutex::new(runs);
    let failed = AtomicUsize::new(usize::MAX);
    let step_next = || {
        let next = lock(&queue).next();
        let Some(run) = next else { return false };
        if let Err(index) = step(run) {
            failed.fetch_min(index, Ordering::Relaxed);
        }
        true
    };
    let borrowed: &(dyn Fn() -> bool + Sync) = &step_next;
    // SAFETY: only the lifetime changes (same fat pointer); `SharedRuns`' protocol, enforced by
    // `CloseOnDrop` below (declared after `step_next`, so dropped before it), keeps every call
    // within `step_next`'s life.
    let erased: *const (dyn Fn() -> bool + Sync + 'static) = unsafe { std::mem::transmute(borrowed) };
    let shared = Arc::new(SharedRuns {
        open: Mutex::new(Some(StepNext(erased))),
        active: AtomicUsize::new(0),
        panic: Mutex::new(None),
    });
    let closing = CloseOnDrop(&shared);
    for _ in 0..helpers {
        let helper = Arc::clone(&shared);
        match pool {
            Some(pool) => pool.spawn(move || helper.help()),
            None => rayon::spawn(move || helper.help()),
        }
    }
    while step_next() {}
    drop(closing);
    if let Some(payload) = lock(&shared.panic).take() {
        resume_unwind(payload);
    }
    match failed.into_inner() {
        usize::MAX => Ok(()),
        index => Err(index),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pool(threads: usize) -> rayon::ThreadPool {
        rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap()
    }

    #[test]
    fn every_run_is_stepped_once_and_the_smallest_failure_reported() {
        for threads in [1, 2, 4] {
            let pool = pool(threads);
            let mut counts = vec![0u32; 1000];
            let result = share_runs(Some(&pool), counts.chunks_mut(7).enumerate(), |(c, run)| {
                run.iter_mut().for_each(|x| *x += 1);
                if c % 10 == 3 {
                    Err(c * 7)
                } else {
                    Ok(())
                }
            });
            assert_eq!(result, Err(21), "threads {threads}");
            assert!(counts.iter().all(|&x| x == 1), "threads {threads}");
        }
    }

    /// A helper that is busy elsewhere does not hold the call up: the calling thread steps every
    /// run and returns without waiting for the helper to start.
    #[test]
    fn a_busy_pool_does_not_hold_the_call_up() {
        let pool = pool(1);
        let (release, blocked) = std::sync::mpsc::channel::<()>();
        pool.spawn(move || {
            let _ = blocked.recv();
        });
        let mut values = [0u8; 64];
        share_runs(Some(&pool), values.chunks_mut(8), |run| {
            run.fill(1);
            Ok(())
        })
        .unwrap();
        assert!(values.iter().all(|&v| v == 1));
        release.send(()).unwrap();
    }

    #[test]
    fn a_panic_in_a_run_reaches_the_calling_thread() {
        let pool = pool(2);
        let caught = catch_unwind(AssertUnwindSafe(|| {
            let _ = share_runs(Some(&pool), 0..64, |i| {
                assert!(i != 40, "run {i} failed");
                Ok(())
            });
        }));
        let payload = caught.expect_err("the panic is resumed");
        let message = payload.downcast_ref::<String>().map(String::as_str).unwrap_or("");
        assert!(message.contains("run 40 failed"), "{message}");
    }
}
