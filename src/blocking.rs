//! Blocking file I/O (fsync, atomic writes) called from the session's async code. A journal
//! record's `fdatasync` takes milliseconds on a good disk and seconds on a slow or failing one
//! (status.json's rename retries for up to 2 s on Windows); on a runtime worker that would stall
//! every other task on it — the control endpoint, the front-end's feed, the abort's delivery.

use tokio::runtime::{Handle, RuntimeFlavor};

/// Runs `f`, which blocks, without holding a runtime worker: on a multi-thread runtime the worker
/// first hands its other tasks to a fresh thread (`block_in_place`); outside a runtime, on its
/// blocking threads or on a current-thread one (a one-shot command, where nothing else runs),
/// `f` just runs.
pub fn off_runtime<R>(f: impl FnOnce() -> R) -> R {
    match Handle::try_current() {
        Ok(h) if h.runtime_flavor() == RuntimeFlavor::MultiThread => tokio::task::block_in_place(f),
        _ => f(),
    }
}

#[cfg(test)]
mod tests {
    use super::off_runtime;
    use std::time::{Duration, Instant};

    /// With one worker, a task that blocks in `off_runtime` leaves the runtime free: a ticker on
    /// it goes on ticking (a plain blocking call would hold the only worker and stop it).
    #[test]
    fn a_blocking_call_leaves_the_only_worker_to_the_other_tasks() {
        let rt = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(1)
            .enable_all()
            .build()
            .unwrap();
        let ticks = rt.block_on(async {
            let ticker = tokio::spawn(async {
                let t0 = Instant::now();
                let mut n = 0u32;
                while t0.elapsed() < Duration::from_millis(400) {
                    tokio::time::sleep(Duration::from_millis(10)).await;
                    n += 1;
                }
                n
            });
            tokio::task::yield_now().await;
            let blocker = tokio::spawn(async { off_runtime(|| std::thread::sleep(Duration::from_millis(400))) });
            blocker.await.unwrap();
            ticker.await.unwrap()
        });
        assert!(ticks >= 10, "the ticker ticked {ticks} times while another task blocked");
    }

    #[test]
    fn outside_a_runtime_and_on_a_current_thread_one_it_just_runs() {
        assert_eq!(off_runtime(|| 7), 7);
        let rt = tokio::runtime::Builder::new_current_thread().build().unwrap();
        assert_eq!(rt.block_on(async { off_runtime(|| 8) }), 8);
    }
}
