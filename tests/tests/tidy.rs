//! Repository hygiene and the architecture invariants of `ARCHITECTURE.md`, checked by walking
//! the tree: module headers, no committed split lists, who may do file IO and who may print, no
//! absolute machine paths, no dates, UTC times or process words in Markdown, every recipe
//! embedded, the README's xtask commands. Each failure names `file:line`.

use std::path::{Path, PathBuf};

fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("tests/ sits in the repo root")
        .to_path_buf()
}

/// Every file under `dir`, skipping `.git`, build and run outputs and virtual environments (the
/// top-level entries `.gitignore` names as `/NAME`) and `__pycache__`.
fn files_under(dir: &Path) -> Vec<PathBuf> {
    let root = repo_root();
    let ignored: Vec<PathBuf> = std::fs::read_to_string(root.join(".gitignore"))
        .expect("the repository has a .gitignore")
        .lines()
        .filter_map(|l| l.strip_prefix('/'))
        .map(|name| root.join(name.trim_end_matches('/')))
        .collect();
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(dir) = stack.pop() {
        for entry in std::fs::read_dir(&dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display())) {
            let path = entry.expect("readable directory entry").path();
            let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("");
            if name == ".git" || name == "__pycache__" || ignored.contains(&path) {
                continue;
            }
            if path.is_dir() {
                stack.push(path);
            } else {
                out.push(path);
            }
        }
    }
    out.sort();
    out
}

fn rust_files(dir: &Path) -> Vec<PathBuf> {
    files_under(dir)
        .into_iter()
        .filter(|p| p.extension().is_some_and(|e| e == "rs"))
        .collect()
}

fn relative(path: &Path) -> String {
    path.strip_prefix(repo_root())
        .unwrap_or(path)
        .display()
        .to_string()
}

/// The lines of a text file, numbered from 1; nothing for a file that is not UTF-8.
fn numbered_lines(path: &Path) -> Vec<(usize, String)> {
    std::fs::read_to_string(path)
        .map(|t| {
            t.lines()
                .map(str::to_string)
                .enumerate()
                .map(|(i, l)| (i + 1, l))
                .collect()
        })
        .unwrap_or_default()
}

/// The library code of a Rust file: its numbered lines before its first `#[cfg(test)]`, not
/// comments; nothing for a test file (`tests.rs`, `tests/…`).
fn library_lines(path: &Path) -> Vec<(usize, String)> {
    let rel = path.strip_prefix(repo_root()).unwrap_or(path);
    let in_tests = rel.components().any(|c| c.as_os_str() == "tests")
        || path.file_name().is_some_and(|n| n == "tests.rs");
    if in_tests {
        return Vec::new();
    }
    numbered_lines(path)
        .into_iter()
        .take_while(|(_, l)| l.trim() != "#[cfg(test)]")
        .filter(|(_, l)| !l.trim_start().starts_with("//"))
        .collect()
}

/// `file:line: text` for each line of `files` that `bad` finds fault with.
fn violations(
    files: &[PathBuf],
    lines: fn(&Path) -> Vec<(usize, String)>,
    bad: impl Fn(&str) -> bool,
) -> Vec<String> {
    let mut found = Vec::new();
    for f in files {
        for (n, line) in lines(f) {
            if bad(&line) {
                found.push(format!("{}:{n}: {}", relative(f), line.trim()));
            }
        }
    }
    found
}

fn assert_none(found: &[String], what: &str) {
    assert!(found.is_empty(), "{what}:\n{}", found.join("\n"));
}

/// The library crates' source folders (`crates/*/src`), found by walking `crates/`.
fn library_sources() -> Vec<(String, PathBuf)> {
    let mut crates: Vec<(String, PathBuf)> = std::fs::read_dir(repo_root().join("crates"))
        .expect("crates/ exists")
        .map(|e| e.expect("readable entry").path())
        .filter(|p| p.join("src").is_dir())
        .map(|p| {
            (
                p.file_name().unwrap().to_string_lossy().into_owned(),
                p.join("src"),
            )
        })
        .collect();
    crates.sort();
    assert!(crates.len() >= 6, "found only {crates:?} under crates/");
    crates
}

#[test]
fn every_rust_file_starts_with_a_module_doc() {
    let root = repo_root();
    let files: Vec<PathBuf> = ["crates", "xtask", "tests"]
        .iter()
        .flat_map(|d| rust_files(&root.join(d)))
        .collect();
    assert!(
        files.len() > 10,
        "found only {} Rust files under {}",
        files.len(),
        root.display()
    );
    let missing: Vec<String> = files
        .iter()
        .filter(|f| {
            !std::fs::read_to_string(f)
                .unwrap_or_default()
                .starts_with("//!")
        })
        .map(|f| format!("{}:1", relative(f)))
        .collect();
    assert_none(&missing, "files without a leading `//!` doc line");
}

