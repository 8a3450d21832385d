//! The run directory's guard rails, above the careful checkpoint writer: a finished or
//! running run is never overwritten implicitly, and one process at a time writes into a run
//! directory.
//!
//! - [`prepare`] refuses to start a fresh run in a directory that holds one
//!   ([`RunLayout::RUN_FILES`]); [`Start::Restart`] moves the old run aside to `DIR.old-N` (never
//!   deletes it).
//! - [`RunLock`]: an exclusive advisory lock on `DIR/run.lock`, held for the run's lifetime
//!   (the operating system's file lock through `std::fs::File::try_lock`, not a PID file: the
//!   kernel releases it when the process dies, so a SIGKILLed run never blocks its resume).
//!   The file records the holder's PID and start time for the message a second writer gets.
//!   Readers (`eval run`, `plot`, `detect`) take no lock: checkpoints are replaced by atomic
//!   renames, so a reader always opens a whole one.

use std::fs::{File, OpenOptions, TryLockError};
use std::io::Read;
use std::path::{Path, PathBuf};
use std::time::{SystemTime, UNIX_EPOCH};

use anyhow::{Context, Result, bail};
use detector::RunLayout;

/// How a run starts in its directory.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Start {
    /// A new run: the directory must not hold one.
    #[default]
    Fresh,
    /// Continue the run the directory holds (`--resume`).
    Resume,
    /// Start over: an existing run is moved aside to `DIR.old-N` first (`--restart`).
    Restart,
}

/// An exclusive lock on a run directory, released when dropped or when the process ends.
#[derive(Debug)]
pub struct RunLock {
    _file: File,
    path: PathBuf,
}

impl RunLock {
    /// Locks `dir` (created if missing) for this process, or says who holds it: `DIR is in
    /// use by PID N (started …)`.
    pub fn acquire(dir: &Path) -> Result<RunLock> {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("creating the run directory {}", dir.display()))?;
        let path = RunLayout::new(dir).lock();
        // Held through a read-only descriptor (a file lock needs none other), so that between
        // its writes a run keeps nothing open for writing: a disk can be remounted read-only
        // under a running training, which then stops at its next write.
        OpenOptions::new()
            .write(true)
            .create(true)
            .truncate(false)
            .open(&path)
            .with_context(|| format!("creating {}", path.display()))?;
        let mut file = File::open(&path).with_context(|| format!("opening {}", path.display()))?;
        match file.try_lock() {
            Ok(()) => {}
            Err(TryLockError::WouldBlock) => {
                let mut holder = String::new();
                let _ = file.read_to_string(&mut holder);
                bail!(
                    "{} is in use by {}; wait for that run to end or choose another --out",
                    dir.display(),
                    describe_holder(&holder)
                );
            }
            Err(TryLockError::Error(e)) => {
                return Err(e).with_context(|| format!("locking {}", path.display()));
            }
        }
        let started = SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .map_or(0, |d| d.as_secs());
        let record = format!("pid {}\nstarted {started}\n", std::process::id());
        std::fs::write(&path, record).with_context(|| format!("writing {}", path.display()))?;
        Ok(RunLock { _file: file, path })
    }

    /// The lock file.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

/// `PID 123 (started 2026-12-15 20:31:07 UTC, 42 s ago)` from a lock file's record.
fn describe_holder(record: &str) -> String {
    let field = |name: &str| {
        record
            .lines()
            .find_map(|l| l.strip_prefix(name).map(str::trim))
            .and_then(|v| v.parse::<u64>().ok())
    };
    let now = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    match (field("pid "), field("started ")) {
        (Some(pid), Some(t)) => format!(
            "PID {pid} (started {}, {} s ago)",
            utc(t),
            now.saturating_sub(t)
        ),
        (Some(pid), None) => format!("PID {pid}"),
        _ => "another process".into(),
    }
}

/// A Unix time as `YYYY-MM-DD HH:MM:SS UTC`.
fn utc(secs: u64) -> String {
    i64::try_from(secs)
        .ok()
        .and_then(|s| chrono::DateTime::from_timestamp(s, 0))
        .map_or_else(
            || format!("unix time {secs}"),
            |t| t.format("%Y-%m-%d %H:%M:%S UTC").to_string(),
        )
}

