//! What the browser tests share: a `fovea` server that prints its address, and a page driver
//! of `web/tests/` run in headless Chromium (the system Chromium and the npm package
//! playwright-core, both installed by scripts/setup.sh).

use std::io::{BufRead, BufReader, Lines};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdout, Command, Stdio};

/// The repository's root.
pub fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..").canonicalize().unwrap()
}

/// `fovea ARGS` started, once it printed `listening on ADDR`: the child, ADDR, and the rest of
/// its stdout (keep it open: a closed pipe would end the server at its next line).
pub fn spawn_listening(args: &[&std::ffi::OsStr]) -> (Child, String, Lines<BufReader<ChildStdout>>) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_fovea"))
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .expect("run fovea");
    let mut lines = BufReader::new(child.stdout.take().unwrap()).lines();
    let addr = loop {
        let line = lines.next().expect("the server printed its address").unwrap();
        if let Some(a) = line.strip_prefix("listening on ") {
            break a.to_string();
        }
    };
    (child, addr, lines)
}

/// Runs `web/tests/SCRIPT ARGS` and returns the JSON object it printed last.
pub fn drive_page(script: &str, args: &[String]) -> serde_json::Value {
    let repo = repo();
    let chromium = std::env::var("CHROMIUM").unwrap_or_else(|_| "/usr/bin/chromium".into());
    assert!(
        Path::new(&chromium).exists(),
        "{chromium} is missing: run scripts/setup.sh (it installs Debian's chromium)"
    );
    assert!(
        repo.join("web/node_modules/playwright-core").is_dir(),
        "web/node_modules/playwright-core is missing: run scripts/setup.sh (npm ci in web/)"
    );
    let page = Command::new("node")
        .arg(repo.join("web/tests").join(script))
        .args(args)
        .env("CHROMIUM", &chromium)
        .output()
        .expect("run node");
    let report = String::from_utf8_lossy(&page.stdout).to_string();
    assert!(
        page.status.success(),
        "browser driver failed:\n{report}\n{}",
        String::from_utf8_lossy(&page.stderr)
    );
    serde_json::from_str(report.trim().lines().last().unwrap()).unwrap()
}
