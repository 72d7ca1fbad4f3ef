//! The repository stands alone: no file points outside the checkout. A user's clone has only
//! the repository, so neither a sibling `shared` folder nor the project's private notes exist
//! there. Facts from the paper and the reference code are cited from `docs/decisions.md`; data
//! that code or docs need is shipped inside the repository.
//!
//! Scans the text files git knows (tracked, plus untracked ones that are not ignored, since
//! those are about to be committed); without git, walks the tree, skipping `target/`, `.git/`
//! and `.mujoco/`.

use std::path::{Path, PathBuf};
use std::process::Command;

/// What must not appear. Spelt in pieces so that this file does not match itself.
const NEEDLES: [(&str, &str); 3] = [
    (
        concat!("..", "/shared"),
        "a folder beside the checkout that clones do not have",
    ),
    (
        concat!("/work", "/shared"),
        "an absolute path on the machine this was written on",
    ),
    (
        concat!("reference", ".md"),
        "a notes file that is not in the repository; cite `docs/decisions.md §N` instead",
    ),
];

/// Directories never scanned when walking the tree by hand.
const SKIP_DIRS: [&str; 3] = ["target", ".git", ".mujoco"];

fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("xtask sits in the workspace root")
        .to_path_buf()
}

/// Repository-relative paths from git, or `None` if git cannot list them.
fn git_files(root: &Path) -> Option<Vec<PathBuf>> {
    let out = Command::new("git")
        .args([
            "ls-files",
            "-z",
            "--cached",
            "--others",
            "--exclude-standard",
        ])
        .current_dir(root)
        .output()
        .ok()?;
    if !out.status.success() {
        return None;
    }
    let mut files: Vec<PathBuf> = out
        .stdout
        .split(|b| *b == 0)
        .filter(|p| !p.is_empty())
        .map(|p| PathBuf::from(String::from_utf8_lossy(p).into_owned()))
        .collect();
    files.sort();
    files.dedup();
    Some(files)
}

fn walk(root: &Path, dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for entry in entries.flatten() {
        let path = entry.path();
        let Ok(kind) = entry.file_type() else {
            continue;
        };
        if kind.is_dir() {
            let name = entry.file_name();
            if !SKIP_DIRS.iter().any(|s| name == *s) {
                walk(root, &path, out);
            }
        } else if kind.is_file() {
            if let Ok(rel) = path.strip_prefix(root) {
                out.push(rel.to_path_buf());
            }
        }
    }
}

/// The text of a file, or `None` for binaries (a NUL byte in the first 8000 bytes, as git
/// decides) and for paths that are not readable files (a deleted file, a submodule).
fn text_of(path: &Path) -> Option<String> {
    let bytes = std::fs::read(path).ok()?;
    if bytes[..bytes.len().min(8000)].contains(&0) {
        return None;
    }
    Some(String::from_utf8_lossy(&bytes).into_owned())
}

#[test]
fn no_file_points_outside_the_repository() {
    let root = workspace_root();
    let files = git_files(&root).unwrap_or_else(|| {
        let mut v = Vec::new();
        walk(&root, &root, &mut v);
        v.sort();
        v
    });
    assert!(!files.is_empty(), "no files found under {}", root.display());

    let mut hits = Vec::new();
    let mut offending_files = Vec::new();
    for rel in &files {
        let Some(text) = text_of(&root.join(rel)) else {
            continue;
        };
        let before = hits.len();
        for (i, line) in text.lines().enumerate() {
            for (needle, why) in NEEDLES {
                if line.contains(needle) {
                    let shown: String = line.trim().chars().take(120).collect();
                    hits.push(format!(
                        "  {}:{}: `{needle}` ({why})\n      {shown}",
                        rel.display(),
                        i + 1
                    ));
                }
            }
        }
        if hits.len() > before {
            offending_files.push(rel.display().to_string());
        }
    }

    assert!(
        hits.is_empty(),
        "the repository must stand alone, but {} line(s) in {} file(s) point outside it:\n{}\n\n\
         Files: {}\n\n\
         How to fix: cite facts from the paper or the reference code as \
         `docs/decisions.md §N` (add them there, in our own words, if they are missing), and \
         ship any data a command or document needs inside the repository (e.g. under `crates/report/data/`), \
         referring to it by a path relative to the workspace root.",
        hits.len(),
        offending_files.len(),
        hits.join("\n"),
        offending_files.join(", ")
    );
}
