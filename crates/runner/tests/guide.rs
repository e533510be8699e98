//! The user's guide (docs/guide/) cannot go stale: its key tables list exactly the keys the
//! typed config structs take (read from the parser's own "expected one of" messages, which serde
//! derives from the structs), every TOML block is a valid scenario file, and every `makrl` and
//! `cargo xtask` command line in it names a real subcommand and real flags.

mod common;
use common::{scratch, workspace};

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;
use std::process::Command;

use makrl_runner::Scenario;

/// Every guide page: (file name, text).
fn pages() -> Vec<(String, String)> {
    let mut out: Vec<(String, String)> = std::fs::read_dir(workspace().join("docs/guide"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "md"))
        .map(|p| (p.file_name().unwrap().to_string_lossy().into_owned(), std::fs::read_to_string(&p).unwrap()))
        .collect();
    out.sort();
    assert!(out.len() >= 6, "the guide's pages");
    out
}

/// The names in backticks of `cell`.
fn backticked(cell: &str) -> Vec<String> {
    cell.split('`').skip(1).step_by(2).map(str::to_string).collect()
}

/// Every table marked `<!-- keys: NAME -->` on a page: NAME → rows of cells.
fn key_tables(text: &str) -> BTreeMap<String, Vec<Vec<String>>> {
    let mut out = BTreeMap::new();
    let mut lines = text.lines();
    while let Some(line) = lines.next() {
        let Some(name) = line.trim().strip_prefix("<!-- keys: ").and_then(|s| s.strip_suffix(" -->")) else { continue };
        let rows: Vec<Vec<String>> = lines
            .by_ref()
            .take_while(|l| l.starts_with('|'))
            .skip(2) // header and rule
            .map(|l| l.trim_matches('|').split('|').map(|c| c.trim().to_string()).collect())
            .collect();
        assert!(!rows.is_empty(), "the key table {name} is empty");
        assert!(out.insert(name.to_string(), rows).is_none(), "two key tables {name}");
    }
    out
}

/// The first column's names of a key table.
fn first_column(rows: &[Vec<String>]) -> BTreeSet<String> {
    rows.iter().map(|r| backticked(&r[0]).first().cloned().unwrap_or_default()).collect()
}

const ENVIRONMENT: &str = "[environment]\nscenario = { name = \"simple\" }\ncore = \"modern\"\nmax_cycles = 25\n";
const PROTOCOL: &str = "[protocol]\ntrain_episodes = 1\ntest_episodes = 1\nrepeats = 1\n";

/// The keys the parser expects where `text` has the unknown key `zzz` (or variant `zzz`).
fn expected(text: &str) -> BTreeSet<String> {
    let err = Scenario::parse(Path::new("guide.toml"), text).expect_err("the parser refuses `zzz`").to_string();
    assert!(err.contains("`zzz`"), "{err}");
    if err.contains("there are no fields") {
        return BTreeSet::new();
    }
    let tail = &err[err.find("expected").unwrap_or_else(|| panic!("{err}"))..];
    backticked(tail).into_iter().collect()
}

/// The keys of an override table for `learner` / `preset`, with `body` inside `overrides = { }`.
fn override_keys(learner: &str, preset: &str, body: &str) -> BTreeSet<String> {
    expected(&format!(
        "{ENVIRONMENT}{PROTOCOL}[algorithms.a]\nlearner = \"{learner}\"\npreset = \"{preset}\"\noverrides = {{ {body} }}\n"
    ))
}

#[test]
fn the_guides_key_tables_list_exactly_the_config_structs_keys() {
    let text = std::fs::read_to_string(workspace().join("docs/guide/scenario-files.md")).unwrap();
    let tables = key_tables(&text);
    let table = |name: &str| first_column(tables.get(name).unwrap_or_else(|| panic!("no key table {name}")));
    let set = |xs: &[&str]| xs.iter().map(|s| s.to_string()).collect::<BTreeSet<String>>();

    let environment = expected(&format!("{}zzz = 2\n{PROTOCOL}", ENVIRONMENT));
    assert_eq!(table("environment"), environment, "[environment]");
    let protocol = expected(&format!("{ENVIRONMENT}{PROTOCOL}zzz = 3\n"));
    assert_eq!(table("protocol"), protocol, "[protocol]");
    // `learner` is the tag that picks the entry's type, so the message does not list it
    let mut algorithm = expected(&format!(
        "{ENVIRONMENT}{PROTOCOL}[algorithms.a]\nlearner = \"dqn\"\npreset = \"paper-lineage\"\nzzz = 1\n"
    ));
    algorithm.insert("learner".into());
    assert_eq!(table("algorithm"), algorithm, "[algorithms.<name>]");

    let td = override_keys("mak-td", "principled", "zzz = 1");
    assert_eq!(table("mak-td"), td, "MAK-TD overrides");
    let sr = override_keys("mak-sr", "principled", "zzz = 1");
    assert!(td.is_subset(&sr), "MAK-SR takes every MAK-TD key");
    assert_eq!(table("mak-sr"), sr.difference(&td).cloned().collect(), "MAK-SR's own overrides");
    for learner in ["dqn", "ddpg", "maddpg"] {
        assert_eq!(table("replay"), override_keys(learner, "paper-lineage", "zzz = 1"), "{learner} overrides");
    }
    assert_eq!(table("rbf_grid"), override_keys("mak-td", "principled", "rbf_grid = { zzz = 1 }"), "rbf_grid");

    // tagged enums: the variants, and each variant's own keys in the second column
    for (name, tag, field) in [("estimator-kinds", "kind", "estimator"), ("action-rules", "rule", "action_rule")] {
        let rows = &tables[name];
        let variants = override_keys("mak-td", "principled", &format!("{field} = {{ {tag} = \"zzz\" }}"));
        assert_eq!(first_column(rows), variants, "{field}'s {tag}s");
        for row in rows {
            let variant = &backticked(&row[0])[0];
            let keys =
                override_keys("mak-td", "principled", &format!("{field} = {{ {tag} = \"{variant}\", zzz = 1 }}"));
            assert_eq!(backticked(&row[1]).into_iter().collect::<BTreeSet<_>>(), keys, "{field} {tag} = {variant}");
        }
    }
    let posterior = override_keys("mak-td", "principled", "estimator = { kind = \"posterior\", zzz = 1 }");
    assert_eq!(table("posterior"), posterior, "the posterior estimator");
    assert_eq!(posterior, set(&["r", "forgetting", "noise"]), "the check reads the parser's message");
}

