//! The README's figure table names one source for each figure, and that source exists: every
//! `<!-- figure: KEY -->` tag of README.md sits in a row of the table ("Figures and the test or
//! bench that prints each") whose last column names the test that checks it (the test's file
//! holds the key), and every command, test, bench and example the table names exists (an
//! `o3dsim` subcommand answers `--help`). Timing rows say "not asserted" and carry no tag. The
//! values themselves are checked by the tests that measure them (`tests/figures/mod.rs`).

mod figures;

use std::collections::BTreeSet;
use std::path::PathBuf;
use std::process::Command;

const HEADING: &str = "### Figures and the test or bench that prints each";

/// One row of the figure table.
struct Row {
    /// The "what" column.
    what: String,
    /// The "figure" column.
    figure: String,
    /// The "printed by" column.
    printed_by: String,
    /// The "checked by" column.
    checked_by: String,
}

/// The rows of the figure table (after its header and separator lines).
fn table(readme: &str) -> Vec<Row> {
    let start = readme.find(HEADING).unwrap_or_else(|| panic!("README: no '{HEADING}' section"));
    let lines: Vec<&str> =
        readme[start..].lines().skip_while(|l| !l.starts_with('|')).take_while(|l| l.starts_with('|')).collect();
    assert!(lines.len() > 2, "README: the figure table has no rows");
    assert_eq!(lines[0], "| what | figure | printed by | checked by |", "README: figure table header");
    lines[2..]
        .iter()
        .map(|l| {
            let cells: Vec<&str> = l.trim().trim_matches('|').split('|').map(str::trim).collect();
            assert_eq!(cells.len(), 4, "README figure row with {} cells (a `|` inside a cell?): {l}", cells.len());
            Row {
                what: cells[0].into(),
                figure: cells[1].into(),
                printed_by: cells[2].into(),
                checked_by: cells[3].into(),
            }
        })
        .collect()
}

/// The `code` spans of a cell.
fn code_spans(cell: &str) -> Vec<String> {
    cell.split('`').skip(1).step_by(2).map(str::to_string).collect()
}

/// The folder of workspace crate `name` (nodes/* and msgs).
fn crate_dir(name: &str) -> Option<PathBuf> {
    let root = figures::repo_root();
    let mut dirs: Vec<PathBuf> =
        std::fs::read_dir(root.join("nodes")).ok()?.filter_map(|e| e.ok().map(|e| e.path())).collect();
    dirs.push(root.join("msgs"));
    dirs.into_iter().find(|d| {
        std::fs::read_to_string(d.join("Cargo.toml"))
            .ok()
            .and_then(|t| {
                t.lines().find(|l| l.trim_start().starts_with("name")).map(|l| l.contains(&format!("\"{name}\"")))
            })
            .unwrap_or(false)
    })
}

/// Whether some workspace crate has `sub/file`.
fn any_crate_has(sub: &str, file: &str) -> bool {
    let root = figures::repo_root();
    let mut dirs: Vec<PathBuf> = std::fs::read_dir(root.join("nodes"))
        .map(|rd| rd.filter_map(|e| e.ok().map(|e| e.path())).collect())
        .unwrap_or_default();
    dirs.push(root.join("msgs"));
    dirs.iter().any(|d| d.join(sub).join(file).is_file())
}

/// The word after `flag` in `words`.
fn after<'a>(words: &[&'a str], flag: &str) -> Option<&'a str> {
    words.iter().position(|w| *w == flag).and_then(|i| words.get(i + 1).copied())
}

/// Checks that a command of the "printed by" column names something that exists.
fn source_exists(cmd: &str) -> Result<(), String> {
    let cmd = cmd.strip_prefix("../shared/tools/netns-lo ").unwrap_or(cmd);
    let words: Vec<&str> = cmd.split_whitespace().collect();
    match words.first().copied() {
        Some("cargo") => {
            let sub = words.get(1).copied().unwrap_or("");
            if !["bench", "test", "run", "build"].contains(&sub) {
                return Err(format!("cargo {sub}: not a bench, test, run or build"));
            }
            let dir = match after(&words, "-p") {
                Some(p) => Some(crate_dir(p).ok_or(format!("no workspace crate '{p}'"))?),
                None if words.contains(&"--workspace") => None,
                None => return Err("names neither -p CRATE nor --workspace".into()),
            };
            let has = |sub: &str, file: &str| match &dir {
                Some(d) => d.join(sub).join(file).is_file(),
                None => any_crate_has(sub, file),
            };
            if let Some(b) = after(&words, "--bench") {
                has("benches", &format!("{b}.rs")).then_some(()).ok_or(format!("no bench '{b}'"))?;
            }
            if let Some(t) = after(&words, "--test") {
                has("tests", &format!("{t}.rs")).then_some(()).ok_or(format!("no test '{t}'"))?;
            }
            if let Some(e) = after(&words, "--example") {
                has("examples", &format!("{e}.rs")).then_some(()).ok_or(format!("no example '{e}'"))?;
            }
            if words.contains(&"--benches") {
                let ok = dir.as_ref().is_some_and(|d| d.join("benches").is_dir());
                ok.then_some(()).ok_or("--benches of a crate without benches/".to_string())?;
            }
            Ok(())
        }
        Some(w) if w.starts_with("target/debug/deps/") => {
            let name = w.trim_start_matches("target/debug/deps/").split('-').next().unwrap_or("");
            let file = format!("{name}.rs");
            (any_crate_has("benches", &file) || any_crate_has("tests", &file))
                .then_some(())
                .ok_or(format!("no bench or test '{name}' in the workspace"))
        }
        Some("o3dsim") => {
            let sub: Vec<&str> =
                words[1..].iter().copied().take_while(|w| w.chars().all(|c| c.is_ascii_lowercase())).collect();
            if sub.is_empty() {
                return Err("no o3dsim subcommand".into());
            }
            let out = Command::new(env!("CARGO_BIN_EXE_o3dsim")).args(&sub).arg("--help").output();
            match out {
                Ok(o) if o.status.success() => Ok(()),
                Ok(o) => Err(format!("o3dsim {} --help: {}", sub.join(" "), String::from_utf8_lossy(&o.stderr))),
                Err(e) => Err(format!("running o3dsim: {e}")),
            }
        }
        Some(w) if w.ends_with(".sh") => figures::repo_root()
            .join(w.trim_start_matches("./"))
            .is_file()
            .then_some(())
            .ok_or(format!("no script {w}")),
        _ => {
            Err("not a cargo test/bench/example/build, a target/debug/deps binary, an o3dsim subcommand or a script"
                .into())
        }
    }
}

