//! The documentation names only files that exist: every Markdown link to a
//! relative path, and every path of the repository written in backticks
//! (`src/...`, `docs/...`, `bench/...`, ...), resolves.

use std::path::{Path, PathBuf};

/// The folders a path written in backticks must start with to count as one
/// of the repository's.
const ROOTS: [&str; 11] = [
    "src/",
    "docs/",
    "tests/",
    "assets/",
    "python/",
    "bench/",
    "examples/",
    "experiments/",
    "urdf/",
    ".ci/",
    "benches/",
];

fn markdown_files(root: &Path) -> Vec<PathBuf> {
    let mut out = vec![
        root.join("README.md"),
        root.join("CHANGELOG.md"),
        root.join("python/README.md"),
    ];
    let mut stack = vec![root.join("docs")];
    while let Some(dir) = stack.pop() {
        for e in std::fs::read_dir(&dir).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else if p.extension().is_some_and(|x| x == "md") {
                out.push(p);
            }
        }
    }
    out.sort();
    out
}

/// The relative link targets of `text` (`[..](target)`, without anchors).
fn links(text: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut rest = text;
    while let Some(i) = rest.find("](") {
        rest = &rest[i + 2..];
        let end = rest.find(')').unwrap_or(rest.len());
        let target = rest[..end].split('#').next().unwrap_or("").trim();
        if !(target.is_empty() || target.contains("://") || target.starts_with("mailto:")) {
            out.push(target.to_string());
        }
    }
    out
}

/// The repository paths written in backticks in `text`: a token that starts
/// with one of [`ROOTS`] and has no wildcard or placeholder.
fn backticked_paths(text: &str) -> Vec<String> {
    text.split('`')
        .skip(1)
        .step_by(2)
        .filter(|t| ROOTS.iter().any(|r| t.starts_with(r)))
        .filter(|t| !t.contains(|c: char| c.is_whitespace() || "*<>{}[]|$".contains(c)))
        .filter(|t| !t.contains("SUITE") && !t.contains("NAME") && !t.contains("..."))
        .map(|t| t.trim_end_matches([':', ',', '.']).to_string())
        .collect()
}

#[test]
fn every_file_the_documentation_names_exists() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut missing = Vec::new();
    for file in markdown_files(root) {
        let text = std::fs::read_to_string(&file).unwrap();
        let rel = file.strip_prefix(root).unwrap().display().to_string();
        for target in links(&text) {
            if !file.parent().unwrap().join(&target).exists() {
                missing.push(format!("{rel}: link ({target})"));
            }
        }
        for path in backticked_paths(&text) {
            // `src/agent::Policy` style: the file part.
            // A page may name paths from its own folder (python/README.md
            // names `tests/...` of python/).
            let file_part = path.split("::").next().unwrap();
            if !(root.join(file_part).exists() || file.parent().unwrap().join(file_part).exists()) {
                missing.push(format!("{rel}: `{path}`"));
            }
        }
    }
    assert!(
        missing.is_empty(),
        "{} names that resolve to no file:\n{}",
        missing.len(),
        missing.join("\n")
    );
}

#[test]
fn the_path_scanner_finds_what_it_should() {
    let text = "see [the page](docs/x.md#top) and `src/lib.rs`, not `src/*.rs` or \
                [web](https://a.b) or `cargo test` or `bench/SUITE.json`";
    assert_eq!(links(text), ["docs/x.md"]);
    assert_eq!(backticked_paths(text), ["src/lib.rs"]);
}