#[test]
fn no_split_list_is_committed() {
    let copies: Vec<String> = files_under(&repo_root())
        .iter()
        .filter(|p| {
            let name = p.file_name().and_then(|n| n.to_str()).unwrap_or("");
            ["_train.txt", "_val.txt", "_test.txt"]
                .iter()
                .any(|s| name.ends_with(s))
        })
        .map(|p| relative(p))
        .collect();
    assert_none(&copies, "files that look like copied split lists");
}

/// Architecture invariant: geometry, kernels and model do no file IO, except the model's
/// weights and checkpoints in `weights.rs` and `checkpoint.rs`.
#[test]
fn only_the_model_weights_do_file_io_in_the_pure_crates() {
    let mut files = Vec::new();
    for (name, src) in library_sources() {
        if ["geometry", "kernels", "model"].contains(&name.as_str()) {
            files.extend(rust_files(&src).into_iter().filter(|f| {
                !f.ends_with("model/src/weights.rs") && !f.ends_with("model/src/checkpoint.rs")
            }));
        }
    }
    assert!(files.len() > 10, "found only {} files", files.len());
    let io = [
        "std::fs",
        "fs::",
        "File::",
        "OpenOptions",
        "std::io::Write",
        "BufReader",
    ];
    let found = violations(&files, library_lines, |l| io.iter().any(|p| l.contains(p)));
    assert_none(
        &found,
        "file IO outside pano-model's weights.rs and checkpoint.rs in geometry, kernels or model",
    );
}

/// Architecture invariant: libraries do not print. Allowed: the binaries (`crates/cli`,
/// `xtask`), test code, examples and benches.
#[test]
fn libraries_do_not_print() {
    let mut files = Vec::new();
    for (name, src) in library_sources() {
        if name != "cli" {
            files.extend(rust_files(&src));
        }
    }
    let printing = ["print!(", "println!(", "dbg!("];
    let found = violations(&files, library_lines, |l| {
        printing.iter().any(|p| l.contains(p))
    });
    assert_none(
        &found,
        "printing in library code (return the text, let the binary print it)",
    );
}

/// Architecture invariant: no tracked file names a folder of a particular machine.
#[test]
fn no_absolute_machine_paths() {
    let prefixes: Vec<String> = ["root", "work", "home"]
        .iter()
        .map(|d| format!("/{d}/"))
        .collect();
    let files = files_under(&repo_root());
    assert!(files.len() > 50, "found only {} files", files.len());
    let found = violations(&files, numbered_lines, |l| {
        prefixes.iter().any(|p| l.contains(p.as_str()))
    });
    assert_none(
        &found,
        "absolute paths of a machine (use a relative path, `~` or an environment variable)",
    );
}

/// A date `YYYY-MM-DD` in `line`.
fn has_date(line: &str) -> bool {
    let b = line.as_bytes();
    let digits = |s: &[u8]| s.iter().all(u8::is_ascii_digit);
    b.windows(10).any(|w| {
        digits(&w[..4]) && w[4] == b'-' && digits(&w[5..7]) && w[7] == b'-' && digits(&w[8..])
    })
}

/// A time of day `H:MM` or `HH:MM` before `UTC` in `line`.
fn has_utc_time(line: &str) -> bool {
    line.match_indices("UTC").any(|(i, _)| {
        let before = line[..i].trim_end().as_bytes();
        let n = before.len();
        n >= 4 && before[n - 3] == b':' && [1, 2, 4].iter().all(|&k| before[n - k].is_ascii_digit())
    })
}

/// Words about how the work was organised rather than about the software.
fn has_process_word(line: &str) -> bool {
    let l = line.to_lowercase();
    let words = [
        "session",
        "the brief",
        "user asked",
        "asked for",
        "acceptance test",
    ];
    let issue = l
        .match_indices("issue")
        .any(|(i, _)| !l[i..].starts_with("issue #") && !l[i..].starts_with("issues #"));
    issue || words.iter().any(|w| l.contains(w))
}

