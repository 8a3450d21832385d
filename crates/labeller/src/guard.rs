//! Which paths the labelling service may read and write: only inside the dataset folder.
//!
//! A path a request names (`GET /files/01/pcd0100r.png`) is checked by [`request_path`]: it
//! must be relative, made of plain names (no `..`, no `.` tricks, no backslash, no NUL), and
//! once symlinks are followed ([`inside`]) it must still lie inside the folder. The label files
//! a save writes come from the dataset's listing, and pass [`inside`] and [`writable`] too, so a
//! label file that is a symlink (inside the folder or out of it) is refused rather than
//! followed.

use std::path::{Component, Path, PathBuf};

/// Why a path was refused.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Refusal(pub String);

impl std::fmt::Display for Refusal {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

/// Longest request path accepted, bytes.
pub const MAX_PATH_BYTES: usize = 1024;

/// The file a request's `relative` path names under `root` (canonical), or why it is refused:
/// an absolute path, a `..` component, a backslash or NUL, an empty or overlong path, or one
/// that leaves `root` through a symlink. The file need not exist (the caller answers 404).
pub fn request_path(root: &Path, relative: &str) -> Result<PathBuf, Refusal> {
    if relative.is_empty() {
        return Err(Refusal("an empty path".into()));
    }
    if relative.len() > MAX_PATH_BYTES {
        return Err(Refusal(format!(
            "a path of {} bytes (at most {MAX_PATH_BYTES})",
            relative.len()
        )));
    }
    if relative.contains('\0') || relative.contains('\\') {
        return Err(Refusal(format!(
            "`{}`: a backslash or NUL in the path",
            relative.escape_default()
        )));
    }
    let rel = Path::new(relative);
    if rel.is_absolute() || relative.starts_with('/') {
        return Err(Refusal(format!(
            "`{relative}`: an absolute path (paths are relative to the dataset folder)"
        )));
    }
    for c in rel.components() {
        match c {
            Component::Normal(_) => {}
            Component::ParentDir => {
                return Err(Refusal(format!(
                    "`{relative}`: `..` leaves the dataset folder"
                )));
            }
            Component::CurDir | Component::RootDir | Component::Prefix(_) => {
                return Err(Refusal(format!("`{relative}`: not a plain relative path")));
            }
        }
    }
    let path = root.join(rel);
    inside(root, &path)?;
    Ok(path)
}

/// Whether `path` lies inside `root` (canonical) once every symlink on the way is followed.
/// A path that does not exist is judged by its deepest existing ancestor.
pub fn inside(root: &Path, path: &Path) -> Result<(), Refusal> {
    let mut probe = path.to_path_buf();
    let mut rest = Vec::new();
    let resolved = loop {
        match probe.canonicalize() {
            Ok(p) => break p,
            Err(_) => {
                let Some(name) = probe.file_name().map(|n| n.to_os_string()) else {
                    return Err(Refusal(format!("{}: cannot be resolved", path.display())));
                };
                rest.push(name);
                if !probe.pop() {
                    return Err(Refusal(format!("{}: cannot be resolved", path.display())));
                }
            }
        }
    };
    let full = rest.iter().rev().fold(resolved, |p, n| p.join(n));
    if full.starts_with(root) {
        Ok(())
    } else {
        Err(Refusal(format!(
            "{}: outside the dataset folder {} (it resolves to {})",
            path.display(),
            root.display(),
            full.display()
        )))
    }
}

/// Whether a save may replace the file at `path`: it is inside `root` ([`inside`]) and is not a
/// symlink (replacing a link would write somewhere the listing never named) nor a folder.
pub fn writable(root: &Path, path: &Path) -> Result<(), Refusal> {
    inside(root, path)?;
    match std::fs::symlink_metadata(path) {
        Ok(m) if m.file_type().is_symlink() => Err(Refusal(format!(
            "{}: a symlink; the labeller writes only plain files",
            path.display()
        ))),
        Ok(m) if m.is_dir() => Err(Refusal(format!("{}: a folder", path.display()))),
        _ => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn root() -> (tempfile::TempDir, PathBuf) {
        let d = tempfile::tempdir().unwrap();
        let r = d.path().join("data");
        std::fs::create_dir_all(r.join("01")).unwrap();
        std::fs::write(r.join("01/pcd0100r.png"), b"x").unwrap();
        let canonical = r.canonicalize().unwrap();
        (d, canonical)
    }

    #[test]
    fn plain_relative_paths_resolve_inside() {
        let (_d, r) = root();
        assert_eq!(
            request_path(&r, "01/pcd0100r.png").unwrap(),
            r.join("01/pcd0100r.png")
        );
        // Missing files are judged by their folder (the caller answers 404).
        assert_eq!(
            request_path(&r, "02/new.png").unwrap(),
            r.join("02/new.png")
        );
    }

    #[test]
    fn traversal_absolute_and_odd_paths_are_refused() {
        let (_d, r) = root();
        for bad in [
            "../secret",
            "01/../../secret",
            "/etc/passwd",
            "01\\..\\x",
            "a\0b",
            "",
            "./01/pcd0100r.png",
        ] {
            let e = request_path(&r, bad).unwrap_err();
            assert!(!e.0.is_empty(), "{bad:?}");
        }
        assert!(request_path(&r, &"a/".repeat(600)).is_err());
    }

    #[cfg(unix)]
    #[test]
    fn symlinks_out_of_the_folder_are_refused_and_links_are_never_written() {
        let (d, r) = root();
        let outside = d.path().join("outside");
        std::fs::create_dir_all(&outside).unwrap();
        std::fs::write(outside.join("secret.png"), b"s").unwrap();
        std::os::unix::fs::symlink(outside.join("secret.png"), r.join("leak.png")).unwrap();
        std::os::unix::fs::symlink(&outside, r.join("away")).unwrap();
        let e = request_path(&r, "leak.png").unwrap_err();
        assert!(e.0.contains("outside the dataset folder"), "{e}");
        assert!(request_path(&r, "away/secret.png").is_err());
        assert!(request_path(&r, "away/new.txt").is_err());
        // A link that stays inside may be read, but never written through.
        std::os::unix::fs::symlink(r.join("01/pcd0100r.png"), r.join("inner.png")).unwrap();
        assert!(request_path(&r, "inner.png").is_ok());
        let e = writable(&r, &r.join("inner.png")).unwrap_err();
        assert!(e.0.contains("symlink"), "{e}");
        assert!(writable(&r, &r.join("01/pcd0100cpos.txt")).is_ok());
    }
}
