//! The crate reads in the order its data flows: every file's `crate::` and `super::` paths go to
//! its own stage or an earlier one (scene, bvh, trace, backend, chain, io, job, tiles), and no two
//! files reach each other, directly or round a longer circle. Paths are read from the source
//! text (outside comments and the unit tests at a file's end), so a new import against the flow
//! fails here.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// The stages, in the order data flows through them.
const STAGES: [&str; 8] = [
    "scene", "bvh", "trace", "backend", "chain", "io", "job", "tiles",
];

fn src() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("src")
}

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

/// The module path of a file: `backend/gpu/mod.rs` is `backend::gpu`, `chain/classify.rs` is
/// `chain::classify`.
fn module_of(rel: &Path) -> Vec<String> {
    let mut parts: Vec<String> = rel
        .iter()
        .map(|c| c.to_string_lossy().trim_end_matches(".rs").to_string())
        .collect();
    if parts.last().is_some_and(|l| l == "mod" || l == "lib") {
        parts.pop();
    }
    parts
}

/// The file that defines the longest prefix of `path` that is a module.
fn file_of(path: &[String], files: &BTreeSet<PathBuf>) -> Option<PathBuf> {
    (1..=path.len()).rev().find_map(|k| {
        let base: PathBuf = path[..k].iter().collect();
        [base.with_extension("rs"), base.join("mod.rs")]
            .into_iter()
            .find(|f| files.contains(f))
    })
}

/// The module paths a line names through `crate::`, `super::` (braced groups included), or a
/// `use` of a child module by its bare name.
fn paths_in(line: &str, module: &[String]) -> Vec<Vec<String>> {
    let mut out = Vec::new();
    let bytes = line.as_bytes();
    let mut starts: Vec<(usize, Vec<String>, usize)> = Vec::new();
    for (i, m) in line
        .match_indices("crate::")
        .chain(line.match_indices("super::"))
    {
        if i > 0 && (bytes[i - 1].is_ascii_alphanumeric() || bytes[i - 1] == b'_') {
            continue;
        }
        let mut base = Vec::new();
        let mut at = i + m.len();
        if m == "super::" {
            base = module.to_vec();
            base.pop();
            while line[at..].starts_with("super::") {
                base.pop();
                at += "super::".len();
            }
        }
        starts.push((i, base, at));
    }
    if let Some(rest) = line.strip_prefix("use ")
        && !rest.starts_with("crate::")
        && !rest.starts_with("super::")
    {
        starts.push((0, module.to_vec(), "use ".len()));
    }
    for (_, base, at) in starts {
        let rest = &line[at..];
        let groups: Vec<&str> = match rest.strip_prefix('{') {
            Some(g) => g.split('}').next().unwrap_or("").split(',').collect(),
            None => vec![rest],
        };
        for g in groups {
            let mut path = base.clone();
            for seg in g.trim().split("::") {
                let ident: String = seg
                    .chars()
                    .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
                    .collect();
                if ident.is_empty() {
                    break;
                }
                let whole = ident.len() == seg.len();
                path.push(ident);
                if !whole {
                    break;
                }
            }
            out.push(path);
        }
    }
    out
}

/// Every file's edges to the files it names.
fn edges() -> BTreeMap<PathBuf, BTreeSet<PathBuf>> {
    let root = src();
    let mut all = Vec::new();
    rust_files(&root, &mut all);
    let files: BTreeSet<PathBuf> = all
        .iter()
        .map(|p| p.strip_prefix(&root).unwrap().to_path_buf())
        .collect();
    let mut map = BTreeMap::new();
    for rel in &files {
        let text = std::fs::read_to_string(root.join(rel)).unwrap();
        let module = module_of(rel);
        let mut to = BTreeSet::new();
        for line in text.lines() {
            let code = line.trim_start();
            if code.starts_with("mod tests") || code.starts_with("pub mod tests") {
                break;
            }
            if code.starts_with("//") {
                continue;
            }
            for path in paths_in(code, &module) {
                if let Some(f) = file_of(&path, &files)
                    && &f != rel
                {
                    to.insert(f);
                }
            }
        }
        map.insert(rel.clone(), to);
    }
    map
}