#[test]
fn markdown_has_no_dates_utc_times_or_process_words() {
    let root = repo_root();
    let files: Vec<PathBuf> = files_under(&root)
        .into_iter()
        .filter(|p| p.extension().is_some_and(|e| e == "md"))
        .collect();
    assert!(files.len() > 8, "found only {} Markdown files", files.len());
    let mut found = violations(&files, numbered_lines, |l| {
        has_utc_time(l) || has_process_word(l)
    });
    let dated = |f: &Path| f.starts_with(root.join("doc"));
    let undated: Vec<PathBuf> = files.iter().filter(|f| !dated(f)).cloned().collect();
    found.extend(violations(&undated, readme_outside_benchmarks, has_date));
    found.sort();
    found.dedup();
    assert_none(
        &found,
        "dates (allowed in doc/ and the README's Benchmarks), UTC times or process words in Markdown",
    );
}

/// The numbered lines of a Markdown file, without the README's `## Benchmarks` section.
fn readme_outside_benchmarks(path: &Path) -> Vec<(usize, String)> {
    let lines = numbered_lines(path);
    if path != repo_root().join("README.md") {
        return lines;
    }
    let mut in_benchmarks = false;
    lines
        .into_iter()
        .filter(|(_, l)| {
            if l.starts_with("## ") {
                in_benchmarks = l.trim() == "## Benchmarks";
            }
            !in_benchmarks
        })
        .collect()
}

/// Architecture invariant: every recipe in `configs/` is embedded in the binary (an
/// `include_str!` of it in some crate's library code), so `pano train` runs with no file.
#[test]
fn every_config_is_embedded_in_the_recipes() {
    let root = repo_root();
    let sources: Vec<PathBuf> = library_sources()
        .into_iter()
        .flat_map(|(_, src)| rust_files(&src))
        .collect();
    let includes: Vec<String> = sources
        .iter()
        .flat_map(|f| library_lines(f))
        .filter(|(_, l)| l.contains("include_str!("))
        .map(|(_, l)| l)
        .collect();
    let configs: Vec<PathBuf> = files_under(&root.join("configs"))
        .into_iter()
        .filter(|p| p.extension().is_some_and(|e| e == "json"))
        .collect();
    assert!(configs.len() >= 9, "found only {configs:?}");
    let missing: Vec<String> = configs
        .iter()
        .filter(|c| {
            let name = format!("configs/{}\")", c.file_name().unwrap().to_string_lossy());
            !includes.iter().any(|l| l.contains(&name))
        })
        .map(|c| format!("{}:1", relative(c)))
        .collect();
    assert_none(
        &missing,
        "recipes not embedded with include_str! in any crate",
    );
}

/// The README's command table (its rows that start with `cargo xtask`) lists every command
/// that xtask's module header lists, and no other. (The `pano` commands are checked against `pano --help` by
/// `crates/cli/tests/cli.rs`, `the_readme_command_table_matches_the_cli`.)
#[test]
fn the_readme_lists_every_xtask_command() {
    let root = repo_root();
    let names = |path: &Path, row_start: &str, prefix: &str| -> Vec<String> {
        let mut out: Vec<String> = Vec::new();
        for (_, line) in numbered_lines(path) {
            if !line.starts_with(row_start) {
                continue;
            }
            for (i, _) in line.match_indices(prefix) {
                let name = line[i + prefix.len()..]
                    .split([' ', '`', '|', '\\'])
                    .next()
                    .unwrap_or("");
                if !name.is_empty() && !out.iter().any(|n| n == name) {
                    out.push(name.to_string());
                }
            }
        }
        out.sort();
        out
    };
    let readme = names(&root.join("README.md"), "| `cargo xtask ", "`cargo xtask ");
    let xtask = names(
        &root.join("xtask/src/main.rs"),
        "//! cargo xtask ",
        "//! cargo xtask ",
    );
    assert!(xtask.len() >= 8, "xtask/src/main.rs lists only {xtask:?}");
    assert_eq!(
        readme, xtask,
        "README.md's `cargo xtask` commands vs xtask/src/main.rs's header"
    );
}

/// Architecture invariant: `unsafe` lives in `crates/kernels/src/raw/` only; the workspace lints
/// forbid it, and no other file may allow it.
#[test]
fn unsafe_is_allowed_only_in_the_kernels_raw_module() {
    let root = repo_root();
    let raw = root.join("crates/kernels/src/raw");
    let files: Vec<PathBuf> = ["crates", "xtask", "tests"]
        .iter()
        .flat_map(|d| rust_files(&root.join(d)))
        .filter(|f| !f.starts_with(&raw))
        .collect();
    let found = violations(&files, numbered_lines, |l| {
        !l.trim_start().starts_with("//") && l.contains(concat!("allow(", "unsafe_code)"))
    });
    assert_none(
        &found,
        "`unsafe_code` allowed outside crates/kernels/src/raw/",
    );
}
