//! Records the git commit the crate is built from (`JAMKIT_GIT_COMMIT`, "unknown" outside a
//! git checkout) for the provenance of stored tables.

use std::process::Command;

fn git(args: &[&str]) -> Option<String> {
    let out = Command::new("git").args(args).output().ok()?;
    if !out.status.success() {
        return None;
    }
    let s = String::from_utf8(out.stdout).ok()?.trim().to_owned();
    (!s.is_empty()).then_some(s)
}

fn main() {
    println!("cargo:rerun-if-env-changed=JAMKIT_GIT_COMMIT");
    let commit = std::env::var("JAMKIT_GIT_COMMIT")
        .ok()
        .or_else(|| git(&["rev-parse", "HEAD"]))
        .unwrap_or_else(|| "unknown".into());
    // rebuild when HEAD moves: HEAD itself, the branch it names, and packed refs
    // (only paths that exist: a missing one would rerun this script on every build)
    let mut watch = Vec::new();
    if let Some(dir) = git(&["rev-parse", "--absolute-git-dir"]) {
        watch.push(format!("{dir}/HEAD"));
    }
    if let (Some(common), Some(head)) = (
        git(&["rev-parse", "--path-format=absolute", "--git-common-dir"]),
        git(&["symbolic-ref", "-q", "HEAD"]),
    ) {
        watch.push(format!("{common}/{head}"));
        watch.push(format!("{common}/packed-refs"));
    }
    for w in watch {
        if std::path::Path::new(&w).exists() {
            println!("cargo:rerun-if-changed={w}");
        }
    }
    println!("cargo:rerun-if-changed=build.rs");
    println!("cargo:rustc-env=JAMKIT_GIT_COMMIT={commit}");
}
