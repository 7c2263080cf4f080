//! The module map: every library module sits in one layer of the pipeline
//! and uses only modules of lower layers (read off the `crate::` paths of
//! its source, comments excluded), and the files inside each folder use
//! each other without a cycle. The same layers are listed in `src/lib.rs`
//! and the README.
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// Bottom to top; a module may use any module of a lower layer.
const LAYERS: &[&[&str]] = &[
    &["error"],
    &["files", "platform", "system"],
    &["physics", "sim", "viz"],
    &["data", "model"],
    &["run"],
    &["train", "eval", "predict", "control"],
    &["bench", "paper", "viewer"],
    &["sweep"],
    &["reproduce"],
];

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// The source without comments (line comments and doc comments).
fn code(path: &Path) -> String {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .map(|l| l.split("//").next().unwrap_or(""))
        .collect::<Vec<_>>()
        .join("\n")
}

/// Every identifier that follows `prefix` in `text`.
fn after<'a>(text: &'a str, prefix: &str) -> Vec<&'a str> {
    text.match_indices(prefix)
        .filter(|(i, _)| {
            // Whole path segments only: `crate::` but not `mycrate::`.
            *i == 0 || !text[..*i].ends_with(|c: char| c.is_alphanumeric() || c == '_')
        })
        .map(|(i, _)| {
            let rest = &text[i + prefix.len()..];
            let end = rest
                .find(|c: char| !(c.is_alphanumeric() || c == '_'))
                .unwrap_or(rest.len());
            &rest[..end]
        })
        .filter(|s| !s.is_empty())
        .collect()
}

/// Library files by their path under src/ (the binary's cli/ and main.rs
/// sit above everything and are left out).
fn library() -> Vec<(Vec<String>, String)> {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    rust_files(&src, &mut files);
    files.sort();
    files
        .into_iter()
        .filter_map(|p| {
            let rel: Vec<String> = p
                .strip_prefix(&src)
                .unwrap()
                .iter()
                .map(|s| s.to_string_lossy().trim_end_matches(".rs").to_string())
                .collect();
            (!matches!(rel[0].as_str(), "lib" | "main" | "cli")).then(|| (rel, code(&p)))
        })
        .collect()
}

fn layer_of(module: &str) -> Option<usize> {
    LAYERS.iter().position(|l| l.contains(&module))
}

/// A cycle in `edges`, if any (depth-first search).
fn find_cycle(edges: &BTreeMap<String, BTreeSet<String>>) -> Option<Vec<String>> {
    fn visit(
        n: &str,
        edges: &BTreeMap<String, BTreeSet<String>>,
        state: &mut BTreeMap<String, u8>,
        path: &mut Vec<String>,
    ) -> Option<Vec<String>> {
        match state.get(n) {
            Some(2) => return None,
            Some(1) => {
                let at = path.iter().position(|p| p == n).unwrap();
                let mut c = path[at..].to_vec();
                c.push(n.to_string());
                return Some(c);
            }
            _ => {}
        }
        state.insert(n.to_string(), 1);
        path.push(n.to_string());
        for m in edges.get(n).into_iter().flatten() {
            if let Some(c) = visit(m, edges, state, path) {
                return Some(c);
            }
        }
        path.pop();
        state.insert(n.to_string(), 2);
        None
    }
    let mut state = BTreeMap::new();
    for n in edges.keys() {
        if let Some(c) = visit(n, edges, &mut state, &mut Vec::new()) {
            return Some(c);
        }
    }
    None
}

#[test]
fn every_module_uses_only_lower_layers() {
    let mut bad = Vec::new();
    for (rel, text) in library() {
        let top = &rel[0];
        let Some(own) = layer_of(top) else {
            bad.push(format!(
                "src/{} is in no layer of tests/layers.rs",
                rel.join("/")
            ));
            continue;
        };
        for used in after(&text, "crate::") {
            if used == top {
                continue;
            }
            match layer_of(used) {
                Some(l) if l < own => {}
                _ => bad.push(format!("src/{}.rs uses crate::{used}", rel.join("/"))),
            }
        }
    }
    assert!(bad.is_empty(), "layering broken:\n{}", bad.join("\n"));
}

#[test]
fn layers_name_the_library_modules() {
    let lib = code(&Path::new(env!("CARGO_MANIFEST_DIR")).join("src/lib.rs"));
    let declared: BTreeSet<&str> = after(&lib, "pub mod ").into_iter().collect();
    let layered: BTreeSet<&str> = LAYERS.iter().flat_map(|l| l.iter().copied()).collect();
    assert_eq!(declared, layered);
}

#[test]
fn files_within_a_folder_form_no_cycle() {
    // Within each folder, which sibling files each file uses (mod.rs, the
    // folder's own front, is left out: its children may use its types).
    let mut folders: BTreeMap<String, BTreeMap<String, BTreeSet<String>>> = BTreeMap::new();
    let files = library();
    let siblings: BTreeMap<String, BTreeSet<String>> = {
        let mut m: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
        for (rel, _) in &files {
            if rel.len() > 1 && rel.last().unwrap() != "mod" {
                let folder = rel[..rel.len() - 1].join("::");
                m.entry(folder)
                    .or_default()
                    .insert(rel.last().unwrap().clone());
            }
        }
        m
    };
    for (rel, text) in &files {
        if rel.len() < 2 || rel.last().unwrap() == "mod" {
            continue;
        }
        let folder = rel[..rel.len() - 1].join("::");
        let me = rel.last().unwrap().clone();
        let names = &siblings[&folder];
        let mut used = BTreeSet::new();
        for u in after(text, "super::") {
            if names.contains(u) && *u != me {
                used.insert(u.to_string());
            }
        }
        for u in after(text, &format!("crate::{folder}::")) {
            if names.contains(u) && *u != me {
                used.insert(u.to_string());
            }
        }
        folders.entry(folder).or_default().insert(me, used);
    }
    assert!(folders.contains_key("model"), "the model folder was read");
    for (folder, edges) in &folders {
        if let Some(c) = find_cycle(edges) {
            panic!(
                "files of src/{folder} use each other in a cycle: {}",
                c.join(" -> ")
            );
        }
    }
}

