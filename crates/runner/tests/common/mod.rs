//! Helpers shared by the runner's integration tests.

#![allow(dead_code)]

use std::ffi::OsStr;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::{Mutex, OnceLock};

/// The workspace root.
pub fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// An empty, not yet created scratch folder of this test process.
pub fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("makrl-runner-test-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// Every file under `dir` (none if it does not exist): its path relative to `dir` and its
/// bytes, sorted by path.
pub fn files(dir: &Path) -> Vec<(PathBuf, Vec<u8>)> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        let Ok(entries) = std::fs::read_dir(&d) else { continue };
        for e in entries {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                out.push((p.strip_prefix(dir).unwrap().to_path_buf(), std::fs::read(&p).unwrap()));
            }
        }
    }
    out.sort();
    out
}

/// Run the `makrl` binary with `args` and assert that it succeeds.
pub fn makrl_ok(args: &[&OsStr]) -> Output {
    let out = Command::new(env!("CARGO_BIN_EXE_makrl")).args(args).output().unwrap();
    assert!(
        out.status.success(),
        "makrl {args:?}: {}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// Run the `makrl` binary with `args`, assert that it refuses them with exit code 2 and no
/// panic, and return its stderr.
pub fn makrl_refuses(args: &[&OsStr]) -> String {
    let o = Command::new(env!("CARGO_BIN_EXE_makrl")).args(args).output().unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr).into_owned();
    assert_eq!(o.status.code(), Some(2), "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    stderr
}

/// The fuzz tests' panic messages, caught by a silent panic hook that the first call installs
/// (the trials catch the unwinding themselves and count these).
pub fn panics() -> &'static Mutex<Vec<String>> {
    static PANICS: OnceLock<Mutex<Vec<String>>> = OnceLock::new();
    PANICS.get_or_init(|| {
        std::panic::set_hook(Box::new(|info| {
            if let Ok(mut v) = panics().lock() {
                v.push(info.to_string());
            }
        }));
        Mutex::new(Vec::new())
    })
}

/// A fuzz test's number of trials: `MAKRL_FUZZ_TRIALS` if set, else `default`.
pub fn fuzz_trials(default: usize) -> usize {
    std::env::var("MAKRL_FUZZ_TRIALS").ok().and_then(|v| v.parse().ok()).unwrap_or(default)
}
