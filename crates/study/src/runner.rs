//! Running a task of a study in a directory, resuming what is stored, and assembling the
//! task's tables (layout in the crate docs).
//!
//! A task (I of C) owns members I, I + C, I + 2C, … of the study's member order. It skips the
//! members already stored (in any complete table set, or as parts), runs the others in
//! parallel, writing each member's parts as soon as it is done, and, once all its members are
//! stored, writes its table set `tables/{table}.t{I}of{C}.parquet` from the parts of the members
//! not yet in a set, then removes those parts. Sets of different tasks (or of different splits
//! of one study) hold disjoint members, so reading every set gives each member once.

use crate::member::run_member;
use crate::spec::{MemberKey, Study};
use crate::{StudyError, PACKINGS_DIR, PARTS_DIR, STUDY_FILE};
use jamkit_io::tables::{
    read_study_tables, read_table, table_path, table_tags, write_table, ContactRow, EventRow,
    MemberRows, PackingRow, Provenance, ResponseRow, StressRow, StudyTables, TableRow, TABLES,
    TABLES_DIR,
};
use jamkit_io::write_atomic;
use rayon::prelude::*;
use std::collections::HashSet;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// How a task runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RunOptions {
    /// Number of array tasks the study is split into (≥ 1).
    pub tasks: usize,
    /// This task, 0 ≤ task < tasks.
    pub task: usize,
    /// Worker threads (`None`: all cores).
    pub threads: Option<usize>,
}

impl Default for RunOptions {
    fn default() -> Self {
        Self {
            tasks: 1,
            task: 0,
            threads: None,
        }
    }
}

/// What a task did.
#[derive(Clone, Debug, PartialEq)]
pub struct RunSummary {
    /// Members of this task.
    pub mine: usize,
    /// Members run now.
    pub run: usize,
    /// Members found stored and skipped.
    pub skipped: usize,
    /// Members that failed: (name, reason). Their packings, if made, are kept.
    pub failed: Vec<(String, String)>,
    /// The tag of the table set written, if any.
    pub written: Option<String>,
    /// Members of the whole study stored in complete table sets.
    pub done: usize,
    /// Members of the whole study.
    pub total: usize,
    /// Wall time (s).
    pub seconds: f64,
}

impl RunSummary {
    /// Whether every member of the study is in the tables.
    pub fn complete(&self) -> bool {
        self.done == self.total
    }
}

/// The study key tuple of a member, as stored in rows, with P0 as bits (hashable).
fn key_bits(seed: u64, m: &MemberKey) -> (u32, u64, u64, u64) {
    (m.n as u32, m.p0.to_bits(), seed, m.index)
}

fn row_key_bits<R: TableRow>(r: &R) -> (u32, u64, u64, u64) {
    let k = r.key();
    (k.0, k.1.to_bits(), k.2, k.3)
}

fn part_path(dir: &Path, name: &str, table: &str) -> PathBuf {
    dir.join(PARTS_DIR).join(format!("{name}.{table}.parquet"))
}

/// The provenance recorded in every table file of `study`.
pub fn provenance(study: &Study) -> Provenance {
    let mut p = Provenance::default();
    p.set("jamkit.version", crate::VERSION);
    p.set("jamkit.commit", crate::GIT_COMMIT);
    p.set("jamkit.study", study.to_toml());
    p.set("jamkit.seed", study.seed.to_string());
    p.set(
        "jamkit.member_seeds",
        "jamkit_sim::create::member_seed(seed, N, P0, index): SplitMix64 over (seed, N, bits of P0, index), then Xoshiro256++",
    );
    p.set("jamkit.protocol", study.protocol().name());
    p.set("jamkit.potential", study.potential.as_str());
    p.set(
        "jamkit.schedule",
        format!("{:?}", jamkit_sim::shear::Schedule::default()),
    );
    p.set("jamkit.search", study.search_mode().as_str());
    let create = jamkit_sim::create::CreateParams::new(16, 1e-3, 0, 0);
    p.set(
        "jamkit.tolerances",
        format!(
            "creation FIRE {:?} (final stage max_iter {}); shear relaxation {:?}; linear response {:?}",
            create.fire,
            crate::member::CREATE_MAX_ITER,
            jamkit_sim::shear::ShearParams::default().relax,
            jamkit_sim::response::ResponseParams::default()
        ),
    );
    p
}

