//! fovea-eval's build script: the shared rpath (build/rpath.rs), and the source commit the
//! library is built from, for eval.json's `produced_by` (src/provenance.rs).
//!
//! `FOVEA_SOURCE_COMMIT` is `git rev-parse HEAD`, with `-dirty` when tracked files differ from
//! it, or `unknown` outside a git checkout. The script reruns when HEAD, a ref or any file of the
//! workspace's sources changes, so the suffix follows edits made after a commit; not when only
//! the index does (`git status` rewrites it), which changes neither.

#[path = "../../build/rpath.rs"]
mod rpath;

use std::path::Path;
use std::process::Command;

fn git(root: &Path, args: &[&str]) -> Option<String> {
    let out = Command::new("git").arg("-C").arg(root).args(args).output().ok()?;
    out.status.success().then(|| String::from_utf8_lossy(&out.stdout).trim().to_string())
}

fn main() {
    rpath::main();
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let commit = match git(&root, &["rev-parse", "HEAD"]) {
        Some(head) if !head.is_empty() => {
            let dirty =
                git(&root, &["status", "--porcelain", "--untracked-files=no"]).is_none_or(|s| !s.is_empty());
            if dirty {
                format!("{head}-dirty")
            } else {
                head
            }
        }
        _ => "unknown".to_string(),
    };
    println!("cargo::rustc-env=FOVEA_SOURCE_COMMIT={commit}");
    if let Some(git_dir) = git(&root, &["rev-parse", "--absolute-git-dir"]) {
        for f in ["HEAD", "packed-refs", "refs"] {
            println!("cargo::rerun-if-changed={git_dir}/{f}");
        }
    }
    for d in ["crates", "assets", "build", "Cargo.lock", "Cargo.toml"] {
        println!("cargo::rerun-if-changed={}", root.join(d).display());
    }
}
