//! Running the particles of a stage across cores, results in particle order, with progress.

use crate::error::{Error, Result};
use indicatif::{ProgressBar, ProgressStyle};
use std::io::IsTerminal;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

/// A progress display: a bar on a terminal, nothing otherwise (stages print plain lines).
pub fn progress(len: u64, what: &str) -> ProgressBar {
    if !std::io::stderr().is_terminal() {
        return ProgressBar::hidden();
    }
    let pb = ProgressBar::new(len);
    pb.set_style(
        ProgressStyle::with_template(
            "{prefix} [{bar:30}] {pos}/{len} particles  {msg}  {elapsed_precise} ETA {eta}",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar())
        .progress_chars("=> "),
    );
    pb.set_prefix(what.to_string());
    pb
}

/// The threads `run.threads` asks for (0 = all cores).
pub fn thread_count(threads: usize) -> usize {
    if threads > 0 {
        return threads;
    }
    std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1)
}

/// The order `map_longest_first` starts items in: by decreasing cost, ties (and costs that
/// are not finite numbers, taken as 0) by increasing index.
pub fn longest_first(cost: &[f64], n: usize) -> Vec<usize> {
    let c = |i: usize| {
        cost.get(i)
            .copied()
            .filter(|c| c.is_finite())
            .unwrap_or(0.0)
    };
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&a, &b| c(b).total_cmp(&c(a)).then(a.cmp(&b)));
    order
}

/// `f(item)` for every item on `threads` threads (0 = all cores), longest first: a free
/// thread always takes the next item of `longest_first(cost)` from one shared queue, so the
/// cheap items fill the cores at the end of a step instead of one costly item running alone
/// (LPT scheduling). Results are in item order, whatever the thread count or the timing,
/// so files do not depend on them.
pub fn map_longest_first<T: Send, R: Send>(
    threads: usize,
    items: Vec<T>,
    cost: &[f64],
    pb: &ProgressBar,
    f: impl Fn(T) -> R + Sync,
) -> Result<Vec<R>> {
    let n = items.len();
    let order = longest_first(cost, n);
    let slots: Vec<Mutex<Option<T>>> = items.into_iter().map(|t| Mutex::new(Some(t))).collect();
    let results: Vec<Mutex<Option<R>>> = (0..n).map(|_| Mutex::new(None)).collect();
    let next = AtomicUsize::new(0);
    let work = || {
        while let Some(&i) = order.get(next.fetch_add(1, Ordering::Relaxed)) {
            let item = slots[i].lock().ok().and_then(|mut s| s.take());
            if let Some(item) = item {
                let r = f(item);
                if let Ok(mut s) = results[i].lock() {
                    *s = Some(r);
                }
                pb.inc(1);
            }
        }
    };
    let workers = thread_count(threads).clamp(1, n.max(1));
    let panicked = std::thread::scope(|s| {
        let handles: Vec<_> = (0..workers)
            .map(|_| std::thread::Builder::new().spawn_scoped(s, work))
            .collect();
        let mut bad = false;
        for h in handles {
            match h {
                Ok(h) => bad |= h.join().is_err(),
                Err(e) => return Err(Error::failed(format!("cannot start a thread: {e}"))),
            }
        }
        Ok(bad)
    })?;
    if panicked {
        return Err(Error::failed("internal: a worker thread panicked"));
    }
    results
        .into_iter()
        .enumerate()
        .map(|(i, r)| {
            r.into_inner()
                .ok()
                .flatten()
                .ok_or_else(|| Error::failed(format!("internal: item {i} was not run")))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn longest_first_orders_by_cost_then_index() {
        let cost = [1.0, 5.0, f64::NAN, 5.0, 0.5];
        assert_eq!(longest_first(&cost, 5), vec![1, 3, 0, 4, 2]);
        // Missing costs (no timing of the step before) give index order.
        assert_eq!(longest_first(&[], 3), vec![0, 1, 2]);
    }

    #[test]
    fn results_come_in_item_order_and_one_thread_runs_longest_first() {
        let cost = [0.1, 3.0, 2.0, 0.2, 9.0];
        let pb = ProgressBar::hidden();
        let started = Mutex::new(Vec::new());
        let out = map_longest_first(1, (0..5).collect(), &cost, &pb, |i: usize| {
            started.lock().unwrap().push(i);
            i * 10
        })
        .unwrap();
        assert_eq!(out, vec![0, 10, 20, 30, 40]);
        assert_eq!(started.into_inner().unwrap(), vec![4, 1, 2, 3, 0]);
        for threads in [2, 3, 8] {
            let out = map_longest_first(threads, (0..5).collect(), &cost, &pb, |i: usize| i * 10)
                .unwrap();
            assert_eq!(out, vec![0, 10, 20, 30, 40], "{threads} threads");
        }
        let empty: Vec<usize> = map_longest_first(2, Vec::new(), &[], &pb, |i: usize| i).unwrap();
        assert!(empty.is_empty());
    }
}
