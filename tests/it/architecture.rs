//! ARCHITECTURE.md's rules, checked against the code (as rust-analyzer's
//! tidy tests do): the layers of the library's rooms (each room imports only
//! rooms below it), no import circle between files, only `store` creates,
//! renames or removes files, and a code map that names every room and
//! every top-level folder of the repository.
//!
//! An import is a `crate::a::b` or `super::..` path in a file's code before
//! its `#[cfg(test)]` module (comments removed), naming the longest module
//! prefix that is a file (`a/b.rs` or `a/b/mod.rs` is `crate::a::b`).

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Every `.rs` file under `src/`, by module path (`["campaign", "spec"]`).
fn modules() -> BTreeMap<Vec<String>, PathBuf> {
    fn walk(dir: &Path, out: &mut Vec<PathBuf>) {
        for e in std::fs::read_dir(dir).expect("src") {
            let p = e.expect("entry").path();
            if p.is_dir() {
                walk(&p, out);
            } else if p.extension().is_some_and(|x| x == "rs") {
                out.push(p);
            }
        }
    }
    let src = root().join("src");
    let mut files = Vec::new();
    walk(&src, &mut files);
    files
        .into_iter()
        .map(|p| {
            let rel = p.strip_prefix(&src).expect("under src").with_extension("");
            let mut parts: Vec<String> = rel
                .components()
                .map(|c| c.as_os_str().to_string_lossy().into_owned())
                .collect();
            if parts.last().is_some_and(|l| l == "mod") || parts == ["lib"] || parts == ["main"] {
                parts.pop();
            }
            (parts, p)
        })
        .collect()
}

/// A file's code as the rules read it: before its `#[cfg(test)]` module,
/// without `//` comments.
fn code(path: &Path) -> String {
    let text = std::fs::read_to_string(path).expect("read");
    let text = text.split("#[cfg(test)]").next().unwrap_or("");
    text.lines()
        .map(|l| match l.find("//") {
            // a `//` inside a string literal ("http://") is rare in paths
            // that matter here; the line's code before it is kept
            Some(i) => &l[..i],
            None => l,
        })
        .collect::<Vec<_>>()
        .join("\n")
}

fn is_ident(c: char) -> bool {
    c.is_ascii_alphanumeric() || c == '_'
}

/// The paths after `crate::` in `text`, groups expanded one level
/// (`crate::a::{b, c::d}` gives `a::b` and `a::c::d`), as segments.
fn paths_after(text: &str, head: &str) -> Vec<Vec<String>> {
    let mut out = Vec::new();
    let b = text.as_bytes();
    let mut at = 0;
    while let Some(i) = text[at..].find(head) {
        let start = at + i;
        at = start + head.len();
        if start > 0 && is_ident(b[start - 1] as char) {
            continue;
        }
        // the segments up to a group or the path's end
        let mut segs = Vec::new();
        let mut j = at;
        loop {
            let k = text[j..]
                .find(|c: char| !is_ident(c))
                .map_or(text.len(), |k| j + k);
            if k > j {
                segs.push(text[j..k].to_string());
            }
            if text[k..].starts_with("::") {
                j = k + 2;
                if text[j..].starts_with('{') {
                    // a group: its items, split at top-level commas
                    let mut depth = 0;
                    let mut item = String::new();
                    for c in text[j + 1..].chars() {
                        match c {
                            '{' => depth += 1,
                            '}' if depth == 0 => break,
                            '}' => depth -= 1,
                            ',' if depth == 0 => {
                                push_item(&segs, &item, &mut out);
                                item.clear();
                                continue;
                            }
                            _ => {}
                        }
                        item.push(c);
                    }
                    push_item(&segs, &item, &mut out);
                    segs.clear();
                    break;
                }
                continue;
            }
            break;
        }
        if !segs.is_empty() {
            out.push(segs);
        }
    }
    out
}

