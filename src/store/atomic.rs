//! Write-to-temporary-then-rename, so a crash leaves the old file or the new one, never a torn one.

use crate::error::{Error, Result};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

/// `dest` with `.tmp.<pid>.<host>` appended, in the same folder (a rename across folders may
/// copy). The pid and host tell a later writer whether the temporary's writer still runs
/// (`lock::remove_stale_temporaries`); Slurm tasks on other hosts share the folder.
pub fn temp_name(dest: &Path) -> PathBuf {
    let mut name = dest
        .file_name()
        .map(|n| n.to_os_string())
        .unwrap_or_default();
    name.push(temp_suffix(std::process::id(), &temp_host()));
    dest.with_file_name(name)
}

/// `.tmp.<pid>.<host>`, or `.tmp.<pid>` when the host is unknown.
pub(crate) fn temp_suffix(pid: u32, host: &str) -> String {
    if host.is_empty() {
        format!(".tmp.{pid}")
    } else {
        format!(".tmp.{pid}.{host}")
    }
}

/// This host's name as it goes into file names (letters, digits, '-' and '.').
pub(crate) fn temp_host() -> String {
    super::lock::this_host()
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '.' {
                c
            } else {
                '-'
            }
        })
        .collect()
}

static PUBLISHED: AtomicUsize = AtomicUsize::new(0);

/// True when the test variable `name` is set to `n` (or to anything non-numeric).
pub fn crash_hook(name: &str, n: usize) -> bool {
    match std::env::var(name) {
        Ok(v) => v.trim().parse::<usize>().map(|k| k == n).unwrap_or(true),
        Err(_) => false,
    }
}

/// Flush `tmp` to disk and rename it onto `dest`; then flush the folder entry.
pub fn publish(tmp: &Path, dest: &Path) -> Result<()> {
    let sync = |p: &Path| std::fs::File::open(p).and_then(|f| f.sync_all());
    sync(tmp).map_err(|e| Error::failed(format!("{}: cannot flush: {e}", tmp.display())))?;
    // Test hooks: die as a crash would, before or after the n-th rename of this process.
    let n = PUBLISHED.fetch_add(1, Ordering::SeqCst) + 1;
    if crash_hook("DEMCAL_TEST_DIE_BEFORE_RENAME", n) {
        std::process::abort();
    }
    std::fs::rename(tmp, dest)
        .map_err(|e| Error::failed(format!("{}: cannot rename into place: {e}", dest.display())))?;
    if crash_hook("DEMCAL_TEST_DIE_AFTER_RENAME", n) {
        std::process::abort();
    }
    if let Some(dir) = dest.parent() {
        let _ = sync(if dir.as_os_str().is_empty() {
            Path::new(".")
        } else {
            dir
        });
    }
    Ok(())
}

/// Write bytes atomically (for text outputs: CSV, JSON, SVG...).
pub fn write_atomically(dest: &Path, bytes: &[u8]) -> Result<()> {
    if let Some(dir) = dest.parent() {
        if !dir.as_os_str().is_empty() {
            std::fs::create_dir_all(dir).map_err(|e| {
                Error::failed(format!("{}: cannot create the folder: {e}", dir.display()))
            })?;
        }
    }
    let tmp = temp_name(dest);
    let res = std::fs::File::create(&tmp).and_then(|mut f| f.write_all(bytes));
    if let Err(e) = res {
        let _ = std::fs::remove_file(&tmp);
        return Err(Error::failed(format!(
            "{}: cannot write: {e}",
            tmp.display()
        )));
    }
    publish(&tmp, dest)
}
