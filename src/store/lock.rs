//! The run directory's writer lock, `<run>/.lock`: one writing command at a time, so that two
//! `demcal run` on one folder never mix their files. The lock is flock(2), not blocking:
//! the kernel releases it when its holder dies, even by SIGKILL, so a crash never leaves a lock
//! to delete by hand. While held exclusively the file names its holder; released, it is empty.
//!
//! Taking the exclusive lock is also the moment no other writer of this host can be running,
//! so the temporaries that crashed writers left (`NAME.tmp.<pid>.<host>`) are removed then.

use crate::error::{Error, Result};
use rustix::fs::FlockOperation;
use std::fs::File;
use std::io::{Read, Seek, Write};
use std::path::{Path, PathBuf};

/// The lock file of a run directory.
pub fn lock_path(run_dir: &Path) -> PathBuf {
    run_dir.join(".lock")
}

/// How a command writes into the run directory.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Access {
    /// Whole stage files (every writing command but the part writers): alone.
    Exclusive,
    /// Its own part files only (`compact`/`shear --particles`): many part writers at once,
    /// never beside an exclusive writer.
    Shared,
}

/// A held lock; released when dropped (or when the process dies).
#[derive(Debug)]
pub struct RunLock {
    file: File,
    access: Access,
}

impl RunLock {
    /// Take the lock of `run_dir` (created if missing) for `command` (the words recorded for a
    /// refused writer to read), or say who holds it.
    pub fn acquire(run_dir: &Path, access: Access, command: &str) -> Result<RunLock> {
        let path = lock_path(run_dir);
        std::fs::create_dir_all(run_dir).map_err(|e| {
            Error::failed(format!(
                "{}: cannot create the folder: {e}",
                run_dir.display()
            ))
        })?;
        // Never truncated on open: the holder's words must survive a refused writer's open.
        let mut file = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&path)
            .map_err(|e| Error::failed(format!("{}: cannot open the lock: {e}", path.display())))?;
        let op = match access {
            Access::Exclusive => FlockOperation::NonBlockingLockExclusive,
            Access::Shared => FlockOperation::NonBlockingLockShared,
        };
        match rustix::fs::flock(&file, op) {
            Ok(()) => {}
            Err(e) if e == rustix::io::Errno::WOULDBLOCK => {
                return Err(busy(run_dir, &path, &mut file))
            }
            Err(e) => {
                return Err(Error::failed(format!(
                    "{}: cannot take the lock: {e}",
                    path.display()
                )))
            }
        }
        // Shared holders cannot all sign one file: they leave it empty (a crashed exclusive
        // holder's words would otherwise name the wrong writer).
        let words = match access {
            Access::Exclusive => holder_words(command),
            Access::Shared => String::new(),
        };
        rewrite(&mut file, &words)
            .map_err(|e| Error::failed(format!("{}: cannot write: {e}", path.display())))?;
        Ok(RunLock { file, access })
    }
}

impl Drop for RunLock {
    fn drop(&mut self) {
        // Empty again, so a finished command leaves the lock file as it found it; the kernel
        // drops the lock itself when the file closes.
        if self.access == Access::Exclusive {
            let _ = rewrite(&mut self.file, "");
        }
    }
}

fn rewrite(f: &mut File, text: &str) -> std::io::Result<()> {
    f.set_len(0)?;
    f.rewind()?;
    f.write_all(text.as_bytes())
}

/// What the exclusive holder writes in the lock file: `key: value` lines.
fn holder_words(command: &str) -> String {
    let now = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0);
    format!(
        "pid: {}\nhost: {}\ncommand: {command}\nstarted_utc: {}\n",
        std::process::id(),
        this_host(),
        super::time::format_utc(now)
    )
}

/// The refusal of a second writer, naming the holder from the lock file's words.
fn busy(run_dir: &Path, path: &Path, file: &mut File) -> Error {
    let mut text = String::new();
    let _ = file.read_to_string(&mut text);
    let field = |k: &str| {
        text.lines()
            .find_map(|l| l.strip_prefix(k)?.strip_prefix(": "))
            .map(str::trim)
            .filter(|v| !v.is_empty())
    };
    let holder = match (field("pid"), field("command")) {
        (Some(pid), Some(cmd)) => format!(
            "pid {pid} on host {}, `{cmd}`, started {}",
            field("host").unwrap_or("?"),
            field("started_utc").unwrap_or("?")
        ),
        _ => "part writers (`compact`/`shear --particles`), which share the lock and sign no name"
            .to_string(),
    };
    Error::input(format!(
        "{}: another demcal is writing into this run directory ({holder}; lock {}); wait for it to end, or give another --run-dir",
        run_dir.display(),
        path.display()
    ))
}

/// This host's name ("" when unknown): temporaries and locks say where their writer runs.
pub fn this_host() -> String {
    std::fs::read_to_string("/proc/sys/kernel/hostname")
        .or_else(|_| std::fs::read_to_string("/etc/hostname"))
        .map(|s| s.trim().to_string())
        .unwrap_or_default()
}

/// True when process `pid` runs on this host (a zombie, killed but not yet reaped, does not).
pub fn process_alive(pid: u64) -> bool {
    match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
        // The state follows the command name, which is in parentheses and may hold spaces.
        Ok(stat) => stat
            .rsplit_once(')')
            .and_then(|(_, rest)| rest.split_whitespace().next())
            .is_some_and(|state| state != "Z" && state != "X"),
        Err(_) => false,
    }
}

