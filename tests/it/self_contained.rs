//! The repository stands on its own: `--help` says what a flag is instead of
//! pointing at a document an installed binary lacks, nothing points at
//! design notes outside the repository, and every cited document, section
//! and link target exists.

use std::path::{Path, PathBuf};
use std::process::Command;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn help(args: &[&str]) -> String {
    let out = Command::new(env!("CARGO_BIN_EXE_platoon"))
        .args(args)
        .arg("--help")
        .output()
        .expect("platoon runs");
    assert!(out.status.success(), "{args:?} --help: {:?}", out.status);
    String::from_utf8(out.stdout).expect("UTF-8 help")
}

/// The subcommands a help text lists under `Commands:` (without `help`).
fn subcommands(text: &str) -> Vec<String> {
    text.lines()
        .skip_while(|l| l.trim() != "Commands:")
        .skip(1)
        .take_while(|l| !l.trim().is_empty())
        .filter_map(|l| l.split_whitespace().next())
        .filter(|c| *c != "help")
        .map(str::to_string)
        .collect()
}

/// Every command's help, found by walking the command tree from the top.
fn every_help() -> Vec<(Vec<String>, String)> {
    let mut out = Vec::new();
    let mut todo = vec![Vec::<String>::new()];
    while let Some(path) = todo.pop() {
        let args: Vec<&str> = path.iter().map(String::as_str).collect();
        let text = help(&args);
        for sub in subcommands(&text) {
            let mut p = path.clone();
            p.push(sub);
            todo.push(p);
        }
        out.push((path, text));
    }
    out
}

#[test]
fn help_never_points_at_a_document_the_binary_lacks() {
    let helps = every_help();
    // the walk found the whole tree (and so cannot pass by finding nothing)
    let names: Vec<String> = helps.iter().map(|(p, _)| p.join(" ")).collect();
    for expected in [
        "",
        "scenario",
        "campaign",
        "campaign run",
        "campaign merge",
        "fsm",
        "bench",
        "devices",
    ] {
        assert!(
            names.iter().any(|n| n == expected),
            "no help found for `{expected}` in {names:?}"
        );
    }
    for (path, text) in &helps {
        // a document may be named only as a secondary pointer, "in the source repository"
        let mut rest = text.as_str();
        while let Some(k) = rest.find(".md") {
            let after = &rest[k + 3..];
            assert!(
                after.starts_with(" in the source repository"),
                "`platoon {} --help` cites a document without saying what it says: ...{}",
                path.join(" "),
                &rest[k.saturating_sub(40)..(k + 40).min(rest.len())]
            );
            rest = after;
        }
        for word in ["BENCHMARKS", "README", "ARCHITECTURE"] {
            assert!(
                !text.contains(word),
                "`platoon {} --help` points at {word}",
                path.join(" ")
            );
        }
    }
}

/// Text files under the repository's own folders and top-level documents.
fn repository_texts() -> Vec<(PathBuf, String)> {
    let r = root();
    let mut files = Vec::new();
    let mut todo: Vec<PathBuf> = [
        "src",
        "tests",
        "shaders",
        "docs",
        "deploy",
        "benches",
        "campaigns",
        "models",
        "examples",
    ]
    .iter()
    .map(|d| r.join(d))
    .filter(|p| p.exists())
    .collect();
    for f in [
        "README.md",
        "ARCHITECTURE.md",
        "BENCHMARKS.md",
        "Cargo.toml",
    ] {
        files.push(r.join(f));
    }
    while let Some(dir) = todo.pop() {
        for e in std::fs::read_dir(&dir).expect("readable folder") {
            let p = e.expect("entry").path();
            if p.is_dir() {
                todo.push(p);
            } else {
                files.push(p);
            }
        }
    }
    files
        .into_iter()
        .filter_map(|p| std::fs::read_to_string(&p).ok().map(|t| (p, t)))
        .collect()
}

fn rel(p: &Path) -> String {
    p.strip_prefix(root()).unwrap_or(p).display().to_string()
}

