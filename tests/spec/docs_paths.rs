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

/// Absolute paths a file written on one machine would carry to another:
/// home, scratch and checkout folders, and this checkout's own folder.
fn machine_paths(bytes: &[u8], checkout: &str) -> Vec<String> {
    let text = String::from_utf8_lossy(bytes);
    ["/work/", "/home/", "/root/", "/Users/", "/tmp/", checkout]
        .iter()
        .filter(|p| text.contains(*p))
        .map(|p| p.to_string())
        .collect()
}

fn files_under(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.is_dir() {
            files_under(&path, out);
        } else {
            out.push(path);
        }
    }
}

#[test]
fn no_shipped_file_names_a_path_of_the_machine_that_wrote_it() {
    // What runs wrote and the repository ships (yardsticks, reports,
    // agents with their `config.toml` and checkpoint headers, pages):
    // a path of the machine they ran on would be read on another.
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let checkout = format!("{}/", root.display());
    let mut files = Vec::new();
    for dir in ["bench", "docs/results", "assets"] {
        files_under(&root.join(dir), &mut files);
    }
    assert!(files.len() > 50, "{} files", files.len());
    let found: Vec<String> = files
        .iter()
        .filter_map(|f| {
            let hits = machine_paths(&std::fs::read(f).unwrap(), &checkout);
            (!hits.is_empty())
                .then(|| format!("{}: {hits:?}", f.strip_prefix(root).unwrap().display()))
        })
        .collect();
    assert!(
        found.is_empty(),
        "machine paths in shipped files:\n{}",
        found.join("\n")
    );
    // The scanner sees a path inside a checkpoint's binary header.
    let header = b"\x10\x00{\"config\":\"table_csv = \\\"/work/x/assets/t.csv\\\"\"}";
    assert_eq!(machine_paths(header, &checkout), ["/work/"]);
}

/// Every number written in `text` (decimal or scientific): its value, half
/// a unit of its last printed digit, and the token.
fn numbers_in(text: &str) -> Vec<(f64, f64, String)> {
    let mut out = Vec::new();
    let b = text.as_bytes();
    let mut i = 0;
    while i < b.len() {
        let starts = b[i].is_ascii_digit() && (i == 0 || !(b[i - 1].is_ascii_alphanumeric()));
        if !starts {
            i += 1;
            continue;
        }
        let mut j = i;
        while j < b.len() && b[j].is_ascii_digit() {
            j += 1;
        }
        let mut decimals = 0i32;
        if j + 1 < b.len() && b[j] == b'.' && b[j + 1].is_ascii_digit() {
            let k = j + 1;
            j = k;
            while j < b.len() && b[j].is_ascii_digit() {
                j += 1;
            }
            decimals = (j - k) as i32;
        }
        let mut exponent = 0i32;
        if j + 1 < b.len() && b[j] == b'e' {
            let mut k = j + 1;
            if b[k] == b'-' {
                k += 1;
            }
            if k < b.len() && b[k].is_ascii_digit() {
                let e0 = j + 1;
                j = k;
                while j < b.len() && b[j].is_ascii_digit() {
                    j += 1;
                }
                exponent = text[e0..j].parse().unwrap_or(0);
            }
        }
        let token = &text[i..j];
        if let Ok(v) = token.parse::<f64>() {
            out.push((v, 0.5 * 10f64.powi(exponent - decimals), token.to_string()));
        }
        i = j.max(i + 1);
    }
    out
}

/// Whether `x`, printed to within `half_unit`, is some number of `page`
/// rounded as `x` was printed.
fn figure_on_page(x: f64, half_unit: f64, page: &[(f64, f64, String)]) -> bool {
    page.iter()
        .any(|(v, _, _)| (v - x).abs() <= half_unit * (1.0 + 1e-9))
}

#[test]
fn the_readmes_headline_figures_are_on_the_pages_it_cites() {
    // The README's headline table copies figures from generated results
    // pages; each figure must be a number of the page its row links to, as
    // that page prints it or rounded to the README's digits.
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let readme = std::fs::read_to_string(root.join("README.md")).unwrap();
    let start = readme
        .find("## Headline results")
        .expect("README: a headline results section");
    let section = &readme[start..];
    let section = &section[..section[3..].find("\n## ").map_or(section.len(), |i| i + 3)];
    let rows: Vec<&str> = section
        .lines()
        .filter(|l| l.starts_with('|') && !l.starts_with("|---"))
        .skip(1)
        .collect();
    assert!(rows.len() >= 4, "{} headline rows", rows.len());
    let mut wrong = Vec::new();
    for row in rows {
        let cells: Vec<&str> = row.trim_matches('|').split('|').map(str::trim).collect();
        let page = links(cells.last().unwrap());
        assert_eq!(page.len(), 1, "{row}: one page per row");
        let page_text = std::fs::read_to_string(root.join(&page[0]))
            .unwrap_or_else(|e| panic!("{row}: {}: {e}", page[0]));
        let on_page = numbers_in(&page_text);
        for (x, half_unit, token) in numbers_in(cells[1]) {
            if !figure_on_page(x, half_unit, &on_page) {
                wrong.push(format!("{token} ({}): not on {}", cells[0], page[0]));
            }
        }
    }
    assert!(
        wrong.is_empty(),
        "README headline figures off their pages:\n{}",
        wrong.join("\n")
    );
    // The check can fail: a figure off by one digit is found.
    let page = numbers_in("J p50 1.0000e1, mean 4.6624e2");
    assert!(figure_on_page(466.0, 0.5, &page));
    assert!(!figure_on_page(467.0, 0.5, &page));
    let (x, half, _) = numbers_in("9.5302e-7")[0].clone();
    assert!(!figure_on_page(x, half, &numbers_in("eq1 9.5301e-7")));
    assert!(figure_on_page(x, half, &numbers_in("eq1 9.53018e-7")));
}
