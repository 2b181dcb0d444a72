//! The bad-input corpus: every case of tests/bad-input/cases.txt run through the binary.
//!
//! Each case gives the arguments, the exit code expected and a fragment of the expected
//! message (see the file's header). Beyond its own expectation, every case must finish
//! within [`TIMEOUT`], never panic (no "panicked" on stderr, no exit code 101) and never
//! exit 0 unless the case says the input is valid. All failures are collected and reported
//! together. Two argument tokens set up the case's surroundings (Unix only; see the file's
//! header): `@FIFO` (a named pipe made in the case's directory) and a leading
//! `@STDOUT_FULL` (standard output on `/dev/full`).

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// Longest a case may run (the slowest cases create a packing of 16 disks).
const TIMEOUT: Duration = Duration::from_secs(60);

struct Case {
    line: usize,
    exit: i32,
    fragment: String,
    args: Vec<String>,
}

fn corpus_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/bad-input")
}

fn parse_cases(text: &str) -> Vec<Case> {
    let mut cases = Vec::new();
    for (k, raw) in text.lines().enumerate() {
        let line = raw.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let parts: Vec<&str> = line.splitn(3, '|').map(str::trim).collect();
        assert_eq!(
            parts.len(),
            3,
            "cases.txt:{}: need EXIT | FRAGMENT | ARGS",
            k + 1
        );
        let exit = parts[0]
            .parse()
            .unwrap_or_else(|_| panic!("cases.txt:{}: bad exit code", k + 1));
        assert!(!parts[1].is_empty(), "cases.txt:{}: empty fragment", k + 1);
        cases.push(Case {
            line: k + 1,
            exit,
            fragment: parts[1].to_owned(),
            args: parts[2].split_whitespace().map(String::from).collect(),
        });
    }
    cases
}

/// Run one case; `Err` says what went wrong.
fn run_case(case: &Case, scratch: &Path) -> Result<(), String> {
    let files = corpus_dir().join("files");
    let reference = common::data_dir().join("packings");
    let out_dir = scratch.join(format!("case-{}", case.line));
    let _ = std::fs::remove_dir_all(&out_dir);
    std::fs::create_dir_all(&out_dir).map_err(|e| e.to_string())?;
    let out = out_dir.join("out");
    let fifo = out_dir.join("fifo");
    let full_stdout = case.args.first().is_some_and(|a| a == "@STDOUT_FULL");
    let tokens = &case.args[usize::from(full_stdout)..];
    if tokens.iter().any(|a| a.contains("@FIFO")) {
        let made = Command::new("mkfifo").arg(&fifo).status();
        if !made.is_ok_and(|s| s.success()) {
            return Err(format!("cannot make the named pipe {}", fifo.display()));
        }
    }
    let args: Vec<String> = tokens
        .iter()
        .map(|a| {
            a.replace("@F/", &format!("{}/", files.display()))
                .replace("@FIFO", &fifo.display().to_string())
                .replace("@F", &files.display().to_string())
                .replace("@R/", &format!("{}/", reference.display()))
                .replace("@OUT", &out.display().to_string())
        })
        .collect();
    let stdout_path = out_dir.join("stdout");
    let stderr_path = out_dir.join("stderr");
    let stdout = if full_stdout {
        std::fs::OpenOptions::new()
            .write(true)
            .open("/dev/full")
            .map_err(|e| format!("cannot open /dev/full: {e}"))?
    } else {
        std::fs::File::create(&stdout_path).map_err(|e| e.to_string())?
    };
    let mut child = Command::new(env!("CARGO_BIN_EXE_jamkit"))
        .args(&args)
        .env_remove("SLURM_ARRAY_TASK_ID")
        .env_remove("SLURM_ARRAY_TASK_COUNT")
        .stdin(Stdio::null())
        .stdout(stdout)
        .stderr(std::fs::File::create(&stderr_path).map_err(|e| e.to_string())?)
        .spawn()
        .map_err(|e| format!("cannot start jamkit: {e}"))?;
    let start = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().map_err(|e| e.to_string())? {
            break s;
        }
        if start.elapsed() > TIMEOUT {
            let _ = child.kill();
            let _ = child.wait();
            return Err(format!("hung: killed after {TIMEOUT:?}"));
        }
        std::thread::sleep(Duration::from_millis(5));
    };
    let stdout =
        String::from_utf8_lossy(&std::fs::read(&stdout_path).unwrap_or_default()).into_owned();
    let stderr =
        String::from_utf8_lossy(&std::fs::read(&stderr_path).unwrap_or_default()).into_owned();
    let code = status.code();
    let short = |s: &str| s.chars().take(600).collect::<String>();
    if stderr.contains("panicked") || code == Some(101) {
        return Err(format!("panicked (exit {code:?}): {}", short(&stderr)));
    }
    if code != Some(case.exit) {
        return Err(format!(
            "exit {code:?}, expected {}; stderr: {}",
            case.exit,
            short(&stderr)
        ));
    }
    if fifo.exists()
        && !std::fs::symlink_metadata(&fifo).is_ok_and(|m| {
            use std::os::unix::fs::FileTypeExt;
            m.file_type().is_fifo()
        })
    {
        return Err("the named pipe was replaced".into());
    }
    let haystack = if case.exit == 0 { &stdout } else { &stderr };
    if !haystack
        .to_lowercase()
        .contains(&case.fragment.to_lowercase())
    {
        return Err(format!(
            "output lacks `{}`; {}: {}",
            case.fragment,
            if case.exit == 0 { "stdout" } else { "stderr" },
            short(haystack)
        ));
    }
    if case.exit != 0 && !stderr.lines().any(|l| l.starts_with("error")) {
        return Err(format!("stderr has no `error` line: {}", short(&stderr)));
    }
    let _ = std::fs::remove_dir_all(&out_dir);
    Ok(())
}

#[test]
fn every_bad_input_is_refused_clearly() {
    let text = std::fs::read_to_string(corpus_dir().join("cases.txt")).expect("cases.txt");
    let cases = parse_cases(&text);
    assert!(
        cases.len() >= 150,
        "the corpus shrank: {} cases",
        cases.len()
    );
    let scratch = Path::new(env!("CARGO_TARGET_TMPDIR")).join("bad-input");
    let next = std::sync::atomic::AtomicUsize::new(0);
    let failures = std::sync::Mutex::new(Vec::new());
    std::thread::scope(|s| {
        for _ in 0..4 {
            s.spawn(|| loop {
                let k = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                let Some(case) = cases.get(k) else { break };
                if let Err(e) = run_case(case, &scratch) {
                    failures.lock().unwrap().push(format!(
                        "cases.txt:{} ({}): {e}",
                        case.line,
                        case.args.join(" ")
                    ));
                }
            });
        }
    });
    let mut failures = failures.into_inner().unwrap();
    failures.sort();
    assert!(
        failures.is_empty(),
        "{} of {} cases failed:\n{}",
        failures.len(),
        cases.len(),
        failures.join("\n")
    );
}
