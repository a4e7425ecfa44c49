//! Running the particles of a stage across cores, results in particle order, with progress.

use crate::error::{Error, Result};
use indicatif::{ProgressBar, ProgressStyle};
use rayon::prelude::*;
use std::io::IsTerminal;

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

/// `f(i)` for i in `indices`, on `threads` threads (0 = all cores); results in the order of
/// `indices`, whatever the thread count, so files do not depend on it.
pub fn map_particles<R: Send>(
    threads: usize,
    indices: &[usize],
    pb: &ProgressBar,
    f: impl Fn(usize) -> R + Sync,
) -> Result<Vec<R>> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| Error::failed(format!("cannot start the thread pool: {e}")))?;
    Ok(pool.install(|| {
        indices
            .par_iter()
            .map(|&i| {
                let r = f(i);
                pb.inc(1);
                r
            })
            .collect()
    }))
}
