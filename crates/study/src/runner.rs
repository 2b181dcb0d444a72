//! Running a task of a study in a directory, resuming what is stored, and assembling the
//! task's tables (layout in the crate docs).
//!
//! A task (I of C) owns members I, I + C, I + 2C, … of the study's member order. It skips the
//! members already stored (in any complete table set, or as parts), runs the others in
//! parallel, writing each member's parts as soon as it is done, and, once all its members are
//! stored, writes its table set `tables/{table}.t{I}of{C}.parquet` from the parts of the members
//! not yet in a set, then removes those parts. Sets of different tasks (or of different splits
//! of one study) hold disjoint members, so reading every set gives each member once.
//!
//! A task runs under its [`crate::lock`]: one process per task, tasks of one split side by
//! side, never two splits at once. Every table file and part it reads must record this study
//! (`jamkit.study` in its metadata, parsed and compared with the directory's `study.toml`)
//! and hold rows of its own set or member only; anything else is refused by name. A stored
//! member whose packing file is missing has it re-made from its seed (creation is
//! deterministic) and refused, unwritten, unless it reproduces the member's stored row bit
//! for bit (wall time aside).

use crate::member::{create_packing, packing_row, run_member};
use crate::spec::{MemberKey, Study};
use crate::{StudyError, PACKINGS_DIR, PARTS_DIR, STUDY_FILE};
use jamkit_io::tables::{
    read_table, table_path, table_tags, write_table, ContactRow, EventRow, MemberRows, PackingRow,
    Provenance, ResponseRow, StressRow, StudyTables, TableRow, TABLES, TABLES_DIR,
};
use jamkit_io::{format_jamkit, parse_jamkit, write_atomic, write_jamkit};
use rayon::prelude::*;
use std::collections::{HashMap, HashSet};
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
    /// Packing files of stored members found missing and re-made from their seeds (each
    /// checked against the member's stored row).
    pub remade: usize,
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

/// How each job of a task ended: `Err((member, reason))` for a failure.
type Outcomes = Vec<Result<(), (String, String)>>;

/// A member's study keys with P0 as bits.
type KeyBits = (u32, u64, u64, u64);

/// The metadata key holding the study a table file was written for (its TOML).
const KEY_STUDY: &str = "jamkit.study";

/// Refuse a table file whose metadata says it was written for another study than `study`
/// (the fingerprint `jamkit.study` of [`provenance`]), naming the file.
fn check_origin(study: &Study, path: &Path, prov: &Provenance) -> Result<(), StudyError> {
    let why = match prov.get(KEY_STUDY).map(toml::from_str::<Study>) {
        Some(Ok(s)) if s == *study => return Ok(()),
        Some(Ok(s)) => format!(
            "it holds results of another study (name {:?}, seed {}, {} members), not of the directory's {STUDY_FILE}",
            s.name,
            s.seed,
            s.member_count()
        ),
        Some(Err(_)) => format!("its `{KEY_STUDY}` metadata is not a readable study"),
        None => format!("it records no study (`{KEY_STUDY}` metadata)"),
    };
    Err(StudyError::Conflict(format!(
        "{}: {why}; move it out of the study directory",
        path.display()
    )))
}

/// Read a table file of `study` (refusing one of another study, by name).
fn read_checked<R: TableRow>(
    study: &Study,
    path: &Path,
) -> Result<(Vec<R>, Provenance), StudyError> {
    let (rows, prov) = read_table::<R>(path)?;
    check_origin(study, path, &prov)?;
    Ok((rows, prov))
}

/// The members stored in complete table sets: each one's `packings` row and set tag. Refuses
/// a set file of another study, a row of a member not in the study and a member stored twice,
/// naming the files.
fn stored_members(
    dir: &Path,
    study: &Study,
) -> Result<HashMap<KeyBits, (PackingRow, String)>, StudyError> {
    let members = member_keys(study);
    let mut out = HashMap::new();
    for tag in table_tags(dir)? {
        let (rows, _) = read_set_packings(dir, study, &tag, &members, &mut out)?;
        for r in rows {
            out.insert(row_key_bits(&r), (r, tag.clone()));
        }
    }
    Ok(out)
}