#[test]
fn the_cycle_finder_finds_cycles() {
    let mut e: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    e.entry("a".into()).or_default().insert("b".into());
    e.entry("b".into()).or_default().insert("c".into());
    assert_eq!(find_cycle(&e), None);
    e.entry("c".into()).or_default().insert("a".into());
    assert_eq!(find_cycle(&e).unwrap(), ["a", "b", "c", "a"]);
}

#[test]
fn the_readme_map_names_every_module_and_only_real_paths() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let readme = std::fs::read_to_string(root.join("README.md")).unwrap();
    let start = readme
        .find("## How the code is laid out")
        .expect("README has its module map");
    let map = &readme[start..];
    let map = &map[..map[3..].find("\n## ").map_or(map.len(), |i| i + 3)];
    let mut missing = Vec::new();
    for layer in LAYERS {
        for m in *layer {
            let (file, folder) = (format!("`src/{m}.rs`"), format!("`src/{m}/`"));
            if !map.contains(&file) && !map.contains(&folder) {
                missing.push(m.to_string());
            }
        }
    }
    assert!(missing.is_empty(), "the README's map lacks {missing:?}");
    // Every `src/...` path the map names exists, and so does every file it
    // names inside a folder's row.
    let mut bad = Vec::new();
    for row in map.lines().filter(|l| l.starts_with("| ")) {
        let cells: Vec<&str> = row.split('|').map(str::trim).collect();
        let Some(path) = cells.get(2).and_then(|c| c.strip_prefix('`')) else {
            continue;
        };
        let path = path.split('`').next().unwrap();
        if !path.starts_with("src/") {
            continue;
        }
        if !root.join(path).exists() {
            bad.push(path.to_string());
        }
        if path.ends_with('/') {
            // The `name.rs` spans of the row's description.
            let what = cells.get(3).copied().unwrap_or("");
            for (k, span) in what.split('`').enumerate() {
                let f = root.join(path).join(span);
                if k % 2 == 1 && span.ends_with(".rs") && !f.exists() {
                    bad.push(format!("{path}{span}"));
                }
            }
        }
    }
    assert!(
        bad.is_empty(),
        "the README's map names missing paths: {bad:?}"
    );
}

/// The repository's text files a reader follows references in.
fn text_files() -> Vec<PathBuf> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut files = vec![root.join("README.md"), root.join(".ci/run")];
    for dir in [
        "src", "configs", "tests", "results", "docs", "scripts", "benches",
    ] {
        let mut stack = vec![root.join(dir)];
        while let Some(d) = stack.pop() {
            let Ok(entries) = std::fs::read_dir(&d) else {
                continue;
            };
            for e in entries {
                let p = e.unwrap().path();
                let ext = p.extension().and_then(|x| x.to_str()).unwrap_or("");
                if p.is_dir() {
                    stack.push(p);
                } else if matches!(ext, "rs" | "md" | "yaml" | "sh" | "py" | "toml") {
                    files.push(p);
                }
            }
        }
    }
    files.sort();
    files
}

#[test]
fn every_reference_points_into_the_repository() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    // Spelled in pieces so this file does not name them itself.
    let outside = [
        ["paper", "-facts"].concat(),
        ["../", "shared"].concat(),
        ["notes", "/"].concat(),
    ];
    let roots = [
        "src/",
        "docs/",
        "results/",
        "configs/",
        "tests/",
        "scripts/",
        "systems/",
        "pretrained/",
        "benches/",
    ];
    let mut bad = Vec::new();
    for f in text_files() {
        let text = std::fs::read_to_string(&f).unwrap_or_default();
        let rel = f.strip_prefix(root).unwrap().display().to_string();
        for o in &outside {
            if text.contains(o.as_str()) {
                bad.push(format!("{rel}: names {o}"));
            }
        }
        // Markdown links, relative to the file.
        if rel.ends_with(".md") {
            for part in text.split("](").skip(1) {
                let target = part.split(')').next().unwrap_or("");
                let target = target.split('#').next().unwrap_or("");
                if target.is_empty() || target.contains("://") {
                    continue;
                }
                if !f.parent().unwrap().join(target).exists() {
                    bad.push(format!("{rel}: link to {target}"));
                }
            }
        }
        // Paths from the repository's root, in backticks.
        for (k, span) in text.split('`').enumerate() {
            let path = span
                .split_whitespace()
                .find(|w| roots.iter().any(|r| w.starts_with(r)));
            let Some(path) = path.filter(|_| k % 2 == 1) else {
                continue;
            };
            let path = path.trim_end_matches([',', ';', ':', ')', '.', ']']);
            if path.contains(['<', '*', '{', '$', '[', '|']) || path.contains("...") {
                continue;
            }
            if !root.join(path).exists() && !root.join(path.trim_end_matches('/')).exists() {
                bad.push(format!("{rel}: `{path}`"));
            }
        }
    }
    assert!(
        bad.is_empty(),
        "{} references lead nowhere:\n{}",
        bad.len(),
        bad.join("\n")
    );
}
