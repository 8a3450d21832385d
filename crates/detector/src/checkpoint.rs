//! Checkpoints: one file holding the model, the optimiser state, where the run stands and
//! the resolved config, with a CRC-32 over everything, written atomically.
//!
//! Layout: `R2GCKPT1` (8 bytes) · header length (u64 LE) · header JSON · model (burnpack
//! bytes, ParamIds included so the optimiser state lines up) · optimiser bytes. The header
//! holds the byte lengths, the CRC-32 of the payload, the epoch and step to resume at and the
//! config as TOML. Writing goes to a temporary file, is flushed to disk, then renamed over `NAME`
//! ([`crate::layout::write_atomic_keeping`]):
//! a crash leaves the previous checkpoint intact. Randomness needs no saved state: every draw
//! is a pure function of (seed, epoch, step) (see `run`).

use std::io::Write;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::config::{ConfigError, TrainConfig};

const MAGIC: &[u8; 8] = b"R2GCKPT1";

/// The checkpoint format this build writes, and the newest it reads. Format 1: the files
/// written before the header carried a format (read as 1); format 2 adds `format` and `writer`
/// to the header. Raise it when the layout or the header changes meaning, and keep reading
/// the older formats (`tests/fixtures/` holds one file of each, read by the tests).
pub const FORMAT: u32 = 2;

/// Who wrote a checkpoint that was read from a file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct WrittenBy {
    /// Its checkpoint format ([`FORMAT`] or older).
    pub format: u32,
    /// The writing program and version, e.g. `r2grasp 0.1.0` (empty for format 1).
    pub writer: String,
}

fn format_one() -> u32 {
    1
}

/// Where the run stands.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Progress {
    /// Epoch to continue in (0-based).
    pub epoch: usize,
    /// Steps of that epoch already done.
    pub step_in_epoch: usize,
    /// Steps done in total.
    pub global_step: usize,
    /// Best validation accuracy so far (negative: none yet).
    pub best_accuracy: f64,
}

#[derive(Debug, Serialize, Deserialize)]
struct Header {
    /// Missing in format 1.
    #[serde(default = "format_one")]
    format: u32,
    #[serde(default)]
    writer: String,
    progress: Progress,
    config_toml: String,
    model_len: u64,
    optim_len: u64,
    crc32: u32,
}

/// A checkpoint's contents.
#[derive(Debug, Clone)]
pub struct Checkpoint {
    /// Where the run stands.
    pub progress: Progress,
    /// The resolved config the run was made with.
    pub config_toml: String,
    /// Model weights (burnpack).
    pub model: Vec<u8>,
    /// Optimiser state.
    pub optim: Vec<u8>,
    /// Set when read from a file; writing always stamps [`FORMAT`] and this build.
    pub written_by: Option<WrittenBy>,
}

/// A checkpoint that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    /// Reading or writing failed (the OS error is part of the message, not a separate
    /// cause, so a one-line chain says it once).
    #[error("{}: {cause}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        cause: std::io::Error,
    },
    /// Written by a newer r2grasp in a format this build does not read.
    #[error(
        "{}: checkpoint format {format} (written by {writer}) is newer than this build reads (format {FORMAT} and older); read it with that version or a newer r2grasp",
        path.display()
    )]
    NewerFormat {
        /// The file.
        path: PathBuf,
        /// Its format.
        format: u32,
        /// Its writer.
        writer: String,
    },
    /// Not a checkpoint, truncated, or its checksum does not match.
    #[error("{}: corrupt checkpoint: {reason}", path.display())]
    Corrupt {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
}

impl Checkpoint {
    fn crc(model: &[u8], optim: &[u8], config: &str) -> u32 {
        let mut h = crc32fast::Hasher::new();
        h.update(config.as_bytes());
        h.update(model);
        h.update(optim);
        h.finalize()
    }

    /// Writes atomically ([`crate::layout::write_atomic_keeping`]: temp file, fsync, rename).
    pub fn write(&self, path: &Path) -> Result<(), CheckpointError> {
        self.write_with_previous(path, None)
    }

    /// Writes atomically like [`Checkpoint::write`], first keeping the checkpoint at `path`
    /// (if any) as `previous`: the new file is complete and synced before either rename, so
    /// at every instant `path` or `previous` holds a whole, good checkpoint.
    pub fn write_with_previous(
        &self,
        path: &Path,
        previous: Option<&Path>,
    ) -> Result<(), CheckpointError> {
        let header = Header {
            format: FORMAT,
            writer: format!("r2grasp {}", env!("CARGO_PKG_VERSION")),
            progress: self.progress.clone(),
            config_toml: self.config_toml.clone(),
            model_len: self.model.len() as u64,
            optim_len: self.optim.len() as u64,
            crc32: Self::crc(&self.model, &self.optim, &self.config_toml),
        };
        let header = serde_json::to_vec(&header).expect("header serialises");
        crate::layout::write_atomic_keeping(path, previous, |f| {
            f.write_all(MAGIC)?;
            f.write_all(&(header.len() as u64).to_le_bytes())?;
            f.write_all(&header)?;
            f.write_all(&self.model)?;
            f.write_all(&self.optim)
        })
        .map_err(|e| CheckpointError::Io {
            path: e.path,
            cause: e.cause,
        })
    }

