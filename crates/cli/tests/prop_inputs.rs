//! Property test through the binary: random mutations of a valid study file
//! (`jamkit study FILE --out DIR`) and of valid packing files (`jamkit info FILE`, which also
//! evaluates the packing) never panic and never hang; the exit code is 0 (valid after all),
//! 2 (refused) or 3 (ran, something did not converge).
//!
//! The study's mutations never insert digits, so a mutated study stays as small as the
//! original (one packing of 16 disks, no shear) or becomes invalid.

mod common;

use proptest::prelude::*;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const STUDY: &str = "name = \"prop\"\nseed = 1\nn = [16]\npressure = [1e-2]\ncount = 1\nchanges = 0\nresponse = false\nprotocol = \"direct\"\n";

const TOKENS: &[&str] = &[
    "-", "[", "]", "{", "}", "\"", "=", ",", ".", "\n", " ", "#", "e", "nan", "inf", "true",
    "[extra]", "n = ", "count = ", "pressure", "\u{feff}", "é", "'", "\\",
];

#[path = "../../../tests/bad-input/mutate.rs"]
mod mutate;
use mutate::edit;

/// Apply the edits to `text` with this test's tokens.
fn mutate(text: &str, edits: &[mutate::Edit]) -> String {
    mutate::mutate(text, edits, TOKENS)
}

/// Run jamkit with a timeout; the exit code, or an error naming the failure.
fn run(args: &[&str]) -> Result<i32, String> {
    let mut child = Command::new(env!("CARGO_BIN_EXE_jamkit"))
        .args(args)
        .env_remove("SLURM_ARRAY_TASK_ID")
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(|e| e.to_string())?;
    let start = Instant::now();
    loop {
        if child.try_wait().map_err(|e| e.to_string())?.is_some() {
            break;
        }
        if start.elapsed() > Duration::from_secs(60) {
            let _ = child.kill();
            let _ = child.wait();
            return Err(format!("{args:?} hung"));
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    let out = child.wait_with_output().map_err(|e| e.to_string())?;
    let stderr = String::from_utf8_lossy(&out.stderr);
    let code = out.status.code().unwrap_or(-1);
    if stderr.contains("panicked") || ![0, 2, 3].contains(&code) {
        return Err(format!("{args:?}: exit {code}: {stderr}"));
    }
    Ok(code)
}

fn scratch() -> std::path::PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join("cli-prop");
    std::fs::create_dir_all(&d).unwrap();
    d
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 40, failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn mutated_study_files_never_panic(edits in proptest::collection::vec(edit(TOKENS.len(), 8), 1..5)) {
        let dir = scratch();
        let file = dir.join("study.toml");
        let out = dir.join("study-out");
        let _ = std::fs::remove_dir_all(&out);
        std::fs::write(&file, mutate(STUDY, &edits)).unwrap();
        let r = run(&["study", file.to_str().unwrap(), "--out", out.to_str().unwrap(), "--quiet"]);
        prop_assert!(r.is_ok(), "{}", r.unwrap_err());
    }

    #[test]
    fn mutated_packings_never_panic_when_evaluated(
        reference in any::<bool>(),
        edits in proptest::collection::vec(edit(TOKENS.len(), 8), 1..5),
    ) {
        let name = if reference { "ref_valid.txt" } else { "nat_valid.jamkit" };
        let base = std::fs::read_to_string(
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/bad-input/files").join(name),
        )
        .unwrap();
        let file = scratch().join(format!("packing-{name}"));
        std::fs::write(&file, mutate(&base, &edits)).unwrap();
        let r = run(&["info", file.to_str().unwrap()]);
        prop_assert!(r.is_ok(), "{}", r.unwrap_err());
    }
}