#[test]
fn nothing_points_at_design_notes_outside_the_repository() {
    let texts = repository_texts();
    assert!(texts.len() > 50, "only {} files found", texts.len());
    // built at run time, so that this file does not name them itself
    let notes: Vec<String> = ["MODEL", "INTERFACE", "STYLE"]
        .iter()
        .map(|n| format!("{n}.md"))
        .chain([format!("SLURM-{}", "LOCAL"), format!("shared/{}", "design")])
        .collect();
    for (path, text) in &texts {
        for (n, line) in text.lines().enumerate() {
            for note in &notes {
                assert!(
                    !line.contains(note.as_str()),
                    "{}:{}: points at {note}, which is not in the repository: {line}",
                    rel(path),
                    n + 1
                );
            }
        }
    }
}

/// GitHub's anchor of a Markdown heading.
fn slug(heading: &str) -> String {
    heading
        .trim()
        .to_lowercase()
        .chars()
        .filter_map(|c| match c {
            ' ' => Some('-'),
            c if c.is_alphanumeric() || c == '-' || c == '_' => Some(c),
            _ => None,
        })
        .collect()
}

fn headings(doc: &Path) -> Vec<String> {
    let text = std::fs::read_to_string(doc).unwrap_or_else(|e| panic!("{}: {e}", doc.display()));
    let mut in_code = false;
    text.lines()
        .filter(|l| {
            if l.starts_with("```") {
                in_code = !in_code;
            }
            !in_code && l.starts_with('#')
        })
        .map(|l| l.trim_start_matches('#').trim().to_string())
        .collect()
}

#[test]
fn every_cited_document_section_and_link_exists() {
    let texts = repository_texts();
    let mut checked = 0;
    for (path, text) in &texts {
        // a document of the docs folder named anywhere, and citations of
        // one of its sections as `<document>, "Section"`
        let mut rest = text.as_str();
        while let Some(k) = rest.find("docs/") {
            let tail = &rest[k..];
            let name_end = tail
                .find(|c: char| !(c.is_ascii_alphanumeric() || "/_-.".contains(c)))
                .unwrap_or(tail.len());
            let name = tail[..name_end].trim_end_matches('.');
            if let Some(stem) = name.strip_suffix(".md") {
                let doc = root().join(format!("{stem}.md"));
                assert!(
                    doc.exists(),
                    "{}: cites {name}, which does not exist",
                    rel(path)
                );
                checked += 1;
                if let Some(cited) = tail[name_end..].strip_prefix(", \"") {
                    let section = &cited[..cited.find('"').expect("closing quote")];
                    assert!(
                        headings(&doc).iter().any(|h| h.starts_with(section)),
                        "{}: cites section \"{section}\" of {name}, which has no such heading",
                        rel(path)
                    );
                }
            }
            rest = &tail[5..];
        }
        // Markdown links to local files, with their anchors
        if path.extension().is_some_and(|e| e == "md") {
            let dir = path.parent().expect("in a folder");
            let mut rest = text.as_str();
            while let Some(k) = rest.find("](") {
                let tail = &rest[k + 2..];
                let target = &tail[..tail.find(')').unwrap_or(0)];
                rest = tail;
                if target.is_empty() || target.contains("://") || target.starts_with("mailto:") {
                    continue;
                }
                let (file, anchor) = match target.split_once('#') {
                    Some((f, a)) => (f, Some(a)),
                    None => (target, None),
                };
                let doc = if file.is_empty() {
                    path.clone()
                } else {
                    dir.join(file)
                };
                assert!(
                    doc.exists(),
                    "{}: links to {target}, which does not exist",
                    rel(path)
                );
                if let Some(a) = anchor {
                    assert!(
                        headings(&doc).iter().any(|h| slug(h) == a),
                        "{}: links to {target}, but {} has no heading with anchor #{a}",
                        rel(path),
                        rel(&doc)
                    );
                }
                checked += 1;
            }
        }
    }
    assert!(checked > 20, "only {checked} citations found");
}