    /// Reads and verifies a checkpoint.
    pub fn read(path: &Path) -> Result<Checkpoint, CheckpointError> {
        let bytes = std::fs::read(path).map_err(|cause| CheckpointError::Io {
            path: path.to_path_buf(),
            cause,
        })?;
        Self::from_bytes(&bytes, path)
    }

    /// Verifies and splits a checkpoint's bytes; `path` names it in errors.
    pub fn from_bytes(bytes: &[u8], path: &Path) -> Result<Checkpoint, CheckpointError> {
        let corrupt = |reason: String| CheckpointError::Corrupt {
            path: path.to_path_buf(),
            reason,
        };
        if bytes.len() < 16 || &bytes[..8] != MAGIC {
            return Err(corrupt("not an r2grasp checkpoint (bad magic)".into()));
        }
        let hlen = u64::from_le_bytes(bytes[8..16].try_into().expect("8 bytes"));
        let body = &bytes[16..];
        if hlen > body.len() as u64 {
            return Err(corrupt(format!(
                "truncated: header of {hlen} bytes, file has {}",
                body.len()
            )));
        }
        let hlen = hlen as usize;
        let header: Header = serde_json::from_slice(&body[..hlen])
            .map_err(|e| corrupt(format!("bad header: {e}")))?;
        if header.format > FORMAT {
            return Err(CheckpointError::NewerFormat {
                path: path.to_path_buf(),
                format: header.format,
                writer: header.writer,
            });
        }
        let rest = &body[hlen..];
        let (m, o) = (header.model_len, header.optim_len);
        if m.checked_add(o) != Some(rest.len() as u64) {
            return Err(corrupt(format!(
                "truncated: expected {} payload bytes, found {}",
                u128::from(m) + u128::from(o),
                rest.len()
            )));
        }
        let (model, optim) = rest.split_at(m as usize);
        if Self::crc(model, optim, &header.config_toml) != header.crc32 {
            return Err(corrupt("checksum mismatch".into()));
        }
        Ok(Checkpoint {
            progress: header.progress,
            config_toml: header.config_toml,
            model: model.to_vec(),
            optim: optim.to_vec(),
            written_by: Some(WrittenBy {
                format: header.format,
                writer: header.writer,
            }),
        })
    }

    /// The config the run was made with, read as [`TrainConfig::from_stored`] reads it (older
    /// configs get the defaults or migrations of the keys added since); `path` names the file.
    pub fn config(&self, path: &Path) -> Result<TrainConfig, ConfigError> {
        let by = match &self.written_by {
            Some(w) if w.writer.is_empty() => format!(", checkpoint format {}", w.format),
            Some(w) => format!(", checkpoint format {} written by {}", w.format, w.writer),
            None => String::new(),
        };
        TrainConfig::from_stored(
            &self.config_toml,
            &format!("{} (stored config{by})", path.display()),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> Checkpoint {
        Checkpoint {
            progress: Progress {
                epoch: 2,
                step_in_epoch: 5,
                global_step: 45,
                best_accuracy: 0.5,
            },
            config_toml: "[run]\nseed = 1\n".into(),
            model: (0..1000u32).map(|i| (i % 251) as u8).collect(),
            optim: vec![7; 300],
            written_by: None,
        }
    }

    #[test]
    fn round_trip_and_corruption() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("last.ckpt");
        sample().write(&p).unwrap();
        // Only the checkpoint itself: no temporary file left behind.
        let names: Vec<_> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names, ["last.ckpt"]);
        let back = Checkpoint::read(&p).unwrap();
        assert_eq!(back.progress, sample().progress);
        assert_eq!(back.model, sample().model);
        // Truncated.
        let bytes = std::fs::read(&p).unwrap();
        std::fs::write(&p, &bytes[..bytes.len() - 10]).unwrap();
        assert!(
            Checkpoint::read(&p)
                .unwrap_err()
                .to_string()
                .contains("last.ckpt: corrupt checkpoint: truncated")
        );
        // One flipped byte in the weights.
        let mut flipped = bytes.clone();
        let n = flipped.len();
        flipped[n - 400] ^= 1;
        std::fs::write(&p, &flipped).unwrap();
        assert!(
            Checkpoint::read(&p)
                .unwrap_err()
                .to_string()
                .contains("checksum mismatch")
        );
        // Keeping the previous one.
        let prev = dir.path().join("prev.ckpt");
        sample().write(&p).unwrap();
        let mut newer = sample();
        newer.progress.global_step = 46;
        newer.write_with_previous(&p, Some(&prev)).unwrap();
        assert_eq!(Checkpoint::read(&p).unwrap().progress.global_step, 46);
        assert_eq!(Checkpoint::read(&prev).unwrap().progress.global_step, 45);
        std::fs::write(&p, b"hello").unwrap();
        assert!(
            Checkpoint::read(&p)
                .unwrap_err()
                .to_string()
                .contains("bad magic")
        );
    }
}