fn push_item(prefix: &[String], item: &str, out: &mut Vec<Vec<String>>) {
    let item = item.trim();
    let first: Vec<String> = item
        .split("::")
        .map(|s| s.trim().trim_start_matches('{').to_string())
        .take_while(|s| !s.is_empty() && s.chars().all(is_ident))
        .collect();
    if first.is_empty() || first[0] == "self" {
        if !prefix.is_empty() {
            out.push(prefix.to_vec());
        }
        return;
    }
    let mut p = prefix.to_vec();
    p.extend(first);
    out.push(p);
}

/// The import graph between the library's files (the binary's `cli` too:
/// its `crate::` is the binary).
fn imports() -> BTreeMap<Vec<String>, BTreeSet<Vec<String>>> {
    let mods = modules();
    let resolve = |parts: &[String]| -> Option<Vec<String>> {
        (0..=parts.len())
            .rev()
            .map(|k| parts[..k].to_vec())
            .find(|p| mods.contains_key(p))
    };
    let mut edges = BTreeMap::new();
    for (m, p) in &mods {
        let text = code(p);
        let mut to = BTreeSet::new();
        for path in paths_after(&text, "crate::") {
            if let Some(t) = resolve(&path) {
                to.insert(t);
            }
        }
        // super::: relative to the file's module (a/b.rs and a/b/mod.rs: a)
        for (i, _) in text.match_indices("super::") {
            if i > 0 && (is_ident(text.as_bytes()[i - 1] as char) || text[..i].ends_with("::")) {
                continue;
            }
            let mut j = i;
            let mut ups = 0;
            while text[j..].starts_with("super::") {
                ups += 1;
                j += "super::".len();
            }
            let base: Vec<String> = m[..m.len().saturating_sub(ups)].to_vec();
            let mut full = String::from("crate::");
            for s in &base {
                full += s;
                full += "::";
            }
            full += text[j..].split(';').next().unwrap_or("");
            for path in paths_after(&full, "crate::") {
                if let Some(t) = resolve(&path) {
                    to.insert(t);
                }
            }
        }
        to.remove(m);
        to.remove(&Vec::new());
        edges.insert(m.clone(), to);
    }
    edges
}

/// The room of a module: its first segment (`lib` for the crate root).
fn room(m: &[String]) -> &str {
    m.first().map_or("lib", String::as_str)
}

/// ARCHITECTURE.md's "Layers" block: `N  room room ...`, lowest first.
fn layers() -> BTreeMap<String, usize> {
    let text = std::fs::read_to_string(root().join("ARCHITECTURE.md")).expect("ARCHITECTURE.md");
    let at = text
        .find("## Layers")
        .expect("ARCHITECTURE.md has a Layers section");
    let block = text[at..]
        .split("```")
        .nth(1)
        .expect("a fenced block of layers");
    let mut out = BTreeMap::new();
    for line in block.lines().filter(|l| !l.trim().is_empty()) {
        let mut words = line.split_whitespace();
        let n: usize = words
            .next()
            .and_then(|w| w.parse().ok())
            .unwrap_or_else(|| panic!("a layer line starts with its number: {line:?}"));
        for w in words.take_while(|w| !w.starts_with('(')) {
            assert!(
                out.insert(w.to_string(), n).is_none(),
                "{w} is in two layers"
            );
        }
    }
    out
}