/// The file and function of a "checked by" entry `crate/tests/file.rs::function`.
fn test_source(entry: &str) -> Result<(PathBuf, String), String> {
    let (file, func) = entry.split_once("::").ok_or(format!("{entry}: want crate/tests/file.rs::function"))?;
    let root = figures::repo_root();
    let path = [root.join("nodes").join(file), root.join(file)]
        .into_iter()
        .find(|p| p.is_file())
        .ok_or(format!("{entry}: no file {file}"))?;
    let text = std::fs::read_to_string(&path).map_err(|e| format!("{}: {e}", path.display()))?;
    if !text.contains(&format!("fn {func}(")) {
        return Err(format!("{entry}: no fn {func} in {file}"));
    }
    Ok((path, text))
}

#[test]
fn every_readme_figure_names_a_source_that_exists() {
    let readme = figures::readme();
    let rows = table(&readme);
    let mut problems = Vec::new();
    let mut tagged_in_table = BTreeSet::new();
    for row in &rows {
        let what = &row.what;
        let sources = code_spans(&row.printed_by);
        if sources.is_empty() {
            problems.push(format!("'{what}': names no command, test or bench that prints it"));
        }
        for s in &sources {
            if let Err(e) = source_exists(s) {
                problems.push(format!("'{what}': `{s}`: {e}"));
            }
        }
        let keys: Vec<String> = figures::tags(&row.figure).into_iter().map(|(k, _)| k).collect();
        if figures::tags(&row.what).len() + figures::tags(&row.printed_by).len() + figures::tags(&row.checked_by).len()
            > 0
        {
            problems.push(format!("'{what}': figure tags belong in the figure column"));
        }
        let tests: Vec<(PathBuf, String)> = code_spans(&row.checked_by)
            .iter()
            .filter_map(|e| test_source(e).map_err(|e| problems.push(format!("'{what}': {e}"))).ok())
            .collect();
        if keys.is_empty() && !row.checked_by.contains("not asserted") {
            problems.push(format!("'{what}': no tagged figure, so its last column should say \"not asserted\""));
        }
        if !keys.is_empty() && tests.is_empty() {
            problems.push(format!("'{what}': tagged figures {keys:?} but no test named that checks them"));
        }
        for k in keys {
            if !tests.iter().any(|(_, text)| text.contains(&format!("\"{k}\""))) {
                problems.push(format!("'{what}': no test named in the row reads figure '{k}'"));
            }
            tagged_in_table.insert(k);
        }
    }
    for (k, v) in figures::tags(&readme) {
        if !tagged_in_table.contains(&k) {
            problems.push(format!("figure '{k}' ({v}) is tagged outside the figure table only"));
        }
        if v.is_empty() || !v.chars().any(|c| c.is_ascii_digit()) {
            problems.push(format!("figure '{k}': tag followed by {v:?}, not a number"));
        }
    }
    println!("{} figure rows, {} tagged figures", rows.len(), tagged_in_table.len());
    assert!(problems.is_empty(), "README figure table:\n{}", problems.join("\n"));
}

#[test]
fn figure_tags_parse() {
    let t = figures::tags("a <!-- figure: x.y -->0.847, b (<!-- figure: z -->490 utterances) <!-- figure: w -->44/44.");
    let want: Vec<(String, String)> =
        [("x.y", "0.847"), ("z", "490"), ("w", "44/44")].iter().map(|(k, v)| (k.to_string(), v.to_string())).collect();
    assert_eq!(t, want);
    assert!(source_exists("cargo test -p o3dsim --test no_such_test").is_err());
    assert!(source_exists("cargo bench -p goal_planner --bench plan").is_ok());
    assert!(source_exists("target/debug/deps/fusion-* 211 10").is_ok());
    assert!(source_exists("rm -rf /").is_err());
}
