//! The harness of the tests that need something from outside the repository.
//!
//! A test that needs the real Cornell sample (`$CORNELL_SAMPLE`) or a tmpfs (root) returns
//! [`Outcome`]: `Err(Skip)` when its input is missing. The [`harness!`] macro runs such tests
//! in a `harness = false` test target with libtest-mimic, which looks and behaves like the
//! built-in harness (filters, `--list`, `--test-threads`, the summary line), so that:
//!
//! - outside CI, a skipped test is reported as `ignored (REASON)` on its own line and counted
//!   in the summary's `N ignored`, where `cargo test` shows it (an `eprintln!` in a passing
//!   test is hidden);
//! - under `CI=true`, a skip is a failure naming what was missing: CI must not go green
//!   without the inputs it was meant to test.
//!
//! A test may also return `()`, like a `#[test]` function; a panic fails it as usual.

use std::path::{Path, PathBuf};

use libtest_mimic::{Arguments, Completion, Failed, Trial};

/// A test that could not run because its input is missing, and why.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Skip {
    reason: String,
}

impl Skip {
    /// A skip with the reason shown beside the test's name.
    pub fn new(reason: impl Into<String>) -> Skip {
        Skip {
            reason: reason.into(),
        }
    }

    /// Why the test was skipped.
    pub fn reason(&self) -> &str {
        &self.reason
    }
}

/// The result of a test run by [`harness!`]: `Ok(())` passed, `Err(Skip)` skipped.
pub type Outcome = Result<(), Skip>;

/// What a test function may return: `()` or an [`Outcome`].
pub trait IntoOutcome {
    /// The outcome.
    fn into_outcome(self) -> Outcome;
}

impl IntoOutcome for () {
    fn into_outcome(self) -> Outcome {
        Ok(())
    }
}

impl IntoOutcome for Outcome {
    fn into_outcome(self) -> Outcome {
        self
    }
}

/// Whether this is a CI run (`CI=true`, as `.ci/run` is started and most CI services set).
pub fn in_ci() -> bool {
    std::env::var("CI").is_ok_and(|v| v == "true" || v == "1")
}

/// The workspace root (relative `$CORNELL_SAMPLE` paths are taken from here).
pub fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// The real Cornell sample: `$CORNELL_SAMPLE` (relative paths from the workspace root), or a
/// [`Skip`] saying how to set it.
///
/// # Panics
/// When the variable is set but names no directory: a run that asked for real data must not
/// skip it.
pub fn cornell_sample() -> Result<PathBuf, Skip> {
    cornell_sample_from(std::env::var_os("CORNELL_SAMPLE"))
}

fn cornell_sample_from(value: Option<std::ffi::OsString>) -> Result<PathBuf, Skip> {
    let Some(value) = value.filter(|v| !v.is_empty()) else {
        return Err(Skip::new(
            "CORNELL_SAMPLE is not set: point it at the 50-image Cornell sample, \
             CORNELL_SAMPLE=../shared/cornell-sample",
        ));
    };
    let path = PathBuf::from(value);
    let path = if path.is_relative() {
        workspace_root().join(path)
    } else {
        path
    };
    assert!(
        path.is_dir(),
        "CORNELL_SAMPLE={} is not a directory",
        path.display()
    );
    Ok(path)
}

/// The real sample when `$CORNELL_SAMPLE` is set, else `fallback`, for a test that runs on
/// either (it prints which it took).
///
/// # Panics
/// Under `CI=true` when the variable is unset (as a skip fails there), or when it names no
/// directory.
pub fn cornell_sample_or(fallback: PathBuf) -> PathBuf {
    match cornell_sample() {
        Ok(dir) => dir,
        Err(skip) if in_ci() => panic!("{}; CI=true requires the real sample", skip.reason),
        Err(skip) => {
            eprintln!("{}; using {} instead", skip.reason, fallback.display());
            fallback
        }
    }
}

/// What a skip becomes: ignored with its reason, or under CI a failure.
fn conclude(outcome: Outcome, ci: bool) -> Result<Completion, Failed> {
    match outcome {
        Ok(()) => Ok(Completion::Completed),
        Err(skip) if ci => Err(Failed::from(format!(
            "{}; CI=true, where a test whose input is missing fails instead of skipping",
            skip.reason
        ))),
        Err(skip) => Ok(Completion::ignored_with(skip.reason)),
    }
}

/// One named test for [`run`]; [`harness!`] builds these from function names.
pub fn trial<T: IntoOutcome + 'static>(name: &str, test: fn() -> T) -> Trial {
    let ci = in_ci();
    Trial::ignorable_test(name, move || conclude(test().into_outcome(), ci))
}

/// Runs the tests with the command line `cargo test` passes, and exits with their status.
pub fn run(tests: Vec<Trial>) -> ! {
    libtest_mimic::run(&Arguments::from_args(), tests).exit()
}

/// The `main` of a `harness = false` test target: `test_support::harness!(test_a, test_b);`
/// runs the named functions (returning `()` or [`Outcome`]) as tests.
#[macro_export]
macro_rules! harness {
    ($($test:ident),+ $(,)?) => {
        fn main() {
            $crate::run(vec![$($crate::trial(stringify!($test), $test)),+])
        }
    };
}

/// Copies the folder `from` into `to` (created), files and sub-folders, following no links:
/// a dataset to edit in a test without touching the repository's copy.
pub fn copy_dir(from: &Path, to: &Path) -> std::io::Result<()> {
    std::fs::create_dir_all(to)?;
    for entry in std::fs::read_dir(from)? {
        let entry = entry?;
        let target = to.join(entry.file_name());
        if entry.file_type()?.is_dir() {
            copy_dir(&entry.path(), &target)?;
        } else {
            std::fs::copy(entry.path(), &target)?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_skip_is_ignored_with_its_reason_outside_ci_and_fails_in_ci() {
        let skipped = || Err(Skip::new("no sample"));
        assert!(matches!(
            conclude(skipped(), false),
            Ok(Completion::Ignored { reason: Some(r) }) if r == "no sample"
        ));
        let Err(failed) = conclude(skipped(), true) else {
            panic!("a skip under CI must fail")
        };
        let msg = failed.message().unwrap();
        assert!(msg.starts_with("no sample; CI=true"), "{msg}");
        assert!(matches!(conclude(Ok(()), true), Ok(Completion::Completed)));
    }

    #[test]
    fn an_unset_or_empty_sample_variable_skips_and_says_how_to_set_it() {
        for value in [None, Some("".into())] {
            let skip = cornell_sample_from(value).unwrap_err();
            assert!(
                skip.reason()
                    .contains("CORNELL_SAMPLE=../shared/cornell-sample")
            );
        }
        // A relative path is taken from the workspace root.
        let crates = cornell_sample_from(Some("crates".into())).unwrap();
        assert_eq!(crates, workspace_root().join("crates"));
    }

    #[test]
    #[should_panic(expected = "is not a directory")]
    fn a_sample_variable_naming_no_directory_panics() {
        let _ = cornell_sample_from(Some("no/such/dir".into()));
    }
}