/// Every fenced TOML block of the guide is a scenario file that `makrl validate` accepts.
#[test]
fn every_toml_block_of_the_guide_is_a_valid_scenario_file() {
    let dir = scratch("guide-toml");
    std::fs::create_dir_all(&dir).unwrap();
    let mut checked = 0;
    for (page, text) in pages() {
        for (k, block) in text.split("```toml\n").skip(1).enumerate() {
            let block = &block[..block.find("```").unwrap()];
            let path = dir.join(format!("{}-{k}.toml", page.trim_end_matches(".md")));
            std::fs::write(&path, block).unwrap();
            let out = Command::new(env!("CARGO_BIN_EXE_makrl")).arg("validate").arg(&path).output().unwrap();
            assert!(out.status.success(), "{page} block {k}: {}", String::from_utf8_lossy(&out.stderr));
            checked += 1;
        }
    }
    assert!(checked >= 1);
    let _ = std::fs::remove_dir_all(dir);
}

/// The command lines of `text`: indented code lines and lines of ```sh / ```bash / ```console
/// blocks, without their comments.
fn command_lines(text: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut fenced: Option<bool> = None; // Some(shell?) inside a fence
    for line in text.lines() {
        if let Some(lang) = line.strip_prefix("```") {
            fenced = match fenced {
                Some(_) => None,
                None => Some(matches!(lang.trim(), "sh" | "bash" | "console" | "shell")),
            };
            continue;
        }
        let code = match fenced {
            Some(true) => Some(line.trim_start_matches("$ ")),
            Some(false) => None,
            None => line.strip_prefix("    "),
        };
        if let Some(code) = code {
            let code = code.split(" #").next().unwrap().trim();
            if !code.is_empty() {
                out.push(code.to_string());
            }
        }
    }
    out
}

/// `makrl <sub> --help` of the tests' binary.
fn makrl_help(sub: &str) -> String {
    let out = Command::new(env!("CARGO_BIN_EXE_makrl")).args([sub, "--help"]).output().unwrap();
    assert!(out.status.success(), "`makrl {sub}` is not a subcommand");
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// Every `makrl …` line of the guide (and README) names a subcommand of the CLI and only flags
/// its help lists; every `cargo xtask …` line names an xtask command and flags its usage lists.
#[test]
fn every_command_line_of_the_guide_names_real_subcommands_and_flags() {
    let xtask = std::fs::read_to_string(workspace().join("xtask/src/main.rs")).unwrap();
    let mut docs = pages();
    docs.push(("README.md".into(), std::fs::read_to_string(workspace().join("README.md")).unwrap()));
    let (mut makrl, mut xtasks) = (0, 0);
    for (page, text) in &docs {
        for line in command_lines(text) {
            let words: Vec<&str> = line.split_whitespace().collect();
            let flags = |rest: &[&str]| -> Vec<String> {
                rest.iter().filter(|w| w.starts_with("--")).map(|w| w.split('=').next().unwrap().to_string()).collect()
            };
            if let Some(i) = words.iter().position(|w| *w == "makrl" || w.ends_with("/makrl")) {
                // `makrl` as a program (not `pip install makrl`, not a path argument)
                if i > 0 && !matches!(words[i - 1], "--" | "&&") {
                    continue;
                }
                let Some(sub) = words.get(i + 1) else { continue };
                let help = makrl_help(sub);
                for f in flags(&words[i + 2..]) {
                    assert!(help.contains(&f), "{page}: `{line}`: `makrl {sub}` has no flag {f}");
                }
                makrl += 1;
            } else if let Some(i) = words.windows(2).position(|w| w == ["cargo", "xtask"]) {
                let Some(cmd) = words.get(i + 2) else { continue };
                assert!(xtask.contains(&format!("Some(\"{cmd}\")")), "{page}: `{line}`: no xtask command {cmd}");
                for f in flags(&words[i + 3..]) {
                    assert!(xtask.contains(&f), "{page}: `{line}`: xtask {cmd} has no flag {f}");
                }
                xtasks += 1;
            }
        }
    }
    assert!(makrl >= 5 && xtasks >= 4, "{makrl} makrl lines, {xtasks} xtask lines");
}