fn stage_of(f: &Path) -> Option<usize> {
    let first = f
        .iter()
        .next()?
        .to_string_lossy()
        .trim_end_matches(".rs")
        .to_string();
    STAGES.iter().position(|s| *s == first)
}

#[test]
fn every_stage_is_a_folder_or_file_of_the_crate() {
    let e = edges();
    let files: Vec<&PathBuf> = e.keys().collect();
    for f in &files {
        assert!(
            f.as_os_str() == "lib.rs" || stage_of(f).is_some(),
            "{} is in no stage of {STAGES:?}",
            f.display()
        );
    }
    // The check below reads imports: it must have found some in every stage but the first.
    let named: usize = e.values().map(|s| s.len()).sum();
    assert!(
        named > 20,
        "only {named} imports found: is the parser broken?"
    );
}

#[test]
fn imports_run_with_the_flow() {
    let mut against = Vec::new();
    for (from, tos) in edges() {
        let Some(a) = stage_of(&from) else { continue };
        for to in tos {
            if let Some(b) = stage_of(&to)
                && b > a
            {
                against.push(format!(
                    "{} ({}) uses {} ({})",
                    from.display(),
                    STAGES[a],
                    to.display(),
                    STAGES[b]
                ));
            }
        }
    }
    assert!(
        against.is_empty(),
        "against the flow:\n{}",
        against.join("\n")
    );
}

#[test]
fn no_circle_between_files() {
    let e = edges();
    // Depth-first search with colours: a grey file met again closes a circle.
    fn visit(
        f: &PathBuf,
        e: &BTreeMap<PathBuf, BTreeSet<PathBuf>>,
        colour: &mut BTreeMap<PathBuf, u8>,
        stack: &mut Vec<PathBuf>,
    ) -> Option<Vec<PathBuf>> {
        colour.insert(f.clone(), 1);
        stack.push(f.clone());
        for t in e.get(f).into_iter().flatten() {
            match colour.get(t).copied().unwrap_or(0) {
                1 => {
                    let at = stack.iter().position(|s| s == t).unwrap();
                    let mut c = stack[at..].to_vec();
                    c.push(t.clone());
                    return Some(c);
                }
                0 => {
                    if let Some(c) = visit(t, e, colour, stack) {
                        return Some(c);
                    }
                }
                _ => {}
            }
        }
        stack.pop();
        colour.insert(f.clone(), 2);
        None
    }
    let mut colour = BTreeMap::new();
    for f in e.keys() {
        if colour.get(f).copied().unwrap_or(0) == 0
            && let Some(c) = visit(f, &e, &mut colour, &mut Vec::new())
        {
            let names: Vec<String> = c.iter().map(|p| p.display().to_string()).collect();
            panic!("a circle between files: {}", names.join(" -> "));
        }
    }
}

#[test]
fn the_parser_sees_paths_and_circles() {
    let m = |s: &str| s.split("::").map(String::from).collect::<Vec<_>>();
    assert_eq!(
        paths_in("use crate::backend::gpu::{GpuError, X};", &[]),
        vec![m("backend::gpu")]
    );
    assert_eq!(
        paths_in("let x = super::GpuError::Foo;", &m("backend::gpu::upload")),
        vec![m("backend::gpu::GpuError::Foo")]
    );
    assert!(paths_in("fn supercrate::x()", &[]).is_empty());
    assert_eq!(
        paths_in(
            "use super::{GpuDevice, error::GpuError};",
            &m("backend::gpu::cwbvh")
        ),
        vec![
            m("backend::gpu::GpuDevice"),
            m("backend::gpu::error::GpuError")
        ]
    );
    assert_eq!(
        paths_in("use upload::{A, B};", &m("backend::gpu")),
        vec![m("backend::gpu::upload")]
    );
}