/// The keys of every member of `study`.
fn member_keys(study: &Study) -> HashSet<KeyBits> {
    study
        .members()
        .iter()
        .map(|m| key_bits(study.seed, m))
        .collect()
}

/// The `packings` file of set `tag`, checked: of `study`, every row a member of it (in
/// `members`) and none stored in an earlier set (in `seen`).
fn read_set_packings(
    dir: &Path,
    study: &Study,
    tag: &str,
    members: &HashSet<KeyBits>,
    seen: &mut HashMap<KeyBits, (PackingRow, String)>,
) -> Result<(Vec<PackingRow>, Provenance), StudyError> {
    let path = table_path(dir, "packings", tag);
    let (rows, prov) = read_checked::<PackingRow>(study, &path)?;
    for r in &rows {
        let k = row_key_bits(r);
        let which = format!(
            "member N = {}, P0 = {:e}, seed {}, index {}",
            r.n, r.p0, r.seed, r.index
        );
        if !members.contains(&k) {
            return Err(StudyError::Conflict(format!(
                "{}: holds {which}, which is not in {STUDY_FILE}; move it out of the study directory",
                path.display()
            )));
        }
        if let Some((_, other)) = seen.get(&k) {
            return Err(StudyError::Conflict(format!(
                "{}: {which} is also stored in {}",
                path.display(),
                table_path(dir, "packings", other).display()
            )));
        }
    }
    Ok((rows, prov))
}