/// The first `DIR.old-N` (N = 1, 2, …) that does not exist.
fn aside(dir: &Path) -> PathBuf {
    let name = dir
        .file_name()
        .map_or_else(|| "run".into(), |n| n.to_string_lossy().into_owned());
    (1..)
        .map(|n| dir.with_file_name(format!("{name}.old-{n}")))
        .find(|p| !p.exists())
        .expect("a free name")
}

/// Makes `dir` ready for a run started as `start` and locks it: a fresh start in a directory
/// holding a run is refused (naming the directory, its run files and the two ways on);
/// [`Start::Restart`] first moves such a run to `DIR.old-N` (returned), under the old run's
/// lock, so a run still writing there is never moved.
pub fn prepare(dir: &Path, start: Start) -> Result<(RunLock, Option<PathBuf>)> {
    let present = RunLayout::new(dir).present_run_files();
    match start {
        Start::Fresh if !present.is_empty() => bail!(
            "{} already holds a run ({}); continue it with --resume, start over with --restart \
             (moves it to {}), or choose another --out",
            dir.display(),
            present.join(", "),
            aside(dir).display()
        ),
        Start::Restart if !present.is_empty() => {
            let old_lock = RunLock::acquire(dir)?;
            let to = aside(dir);
            std::fs::rename(dir, &to).with_context(|| {
                format!(
                    "moving the old run {} aside to {}",
                    dir.display(),
                    to.display()
                )
            })?;
            let lock = RunLock::acquire(dir)?;
            drop(old_lock);
            Ok((lock, Some(to)))
        }
        _ => Ok((RunLock::acquire(dir)?, None)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn civil_dates() {
        // Reference values: `date -u -d @SECS` (GNU coreutils).
        assert_eq!(utc(0), "1970-01-01 00:00:00 UTC");
        assert_eq!(utc(951_782_400), "2000-02-29 00:00:00 UTC");
        assert_eq!(utc(1_797_366_667), "2026-12-15 20:31:07 UTC");
    }

    #[test]
    fn fresh_refuses_restart_moves_aside_and_the_lock_is_exclusive() {
        let root = tempfile::tempdir().unwrap();
        let dir = root.path().join("run");
        // An empty or missing directory takes a fresh run.
        let (lock, moved) = prepare(&dir, Start::Fresh).unwrap();
        assert!(moved.is_none() && lock.path().ends_with("run.lock"));
        // A second writer is refused, naming this process.
        let e = format!("{:#}", RunLock::acquire(&dir).unwrap_err());
        assert!(
            e.contains("is in use by PID ") && e.contains(&std::process::id().to_string()),
            "{e}"
        );
        drop(lock);
        std::fs::write(dir.join("config.toml"), "x").unwrap();
        std::fs::write(dir.join("last.ckpt"), "y").unwrap();
        let e = format!("{:#}", prepare(&dir, Start::Fresh).unwrap_err());
        assert!(
            e.contains("already holds a run (config.toml, last.ckpt)")
                && e.contains("--resume")
                && e.contains("--restart")
                && e.contains("run.old-1"),
            "{e}"
        );
        // Restart moves the old run aside, intact; a second restart picks the next name.
        let (_lock, moved) = prepare(&dir, Start::Restart).unwrap();
        let moved = moved.unwrap();
        assert!(moved.ends_with("run.old-1"));
        assert_eq!(
            std::fs::read_to_string(moved.join("last.ckpt")).unwrap(),
            "y"
        );
        assert!(RunLayout::new(&dir).present_run_files().is_empty());
        std::fs::write(dir.join("metrics.jsonl"), "{}").unwrap();
        drop(_lock);
        let (_lock, moved) = prepare(&dir, Start::Restart).unwrap();
        assert!(moved.unwrap().ends_with("run.old-2"));
        // Resume takes the directory as it is.
        drop(_lock);
        std::fs::write(dir.join("config.toml"), "z").unwrap();
        let (_lock, moved) = prepare(&dir, Start::Resume).unwrap();
        assert!(moved.is_none() && dir.join("config.toml").exists());
    }
}
