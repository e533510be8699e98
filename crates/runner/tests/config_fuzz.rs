//! Property test of the scenario-file parser: mutations of every shipped config (lines
//! deleted, duplicated or swapped, values replaced by hostile ones, the text truncated) never
//! panic, and every rejection names the file and a line or a key.

use std::path::{Path, PathBuf};

use makrl_runner::Scenario;
use proptest::prelude::*;

fn shipped() -> Vec<(PathBuf, String)> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs");
    let mut files = Vec::new();
    for dir in [root.clone(), root.join("suite"), root.join("paper_variants")] {
        for e in std::fs::read_dir(&dir).unwrap() {
            let p = e.unwrap().path();
            let stem = p.file_stem().unwrap().to_string_lossy().into_owned();
            if p.extension().is_some_and(|x| x == "toml") && stem != "paper_values" {
                files.push((PathBuf::from(format!("{stem}.toml")), std::fs::read_to_string(&p).unwrap()));
            }
        }
    }
    files.sort();
    files
}

/// Values a hostile or careless user might write.
const HOSTILE: [&str; 16] = [
    "0",
    "-1",
    "1e300",
    "-1e300",
    "nan",
    "inf",
    "18446744073709551615",
    "99999999999999999999",
    "\"\"",
    "\"../../x\"",
    "[]",
    "[0, 0]",
    "{}",
    "{ bogus = 1 }",
    "true",
    "0.5",
];

#[derive(Clone, Debug)]
enum Mutation {
    DeleteLine(usize),
    DuplicateLine(usize),
    SwapLines(usize, usize),
    ReplaceValue(usize, usize),
    Truncate(usize),
}

fn mutation() -> impl Strategy<Value = Mutation> {
    prop_oneof![
        any::<usize>().prop_map(Mutation::DeleteLine),
        any::<usize>().prop_map(Mutation::DuplicateLine),
        (any::<usize>(), any::<usize>()).prop_map(|(a, b)| Mutation::SwapLines(a, b)),
        (any::<usize>(), 0..HOSTILE.len()).prop_map(|(a, v)| Mutation::ReplaceValue(a, v)),
        any::<usize>().prop_map(Mutation::Truncate),
    ]
}

fn apply(text: &str, m: &Mutation) -> String {
    let mut lines: Vec<String> = text.lines().map(str::to_owned).collect();
    let n = lines.len();
    if n == 0 {
        return text.to_owned();
    }
    match *m {
        Mutation::DeleteLine(i) => {
            lines.remove(i % n);
        }
        Mutation::DuplicateLine(i) => {
            let l = lines[i % n].clone();
            lines.insert(i % n, l);
        }
        Mutation::SwapLines(a, b) => lines.swap(a % n, b % n),
        Mutation::ReplaceValue(i, v) => {
            // the assignments only: `key = value` becomes `key = <hostile>`
            let assignments: Vec<usize> = (0..lines.len()).filter(|k| lines[*k].contains(" = ")).collect();
            if !assignments.is_empty() {
                let k = assignments[i % assignments.len()];
                let key = lines[k].split(" = ").next().unwrap_or("").to_owned();
                lines[k] = format!("{key} = {}", HOSTILE[v]);
            }
        }
        Mutation::Truncate(at) => {
            let mut t = text.to_owned();
            let mut cut = at % (t.len() + 1);
            while !t.is_char_boundary(cut) {
                cut -= 1;
            }
            t.truncate(cut);
            return t;
        }
    }
    lines.join("\n")
}

proptest! {
    // a fixed seed: the same 768 cases on every run and machine
    #![proptest_config(ProptestConfig {
        cases: 768,
        rng_seed: proptest::test_runner::RngSeed::Fixed(20261216),
        failure_persistence: None,
        ..ProptestConfig::default()
    })]

    #[test]
    fn mutated_configs_never_panic_and_errors_point_at_the_input(
        file in 0usize..64,
        mutations in proptest::collection::vec(mutation(), 1..4),
    ) {
        let files = shipped();
        let (path, text) = &files[file % files.len()];
        let mut t = text.clone();
        for m in &mutations {
            t = apply(&t, m);
        }
        let outcome = std::panic::catch_unwind(|| Scenario::parse(path, &t));
        prop_assert!(outcome.is_ok(), "panic on\n{t}");
        if let Err(e) = outcome.unwrap() {
            let msg = e.to_string();
            let p = path.display().to_string();
            prop_assert!(msg.starts_with(&p), "{msg}");
            let rest = &msg[p.len()..];
            let has_line = rest.starts_with(':') && rest[1..].starts_with(|c: char| c.is_ascii_digit());
            prop_assert!(has_line || rest.contains('`'), "names neither a line nor a key: {msg}\n---\n{t}");
        }
    }
}