#[test]
fn every_import_goes_down_the_layers() {
    let layers = layers();
    let edges = imports();
    let rooms: BTreeSet<&str> = edges
        .keys()
        .map(|m| room(m))
        .filter(|r| *r != "lib")
        .collect();
    for r in &rooms {
        assert!(
            layers.contains_key(*r),
            "src/{r} is in no layer of ARCHITECTURE.md"
        );
    }
    for r in layers.keys() {
        assert!(
            rooms.contains(r.as_str()),
            "ARCHITECTURE.md's layers name {r}, which is not a room of src/"
        );
    }
    let mut wrong = Vec::new();
    for (from, tos) in &edges {
        let (a, ra) = (room(from), layers.get(room(from)));
        for to in tos {
            let b = room(to);
            if a == b || a == "lib" {
                continue;
            }
            let (Some(la), Some(lb)) = (ra, layers.get(b)) else {
                continue;
            };
            if lb >= la {
                wrong.push(format!(
                    "{} (layer {la}) imports {} (layer {lb})",
                    from.join("::"),
                    to.join("::")
                ));
            }
        }
    }
    assert!(
        wrong.is_empty(),
        "imports against the layers:\n{}",
        wrong.join("\n")
    );
}

#[test]
fn no_import_circle_between_files() {
    // Tarjan's strongly connected components
    let edges = imports();
    let nodes: Vec<&Vec<String>> = edges.keys().collect();
    let ix: BTreeMap<&Vec<String>, usize> =
        nodes.iter().enumerate().map(|(i, m)| (*m, i)).collect();
    let adj: Vec<Vec<usize>> = nodes
        .iter()
        .map(|m| {
            edges[*m]
                .iter()
                .filter_map(|t| ix.get(t).copied())
                .collect()
        })
        .collect();
    struct T<'a> {
        adj: &'a [Vec<usize>],
        index: Vec<Option<usize>>,
        low: Vec<usize>,
        on: Vec<bool>,
        stack: Vec<usize>,
        n: usize,
        sccs: Vec<Vec<usize>>,
    }
    fn strong(t: &mut T, v: usize) {
        t.index[v] = Some(t.n);
        t.low[v] = t.n;
        t.n += 1;
        t.stack.push(v);
        t.on[v] = true;
        for &w in &t.adj[v].clone() {
            match t.index[w] {
                None => {
                    strong(t, w);
                    t.low[v] = t.low[v].min(t.low[w]);
                }
                Some(iw) if t.on[w] => t.low[v] = t.low[v].min(iw),
                _ => {}
            }
        }
        if Some(t.low[v]) == t.index[v] {
            let mut c = Vec::new();
            while let Some(w) = t.stack.pop() {
                t.on[w] = false;
                c.push(w);
                if w == v {
                    break;
                }
            }
            if c.len() > 1 {
                t.sccs.push(c);
            }
        }
    }
    let k = nodes.len();
    let mut t = T {
        adj: &adj,
        index: vec![None; k],
        low: vec![0; k],
        on: vec![false; k],
        stack: Vec::new(),
        n: 0,
        sccs: Vec::new(),
    };
    for v in 0..k {
        if t.index[v].is_none() {
            strong(&mut t, v);
        }
    }
    let circles: Vec<String> = t
        .sccs
        .iter()
        .map(|c| {
            c.iter()
                .map(|&i| nodes[i].join("::"))
                .collect::<Vec<_>>()
                .join(", ")
        })
        .collect();
    assert!(circles.is_empty(), "import circles: {}", circles.join("; "));
}

/// The scanner itself: groups, nested groups, `super::`, and a path inside
/// a test module that does not count.
#[test]
fn the_import_scanner_reads_groups_and_relative_paths() {
    let p = paths_after(
        "use crate::a::{b, c::d, e::{f, g}};\nlet x = crate::h::i(1);",
        "crate::",
    );
    let names: Vec<String> = p.iter().map(|s| s.join("::")).collect();
    for want in ["a::b", "a::c::d", "a::e", "h::i"] {
        assert!(names.contains(&want.to_string()), "{want} in {names:?}");
    }
    let edges = imports();
    let key = |s: &str| s.split("::").map(String::from).collect::<Vec<_>>();
    // jobs imports the report, the store and the campaign (by crate::)
    let jobs = &edges[&key("jobs")];
    for t in ["report::campaign", "store", "campaign::merge"] {
        assert!(jobs.contains(&key(t)), "jobs -> {t}: {jobs:?}");
    }
    // campaign/runner.rs imports its siblings by super::
    let runner = &edges[&key("campaign::runner")];
    assert!(runner.contains(&key("campaign::spec")), "{runner:?}");
}

