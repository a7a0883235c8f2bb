//! Runs seeds on a bounded number of threads: one agent (its Q-table) per running seed, so the
//! memory stays at `threads` tables however many seeds there are.

use super::protocol::{Protocol, SeedCurve, run_seed};
use crate::config::input::Input;
use crate::sim::ResponseModel;
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

/// The curves of `seeds` in seed order, computed on at most `threads` threads.
pub fn run_seeds(input: &Input, model: &ResponseModel, p: &Protocol, seeds: &[u64], threads: usize, tick: &(dyn Fn() + Sync)) -> Vec<SeedCurve> {
    map_seeds(seeds, threads, |seed| run_seed(input, model, p, seed, tick))
}

/// `job(seed)` for every seed, in seed order, on at most `threads` threads.
pub fn map_seeds<T: Send>(seeds: &[u64], threads: usize, job: impl Fn(u64) -> T + Sync) -> Vec<T> {
    let next = AtomicUsize::new(0);
    let out: Mutex<Vec<Option<T>>> = Mutex::new((0..seeds.len()).map(|_| None).collect());
    let workers = threads.clamp(1, seeds.len().max(1));
    std::thread::scope(|sc| {
        for _ in 0..workers {
            sc.spawn(|| {
                loop {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    let Some(&seed) = seeds.get(i) else { break };
                    let c = job(seed);
                    out.lock().unwrap_or_else(|e| e.into_inner())[i] = Some(c);
                }
            });
        }
    });
    out.into_inner()
        .unwrap_or_else(|e| e.into_inner())
        .into_iter()
        .map(|c| c.expect("every seed ran"))
        .collect()
}

/// The cores this process may use.
pub fn cores() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}