/// Create the directory layout and write `study.toml` (or check that the directory holds
/// this study), and remove the stale temporaries of killed writers in it.
pub fn prepare(dir: &Path, study: &Study) -> Result<(), StudyError> {
    let mkdir = |d: PathBuf| {
        std::fs::create_dir_all(&d).map_err(|cause| jamkit_io::IoError::Write { path: d, cause })
    };
    mkdir(dir.to_owned())?;
    let spec = dir.join(STUDY_FILE);
    if spec.exists() {
        let old = Study::read(&spec).map_err(|e| {
            StudyError::Conflict(format!(
                "{} holds a study that cannot be read ({e}); use another directory",
                dir.display()
            ))
        })?;
        if old != *study {
            return Err(StudyError::Conflict(format!(
                "{} holds a different study ({}); use another directory",
                dir.display(),
                spec.display()
            )));
        }
    } else if dir.join(TABLES_DIR).exists() || dir.join(PARTS_DIR).exists() {
        return Err(StudyError::Conflict(format!(
            "{} holds study results but no {STUDY_FILE}; use another directory",
            dir.display()
        )));
    } else {
        // before the subdirectories, so that array tasks starting together agree
        write_atomic(&spec, study.to_toml().as_bytes())?;
    }
    for sub in [PACKINGS_DIR, PARTS_DIR, TABLES_DIR] {
        mkdir(dir.join(sub))?;
    }
    // temporaries of writers killed between writing and renaming (this machine's dead
    // processes, or older than an hour; see `jamkit_io::remove_stale_temps`)
    for d in [
        dir.to_owned(),
        dir.join(PACKINGS_DIR),
        dir.join(PARTS_DIR),
        dir.join(TABLES_DIR),
    ] {
        jamkit_io::remove_stale_temps(&d)?;
    }
    Ok(())
}

/// A member's study keys with P0 as bits.
type KeyBits = (u32, u64, u64, u64);

/// The members stored in complete table sets, each with the set's tag.
fn stored_members(dir: &Path) -> Result<Vec<(KeyBits, String)>, StudyError> {
    let mut out = Vec::new();
    for tag in table_tags(dir)? {
        let (rows, _) = read_table::<PackingRow>(table_path(dir, "packings", &tag))?;
        out.extend(rows.iter().map(|r| (row_key_bits(r), tag.clone())));
    }
    Ok(out)
}

fn write_parts(
    dir: &Path,
    name: &str,
    rows: &MemberRows,
    prov: &Provenance,
) -> Result<(), StudyError> {
    write_table(part_path(dir, name, "events"), &rows.events, prov)?;
    write_table(part_path(dir, name, "response"), &rows.response, prov)?;
    write_table(part_path(dir, name, "contacts"), &rows.contacts, prov)?;
    write_table(part_path(dir, name, "stress"), &rows.stress, prov)?;
    write_table(
        part_path(dir, name, "packings"),
        std::slice::from_ref(&rows.packing),
        prov,
    )?;
    Ok(())
}

fn read_parts(dir: &Path, name: &str) -> Result<MemberRows, StudyError> {
    let (mut packings, _) = read_table::<PackingRow>(part_path(dir, name, "packings"))?;
    let packing = match (packings.pop(), packings.is_empty()) {
        (Some(p), true) => p,
        _ => {
            return Err(StudyError::Conflict(format!(
                "{}: a member part must hold exactly one row",
                part_path(dir, name, "packings").display()
            )))
        }
    };
    Ok(MemberRows {
        packing,
        events: read_table::<EventRow>(part_path(dir, name, "events"))?.0,
        response: read_table::<ResponseRow>(part_path(dir, name, "response"))?.0,
        contacts: read_table::<ContactRow>(part_path(dir, name, "contacts"))?.0,
        stress: read_table::<StressRow>(part_path(dir, name, "stress"))?.0,
    })
}

fn remove_parts(dir: &Path, name: &str) -> Result<(), StudyError> {
    // packings first: without it the member no longer counts as stored in parts
    for table in TABLES.iter().rev() {
        let p = part_path(dir, name, table);
        match std::fs::remove_file(&p) {
            Ok(()) => {}
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(cause) => return Err(jamkit_io::IoError::Write { path: p, cause }.into()),
        }
    }
    Ok(())
}