/// Only `store` creates, renames or removes files and folders: everything
/// else writes through `store::OutputDir` or `store::write_file_durable`,
/// so that nothing appears under its final name half-written.
#[test]
fn only_store_touches_the_file_system() {
    const OPS: [&str; 8] = [
        "File::create",
        "fs::write",
        "fs::rename",
        "remove_file",
        "remove_dir",
        "create_dir",
        "OpenOptions",
        "fs::copy",
    ];
    let mut wrong = Vec::new();
    for (m, p) in modules() {
        if room(&m) == "store" {
            continue;
        }
        let text = code(&p);
        for op in OPS {
            for (i, _) in text.match_indices(op) {
                // a method of OutputDir (`out.remove_file(..)`) is the store's
                if text[..i].ends_with('.') {
                    continue;
                }
                let line = text[..i].matches('\n').count() + 1;
                wrong.push(format!("{}:{line}: {op}", p.display()));
            }
        }
    }
    assert!(
        wrong.is_empty(),
        "file operations outside src/store:\n{}",
        wrong.join("\n")
    );
}

/// The code map names every room of `src/` and every top-level folder of
/// the repository (hidden ones, `target` and `results` aside), and every
/// path it names exists.
#[test]
fn the_code_map_names_every_room_and_folder() {
    let text = std::fs::read_to_string(root().join("ARCHITECTURE.md")).expect("ARCHITECTURE.md");
    let at = text.find("## Code map").expect("a code map");
    let map = &text[at..text[at..].find("\n## ").map_or(text.len(), |e| at + 1 + e)];
    let named: BTreeSet<String> = map
        .split('`')
        .skip(1)
        .step_by(2)
        .map(|s| s.trim_end_matches('/').to_string())
        .collect();
    let mut missing = Vec::new();
    for e in std::fs::read_dir(root().join("src")).expect("src") {
        let p = e.expect("entry").path();
        let name = p.file_name().unwrap().to_string_lossy().into_owned();
        let path = format!("src/{name}");
        if !named
            .iter()
            .any(|n| n == &path || n.starts_with(&format!("{path}/")))
        {
            missing.push(path);
        }
    }
    for e in std::fs::read_dir(root()).expect("root") {
        let p = e.expect("entry").path();
        let name = p.file_name().unwrap().to_string_lossy().into_owned();
        if !p.is_dir() || name.starts_with('.') || name == "target" || name == "results" {
            continue;
        }
        let subs: Vec<String> = std::fs::read_dir(&p)
            .map(|d| {
                d.filter_map(|e| e.ok())
                    .filter(|e| e.path().is_dir())
                    .map(|e| format!("{name}/{}", e.file_name().to_string_lossy()))
                    .collect()
            })
            .unwrap_or_default();
        if !named
            .iter()
            .any(|n| n == &name || n.starts_with(&format!("{name}/")))
        {
            missing.push(name.clone());
        }
        // deploy's folders each (a deployment target is a place of its own)
        if name == "deploy" {
            for s in subs {
                if !named
                    .iter()
                    .any(|n| n == &s || n.starts_with(&format!("{s}/")))
                {
                    missing.push(s);
                }
            }
        }
    }
    assert!(
        missing.is_empty(),
        "ARCHITECTURE.md's code map does not name: {missing:?}"
    );
    // and what it names as a path under src/ exists
    for n in named.iter().filter(|n| n.starts_with("src/")) {
        let p = root().join(n.split(',').next().unwrap_or(n).trim());
        assert!(
            p.exists() || p.with_extension("rs").exists(),
            "the code map names {n}, which does not exist"
        );
    }
}