/// The writer of a temporary named by `atomic::temp_name`: pid, and host when recorded.
fn temp_writer(name: &str) -> Option<(u64, Option<&str>)> {
    name.match_indices(".tmp.").find_map(|(i, _)| {
        if i == 0 {
            return None;
        }
        let rest = &name[i + 5..];
        let (pid, host) = match rest.split_once('.') {
            Some((p, h)) if !h.is_empty() => (p, Some(h)),
            Some(_) => return None,
            None => (rest, None),
        };
        let digits = !pid.is_empty() && pid.bytes().all(|b| b.is_ascii_digit());
        Some((pid.parse().ok().filter(|_| digits)?, host))
    })
}

/// Remove the temporaries under `run_dir` whose writer is dead: written on this host (or by a
/// demcal that did not record the host) by a process that no longer runs. Returns them.
/// A temporary of another host is kept: its writer (a Slurm task) may be running there.
pub fn remove_stale_temporaries(run_dir: &Path) -> Vec<PathBuf> {
    let host = super::atomic::temp_host();
    let mut removed = Vec::new();
    let mut stack = vec![run_dir.to_path_buf()];
    while let Some(dir) = stack.pop() {
        let Ok(entries) = std::fs::read_dir(&dir) else {
            continue;
        };
        for e in entries.flatten() {
            let Ok(kind) = e.file_type() else { continue };
            let name = e.file_name().to_string_lossy().to_string();
            if kind.is_dir() {
                stack.push(e.path());
                continue;
            }
            if !kind.is_file() {
                continue;
            }
            let Some((pid, from)) = temp_writer(&name) else {
                continue;
            };
            let ours = from.is_none_or(|h| h == host);
            if ours && !process_alive(pid) && std::fs::remove_file(e.path()).is_ok() {
                removed.push(e.path());
            }
        }
    }
    removed.sort();
    removed
}

#[cfg(test)]
mod tests {
    use super::super::atomic::{temp_host, temp_suffix};
    use super::*;

    #[test]
    fn temporaries_are_recognised_by_name() {
        assert_eq!(temp_writer("step_001.h5.tmp.123"), Some((123, None)));
        assert_eq!(
            temp_writer("step_001.h5.tmp.123.node-7.cluster"),
            Some((123, Some("node-7.cluster")))
        );
        for not in [
            "step_001.h5",
            ".tmp.12",
            "a.tmp.",
            "a.tmp.x1",
            "a.tmp.12.",
            "notes.tmp.txt",
        ] {
            assert_eq!(temp_writer(not), None, "{not}");
        }
    }

    #[test]
    fn the_lock_is_exclusive_shared_among_parts_and_emptied_on_release() {
        let dir = tempfile::tempdir().unwrap();
        let a = RunLock::acquire(dir.path(), Access::Exclusive, "demcal run").unwrap();
        let words = std::fs::read_to_string(lock_path(dir.path())).unwrap();
        assert!(
            words.contains(&format!("pid: {}", std::process::id())),
            "{words}"
        );
        // flock locks belong to the open file, so a second open in this process is refused too.
        for access in [Access::Exclusive, Access::Shared] {
            let e = RunLock::acquire(dir.path(), access, "demcal sample").unwrap_err();
            let msg = e.to_string();
            assert!(
                msg.contains("another demcal is writing")
                    && msg.contains(&format!("pid {}", std::process::id()))
                    && msg.contains("`demcal run`"),
                "{msg}"
            );
        }
        drop(a);
        assert_eq!(std::fs::read_to_string(lock_path(dir.path())).unwrap(), "");
        let p1 = RunLock::acquire(dir.path(), Access::Shared, "p1").unwrap();
        let _p2 = RunLock::acquire(dir.path(), Access::Shared, "p2").unwrap();
        let e = RunLock::acquire(dir.path(), Access::Exclusive, "demcal run").unwrap_err();
        assert!(e.to_string().contains("part writers"), "{e}");
        drop(p1);
    }

    #[test]
    fn only_the_temporaries_of_dead_writers_of_this_host_are_removed() {
        let dir = tempfile::tempdir().unwrap();
        let sub = dir.path().join("shear/N200");
        std::fs::create_dir_all(&sub).unwrap();
        let here = |pid: u32| temp_suffix(pid, &temp_host());
        let dead = 4_000_000_000u32;
        let files = [
            (sub.join(format!("step_001.h5.tmp.{dead}")), true),
            (sub.join(format!("step_002.h5{}", here(dead))), true),
            (dir.path().join(format!("run.json{}", here(dead))), true),
            (
                sub.join(format!("step_003.h5{}", here(std::process::id()))),
                false,
            ),
            (sub.join(format!("step_004.h5.tmp.{dead}.elsewhere")), false),
            (sub.join("step_005.h5"), false),
        ];
        for (f, _) in &files {
            std::fs::write(f, b"x").unwrap();
        }
        let removed = remove_stale_temporaries(dir.path());
        for (f, stale) in &files {
            assert_eq!(!f.exists(), *stale, "{}", f.display());
            assert_eq!(removed.contains(f), *stale, "{}", f.display());
        }
    }
}