/// Write the table set `tag` from the members' rows (in the given order).
fn write_set(
    dir: &Path,
    tag: &str,
    members: &[MemberRows],
    prov: &Provenance,
) -> Result<(), StudyError> {
    let ev: Vec<EventRow> = members
        .iter()
        .flat_map(|m| m.events.iter().cloned())
        .collect();
    let re: Vec<ResponseRow> = members
        .iter()
        .flat_map(|m| m.response.iter().cloned())
        .collect();
    let co: Vec<ContactRow> = members
        .iter()
        .flat_map(|m| m.contacts.iter().cloned())
        .collect();
    let st: Vec<StressRow> = members
        .iter()
        .flat_map(|m| m.stress.iter().cloned())
        .collect();
    let pa: Vec<PackingRow> = members.iter().map(|m| m.packing.clone()).collect();
    write_table(table_path(dir, "events", tag), &ev, prov)?;
    write_table(table_path(dir, "response", tag), &re, prov)?;
    write_table(table_path(dir, "contacts", tag), &co, prov)?;
    write_table(table_path(dir, "stress", tag), &st, prov)?;
    // last: its presence completes the set
    write_table(table_path(dir, "packings", tag), &pa, prov)?;
    Ok(())
}

/// Run task `opts.task` of `opts.tasks` of `study` in `dir` (see the module docs).
/// `progress(done, total)` is called after each member of this run.
pub fn run_task(
    dir: &Path,
    study: &Study,
    opts: RunOptions,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<RunSummary, StudyError> {
    study.validate()?;
    if opts.tasks == 0 {
        return Err(StudyError::Options(
            "the number of tasks must be at least 1".into(),
        ));
    }
    if opts.task >= opts.tasks {
        return Err(StudyError::Options(format!(
            "task {} must be below the number of tasks, {}",
            opts.task, opts.tasks
        )));
    }
    if opts.threads == Some(0) {
        return Err(StudyError::Options("threads must be at least 1".into()));
    }
    let t0 = Instant::now();
    prepare(dir, study)?;
    let tag = format!("t{:05}of{:05}", opts.task, opts.tasks);
    // leftovers of an interrupted assembly of this task's set (no `packings` file yet)
    if !table_path(dir, "packings", &tag).exists() {
        for table in TABLES {
            let p = table_path(dir, table, &tag);
            if p.exists() {
                std::fs::remove_file(&p)
                    .map_err(|cause| jamkit_io::IoError::Write { path: p, cause })?;
            }
        }
    }
    let all = study.members();
    let stored: HashSet<(u32, u64, u64, u64)> =
        stored_members(dir)?.into_iter().map(|(k, _)| k).collect();
    let mine: Vec<MemberKey> = all
        .iter()
        .enumerate()
        .filter(|(i, _)| i % opts.tasks == opts.task)
        .map(|(_, m)| *m)
        .collect();
    let in_set = |m: &MemberKey| stored.contains(&key_bits(study.seed, m));
    // parts of members already in a set (a kill between writing the set and removing them)
    for m in mine.iter().filter(|m| in_set(m)) {
        remove_parts(dir, &study.member_name(m))?;
    }
    let pending: Vec<MemberKey> = mine.iter().copied().filter(|m| !in_set(m)).collect();
    let todo: Vec<MemberKey> = pending
        .iter()
        .copied()
        .filter(|m| read_parts(dir, &study.member_name(m)).is_err())
        .collect();
    let prov = provenance(study);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(opts.threads.unwrap_or(0))
        .build()
        .map_err(|e| StudyError::Threads(e.to_string()))?;
    let finished = std::sync::atomic::AtomicUsize::new(0);
    let results: Vec<Result<(), (String, String)>> = pool.install(|| {
        todo.par_iter()
            .map(|m| {
                let name = study.member_name(m);
                let r = run_member(study, dir, m)
                    .and_then(|rows| write_parts(dir, &name, &rows, &prov));
                let k = finished.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
                progress(k, todo.len());
                r.map_err(|e| (name, e.to_string()))
            })
            .collect()
    });
    let failed: Vec<(String, String)> = results.into_iter().filter_map(Result::err).collect();
    let mut written = None;
    if failed.is_empty() && !pending.is_empty() {
        let rows: Vec<MemberRows> = pending
            .iter()
            .map(|m| read_parts(dir, &study.member_name(m)))
            .collect::<Result<_, _>>()?;
        let mut set_tag = tag.clone();
        let mut k = 1;
        while table_path(dir, "packings", &set_tag).exists() {
            k += 1;
            set_tag = format!("{tag}-{k}");
        }
        let mut set_prov = prov.clone();
        set_prov.set("jamkit.task", format!("{} of {}", opts.task, opts.tasks));
        set_prov.set("jamkit.members", rows.len().to_string());
        write_set(dir, &set_tag, &rows, &set_prov)?;
        for m in &pending {
            remove_parts(dir, &study.member_name(m))?;
        }
        written = Some(set_tag);
    }
    let done = stored.len() + if written.is_some() { pending.len() } else { 0 };
    Ok(RunSummary {
        mine: mine.len(),
        run: todo.len() - failed.len(),
        skipped: mine.len() - todo.len(),
        failed,
        written,
        done,
        total: all.len(),
        seconds: t0.elapsed().as_secs_f64(),
    })
}

/// What a study directory holds.
#[derive(Clone, Debug, PartialEq)]
pub struct Status {
    /// The study.
    pub study: Study,
    /// Members in complete table sets.
    pub done: usize,
    /// Members finished but not yet in a table set (their task has not finished).
    pub in_parts: Vec<String>,
    /// Members not finished at all.
    pub missing: Vec<String>,
}

impl Status {
    /// Whether every member is in the tables.
    pub fn complete(&self) -> bool {
        self.in_parts.is_empty() && self.missing.is_empty()
    }

    /// A sentence naming the members not in the tables (at most `max` names of each kind).
    pub fn describe_missing(&self, max: usize) -> String {
        let list = |v: &[String]| {
            let mut s = v.iter().take(max).cloned().collect::<Vec<_>>().join(", ");
            if v.len() > max {
                s.push_str(&format!(", … ({} more)", v.len() - max));
            }
            s
        };
        let total = self.done + self.in_parts.len() + self.missing.len();
        let mut parts = vec![format!(
            "{} of {total} members are in the tables",
            self.done
        )];
        if !self.missing.is_empty() {
            parts.push(format!(
                "{} not run yet: {}",
                self.missing.len(),
                list(&self.missing)
            ));
        }
        if !self.in_parts.is_empty() {
            parts.push(format!(
                "{} finished but not yet assembled (their task is unfinished): {}",
                self.in_parts.len(),
                list(&self.in_parts)
            ));
        }
        parts.join("; ")
    }
}

/// Read `dir/study.toml` and find which members are stored.
pub fn status(dir: &Path) -> Result<Status, StudyError> {
    let spec = dir.join(STUDY_FILE);
    if !spec.exists() {
        return Err(StudyError::Conflict(format!(
            "{} is not a study directory (no {STUDY_FILE})",
            dir.display()
        )));
    }
    let study = Study::read(&spec)?;
    let stored: HashSet<(u32, u64, u64, u64)> =
        stored_members(dir)?.into_iter().map(|(k, _)| k).collect();
    let (mut done, mut in_parts, mut missing) = (0, Vec::new(), Vec::new());
    for m in study.members() {
        if stored.contains(&key_bits(study.seed, &m)) {
            done += 1;
        } else if part_path(dir, &study.member_name(&m), "packings").exists() {
            in_parts.push(study.member_name(&m));
        } else {
            missing.push(study.member_name(&m));
        }
    }
    Ok(Status {
        study,
        done,
        in_parts,
        missing,
    })
}

/// Load a finished study: its definition and every table. Refuses an unfinished study,
/// naming the members missing, and tables holding members of another study.
pub fn load(dir: &Path) -> Result<(Study, StudyTables), StudyError> {
    let st = status(dir)?;
    if !st.complete() {
        return Err(StudyError::Conflict(format!(
            "{}: the study is unfinished: {}; run `jamkit study` on it again (with the same --tasks split for array jobs)",
            dir.display(),
            st.describe_missing(10)
        )));
    }
    let tables = read_study_tables(dir)?;
    let expected: HashSet<(u32, u64, u64, u64)> = st
        .study
        .members()
        .iter()
        .map(|m| key_bits(st.study.seed, m))
        .collect();
    if let Some(r) = tables
        .packings
        .iter()
        .find(|r| !expected.contains(&row_key_bits(*r)))
    {
        return Err(StudyError::Conflict(format!(
            "{}: the tables hold member N = {}, P0 = {:e}, seed {}, index {}, which is not in {STUDY_FILE}",
            dir.display(),
            r.n,
            r.p0,
            r.seed,
            r.index
        )));
    }
    Ok((st.study, tables))
}
