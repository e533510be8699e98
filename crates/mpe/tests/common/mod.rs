//! Helpers the golden-replay tests share.

use std::path::{Path, PathBuf};

use serde_json::Value;

/// `tests/golden/<sub>` of the workspace (found through the path the tests were built in).
pub fn golden_dir(sub: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/golden").join(sub)
}

/// The JSON files of `tests/golden/<sub>`, sorted.
pub fn golden_files(sub: &str) -> Vec<PathBuf> {
    let dir = golden_dir(sub);
    let mut v: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.expect("entry").path())
        .filter(|p| p.extension().is_some_and(|e| e == "json"))
        .collect();
    v.sort();
    v
}

/// A JSON number as f64.
pub fn f(v: &Value) -> f64 {
    v.as_f64().expect("number")
}