/// Refuse a Parquet file in `parts/` that is not a part of a member of `study`, by name
/// (parts of members of other tasks of the study are fine).
fn check_part_names(dir: &Path, study: &Study) -> Result<(), StudyError> {
    let pdir = dir.join(PARTS_DIR);
    if !pdir.exists() {
        return Ok(());
    }
    let names: HashSet<String> = study
        .members()
        .iter()
        .map(|m| study.member_name(m))
        .collect();
    let err = |cause| jamkit_io::IoError::Read {
        path: pdir.clone(),
        cause,
    };
    for e in std::fs::read_dir(&pdir).map_err(err)? {
        let name = e.map_err(err)?.file_name().to_string_lossy().into_owned();
        // temporaries of writers (removed in `prepare` once their writer is gone)
        if name.starts_with('.') {
            continue;
        }
        let Some(stem) = name.strip_suffix(".parquet") else {
            continue;
        };
        let ours = stem
            .rsplit_once('.')
            .is_some_and(|(member, table)| TABLES.contains(&table) && names.contains(member));
        if !ours {
            return Err(StudyError::Conflict(format!(
                "{}: not a part of a member of the directory's {STUDY_FILE}; move it out of the study directory",
                pdir.join(&name).display()
            )));
        }
    }
    Ok(())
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

/// Refuse rows of `path` of a member not in `owners` (the member a part belongs to, or the
/// members of a table set), naming the file.
fn check_rows<R: TableRow>(
    path: &Path,
    rows: &[R],
    owners: &HashSet<KeyBits>,
) -> Result<(), StudyError> {
    match rows.iter().find(|r| !owners.contains(&row_key_bits(*r))) {
        None => Ok(()),
        Some(r) => {
            let k = r.key();
            Err(StudyError::Conflict(format!(
                "{}: holds rows of member N = {}, P0 = {:e}, seed {}, index {}, which is not in its set; move it out of the study directory",
                path.display(),
                k.0,
                k.1,
                k.2,
                k.3
            )))
        }
    }
}

/// Read the parts of member `m`, each file checked to be of `study` and of this member.
fn read_parts(dir: &Path, study: &Study, m: &MemberKey) -> Result<MemberRows, StudyError> {
    let name = study.member_name(m);
    let owner: HashSet<KeyBits> = [key_bits(study.seed, m)].into();
    let pp = part_path(dir, &name, "packings");
    let (mut packings, _) = read_checked::<PackingRow>(study, &pp)?;
    check_rows(&pp, &packings, &owner)?;
    let packing = match (packings.pop(), packings.is_empty()) {
        (Some(p), true) => p,
        _ => {
            return Err(StudyError::Conflict(format!(
                "{}: a member part must hold exactly one row",
                pp.display()
            )))
        }
    };
    fn part<R: TableRow>(
        dir: &Path,
        study: &Study,
        name: &str,
        table: &str,
        owner: &HashSet<KeyBits>,
    ) -> Result<Vec<R>, StudyError> {
        let path = part_path(dir, name, table);
        let (rows, _) = read_checked::<R>(study, &path)?;
        check_rows(&path, &rows, owner)?;
        Ok(rows)
    }
    Ok(MemberRows {
        packing,
        events: part(dir, study, &name, "events", &owner)?,
        response: part(dir, study, &name, "response", &owner)?,
        contacts: part(dir, study, &name, "contacts", &owner)?,
        stress: part(dir, study, &name, "stress", &owner)?,
    })
}

/// The file of member `m`'s packing.
fn packing_path(dir: &Path, study: &Study, m: &MemberKey) -> PathBuf {
    dir.join(PACKINGS_DIR)
        .join(format!("{}.jamkit", study.member_name(m)))
}

/// Re-make the missing packing file of stored member `m` from its seed: created again
/// (deterministic), its creation columns checked against the stored row `stored` (all but
/// the wall time), then written. A packing that differs is refused and not written.
fn remake_packing(
    dir: &Path,
    study: &Study,
    m: &MemberKey,
    stored: &PackingRow,
) -> Result<(), StudyError> {
    let path = packing_path(dir, study, m);
    let jp = create_packing(study, m)?;
    // the row as the file will be read back, which is what the stored row came from
    let name = path.display().to_string();
    let back = parse_jamkit(&format_jamkit(&jp)?, &name)?;
    let mut remade = packing_row(study, m, &back)?;
    // the shear columns and the wall time are not the packing's
    let mut want = stored.clone();
    want.create_seconds = remade.create_seconds;
    remade.g0 = stored.g0;
    remade.g2 = stored.g2;
    remade.lambda = stored.lambda;
    remade.q = stored.q;
    remade.changes_found = stored.changes_found;
    remade.shear_stop = stored.shear_stop;
    remade.relaxations = stored.relaxations;
    remade.shear_seconds = stored.shear_seconds;
    remade.problems = stored.problems.clone();
    remade.shear_boundaries = stored.shear_boundaries.clone();
    remade.shear_stops = stored.shear_stops.clone();
    remade.shear_robust_relaxations = stored.shear_robust_relaxations.clone();
    // as text: NaN equals NaN, and every f64 prints exactly
    if format!("{remade:?}") != format!("{want:?}") {
        let differs = [
            ("phi", stored.phi, remade.phi),
            ("energy", stored.energy, remade.energy),
            ("pressure", stored.pressure, remade.pressure),
            ("lyy", stored.lyy, remade.lyy),
        ]
        .into_iter()
        .find(|(_, a, b)| a.to_bits() != b.to_bits())
        .map_or_else(
            || "in its creation columns".to_owned(),
            |(c, a, b)| format!("({c} = {a:e} stored, {b:e} re-made)"),
        );
        return Err(StudyError::Conflict(format!(
            "{name} was missing and its re-creation from the member's seed differs from the stored rows {differs}; it was not written: the tables were made by another build or machine; restore the file, or remove the member's rows"
        )));
    }
    write_jamkit(&path, &jp)?;
    Ok(())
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
    std::fs::create_dir_all(dir).map_err(|cause| jamkit_io::IoError::Write {
        path: dir.to_owned(),
        cause,
    })?;
    // held until this task returns; a second process for it is refused (see `lock`)
    let _lock = crate::lock::lock_task(dir, opts.tasks, opts.task)?;
    jamkit_io::stop::stored("lock");
    prepare(dir, study)?;
    check_part_names(dir, study)?;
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
    let stored = stored_members(dir, study)?;
    let mine: Vec<MemberKey> = all
        .iter()
        .enumerate()
        .filter(|(i, _)| i % opts.tasks == opts.task)
        .map(|(_, m)| *m)
        .collect();
    let in_set = |m: &MemberKey| stored.get(&key_bits(study.seed, m)).map(|(r, _)| r);
    // parts of members already in a set (a kill between writing the set and removing them)
    for m in mine.iter().filter(|m| in_set(m).is_some()) {
        remove_parts(dir, &study.member_name(m))?;
    }
    let pending: Vec<MemberKey> = mine
        .iter()
        .copied()
        .filter(|m| in_set(m).is_none())
        .collect();
    // a member is in parts once its `packings` part exists (written last); its parts must
    // then be readable and this study's
    let mut in_parts: HashMap<KeyBits, PackingRow> = HashMap::new();
    for m in &pending {
        if part_path(dir, &study.member_name(m), "packings").exists() {
            let rows = read_parts(dir, study, m)?;
            in_parts.insert(key_bits(study.seed, m), rows.packing);
        }
    }
    let todo: Vec<MemberKey> = pending
        .iter()
        .copied()
        .filter(|m| !in_parts.contains_key(&key_bits(study.seed, m)))
        .collect();
    // stored members whose packing file is gone: re-made from their seeds
    let remake: Vec<(MemberKey, &PackingRow)> = mine
        .iter()
        .filter(|m| !packing_path(dir, study, m).exists())
        .filter_map(|m| {
            let k = key_bits(study.seed, m);
            in_set(m).or_else(|| in_parts.get(&k)).map(|r| (*m, r))
        })
        .collect();
    let prov = provenance(study);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(opts.threads.unwrap_or(0))
        .build()
        .map_err(|e| StudyError::Threads(e.to_string()))?;
    let finished = std::sync::atomic::AtomicUsize::new(0);
    let jobs = todo.len() + remake.len();
    let tick = || {
        let k = finished.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
        progress(k, jobs);
    };
    let (results, remade): (Outcomes, Outcomes) = pool.install(|| {
        let remade = remake
            .par_iter()
            .map(|(m, row)| {
                let r = remake_packing(dir, study, m, row);
                tick();
                r.map_err(|e| (study.member_name(m), e.to_string()))
            })
            .collect();
        let results = todo
            .par_iter()
            .map(|m| {
                let name = study.member_name(m);
                let r = run_member(study, dir, m)
                    .and_then(|rows| write_parts(dir, &name, &rows, &prov));
                if r.is_ok() {
                    jamkit_io::stop::stored("member");
                }
                tick();
                r.map_err(|e| (name, e.to_string()))
            })
            .collect();
        (results, remade)
    });
    let run = results.iter().filter(|r| r.is_ok()).count();
    let remade_ok = remade.iter().filter(|r| r.is_ok()).count();
    let failed: Vec<(String, String)> = remade
        .into_iter()
        .chain(results)
        .filter_map(Result::err)
        .collect();
    let mut written = None;
    if failed.is_empty() && !pending.is_empty() {
        let rows: Vec<MemberRows> = pending
            .iter()
            .map(|m| read_parts(dir, study, m))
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
        jamkit_io::stop::stored("set");
        for m in &pending {
            remove_parts(dir, &study.member_name(m))?;
        }
        written = Some(set_tag);
    }
    let done = stored.len() + if written.is_some() { pending.len() } else { 0 };
    Ok(RunSummary {
        mine: mine.len(),
        run,
        skipped: mine.len() - todo.len(),
        remade: remade_ok,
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

/// Read `dir/study.toml` and find which members are stored. Refuses table files and parts
/// of another study, naming them.
pub fn status(dir: &Path) -> Result<Status, StudyError> {
    let spec = dir.join(STUDY_FILE);
    if !spec.exists() {
        return Err(StudyError::Conflict(format!(
            "{} is not a study directory (no {STUDY_FILE})",
            dir.display()
        )));
    }
    let study = Study::read(&spec)?;
    check_part_names(dir, &study)?;
    let stored = stored_members(dir, &study)?;
    let (mut done, mut in_parts, mut missing) = (0, Vec::new(), Vec::new());
    for m in study.members() {
        let pp = part_path(dir, &study.member_name(&m), "packings");
        if stored.contains_key(&key_bits(study.seed, &m)) {
            done += 1;
        } else if pp.exists() {
            let (rows, _) = read_checked::<PackingRow>(&study, &pp)?;
            check_rows(&pp, &rows, &[key_bits(study.seed, &m)].into())?;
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

/// Every complete table set of study directory `dir`, checked against `study`: each file's
/// metadata must name this study, each `packings` row a member of it stored in no other set,
/// and each row of the other tables a member of its own set; a file that does not fit is
/// refused by name. Rows sorted by (N, P0, seed, index), each member's rows in stored order
/// (as [`jamkit_io::tables::read_study_tables`] returns them).
pub fn read_tables(dir: &Path, study: &Study) -> Result<StudyTables, StudyError> {
    let members = member_keys(study);
    let mut seen = HashMap::new();
    let mut out = StudyTables::default();
    for tag in table_tags(dir)? {
        let (packings, meta) = read_set_packings(dir, study, &tag, &members, &mut seen)?;
        let owners: HashSet<KeyBits> = packings.iter().map(row_key_bits).collect();
        fn rows<R: TableRow>(
            dir: &Path,
            study: &Study,
            table: &str,
            tag: &str,
            owners: &HashSet<KeyBits>,
        ) -> Result<Vec<R>, StudyError> {
            let path = table_path(dir, table, tag);
            let (rows, _) = read_checked::<R>(study, &path)?;
            check_rows(&path, &rows, owners)?;
            Ok(rows)
        }
        out.events
            .extend(rows::<EventRow>(dir, study, "events", &tag, &owners)?);
        out.response
            .extend(rows::<ResponseRow>(dir, study, "response", &tag, &owners)?);
        out.contacts
            .extend(rows::<ContactRow>(dir, study, "contacts", &tag, &owners)?);
        out.stress
            .extend(rows::<StressRow>(dir, study, "stress", &tag, &owners)?);
        for r in &packings {
            seen.insert(row_key_bits(r), (r.clone(), tag.clone()));
        }
        out.packings.extend(packings);
        out.sets.push((tag, meta));
    }
    jamkit_io::tables::sort_rows(&mut out.packings);
    jamkit_io::tables::sort_rows(&mut out.events);
    jamkit_io::tables::sort_rows(&mut out.response);
    jamkit_io::tables::sort_rows(&mut out.contacts);
    jamkit_io::tables::sort_rows(&mut out.stress);
    Ok(out)
}

/// Load a finished study: its definition and every table. Refuses an unfinished study,
/// naming the members missing, and any table file or part that does not belong to the study
/// (see [`read_tables`]), naming the file.
pub fn load(dir: &Path) -> Result<(Study, StudyTables), StudyError> {
    let st = status(dir)?;
    if !st.complete() {
        return Err(StudyError::Conflict(format!(
            "{}: the study is unfinished: {}; run `jamkit study` on it again (with the same --tasks split for array jobs)",
            dir.display(),
            st.describe_missing(10)
        )));
    }
    let tables = read_tables(dir, &st.study)?;
    Ok((st.study, tables))
}
