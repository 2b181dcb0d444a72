//! One study member: its packing (created, or reused from its stored file), its shear run,
//! its linear responses, and the table rows they give.
//!
//! Every value in the rows comes from the stored packing file (the creation record in its
//! header, the observables recomputed from it) or from deterministic computations on it, so a
//! member run twice, in any thread, gives the same rows except for wall times.

use crate::spec::{MemberKey, Study};
use crate::StudyError;
use jamkit_core::{
    contacts, evaluate, rattler_analysis, NeighborList, Observables, Packing, PairPotential,
    Potential, Series,
};
use jamkit_io::tables::{ContactRow, EventRow, MemberRows, PackingRow, ResponseRow, StressRow};
use jamkit_io::{read_jamkit, write_jamkit, JamkitPacking, Metadata};
use jamkit_sim::create::{create, CreateParams};
use jamkit_sim::response::{first_root, linear_response, Response, ResponseParams};
use jamkit_sim::shear::{
    find_changes, shear_steps, ChangeEvent, Phase, SearchMode, ShearObserver, ShearParams,
    StepRecord, StopReason, StrainUnits,
};
use jamkit_sim::{Boundary, SimError};
use std::path::Path;
use std::time::Instant;

/// FIRE iteration budget of the final creation stage.
pub const CREATE_MAX_ITER: usize = 5_000_000;

/// Create the packing of member `m` and return it with its file contents.
pub fn create_packing(study: &Study, m: &MemberKey) -> Result<JamkitPacking, StudyError> {
    let mut params = CreateParams::new(m.n, m.p0, study.seed, m.index);
    params.fire.max_iter = CREATE_MAX_ITER;
    params.protocol = study.protocol();
    params.potential = study.potential;
    make_packing(&params, "study").map_err(|e| StudyError::Sim {
        stage: "creation",
        cause: e,
    })
}

/// Create one packing with `params` and its file record: the master seed and index, the
/// `created_by` line of `command` ([`crate::created_by`]) and the creation record
/// (iterations, termination, residuals, tolerance, floor, protocol, potential, wall time) in
/// the header. The one creation path of `jamkit create`, of studies and of the library.
pub fn make_packing(params: &CreateParams, command: &str) -> Result<JamkitPacking, SimError> {
    let t = Instant::now();
    let c = create(params)?;
    let extra = c.header_record(&params.protocol, t.elapsed().as_secs_f64());
    Ok(JamkitPacking {
        packing: c.packing,
        meta: Metadata {
            seed: Some(params.seed),
            index: Some(params.index),
            created_by: Some(crate::created_by(command)),
            extra,
        },
    })
}

/// The stored packing of member `m` under `dir/packings/`, created and written first if
/// missing. Returns the file as read back, so that a reused and a fresh packing are the same.
pub fn stored_packing(
    study: &Study,
    dir: &Path,
    m: &MemberKey,
) -> Result<JamkitPacking, StudyError> {
    let path = dir
        .join(crate::PACKINGS_DIR)
        .join(format!("{}.jamkit", study.member_name(m)));
    if !path.exists() {
        let jp = create_packing(study, m)?;
        write_jamkit(&path, &jp)?;
    }
    let jp = read_jamkit(&path)?;
    if jp.packing.n() != m.n || jp.packing.p0 != m.p0 || jp.meta.index != Some(m.index) {
        return Err(StudyError::Conflict(format!(
            "{} holds N = {}, P0 = {:e}, index {:?}, not the member's N = {}, P0 = {:e}, index {}",
            path.display(),
            jp.packing.n(),
            jp.packing.p0,
            jp.meta.index,
            m.n,
            m.p0,
            m.index
        )));
    }
    Ok(jp)
}

/// Collects the fit points of the first search, fixed steps, and post-change packings.
struct Collector {
    series: Series,
    stress: Vec<StressRow>,
    after: Vec<Packing>,
    key: (u32, f64, u64, u64),
    boundary: Boundary,
}

impl Collector {
    fn new(series: Series, key: (u32, f64, u64, u64), boundary: Boundary) -> Self {
        Self {
            series,
            stress: Vec::new(),
            after: Vec::new(),
            key,
            boundary,
        }
    }
}

impl ShearObserver for Collector {
    fn step(&mut self, s: &StepRecord) -> Result<(), SimError> {
        let keep = match s.phase {
            // before the first change: the states of the first search whose network is the
            // start's (what the G2/λ fit uses)
            Phase::Start | Phase::G0 | Phase::Step | Phase::Bisect | Phase::Predict => {
                self.series == Series::Fit && s.search == 0 && s.made == 0 && s.broken == 0
            }
            Phase::Fixed => self.series == Series::Steps,
            Phase::Modulus => false,
        } || (self.series == Series::Steps && s.phase == Phase::Start);
        if keep {
            let st = &s.state;
            self.stress.push(StressRow {
                n: self.key.0,
                p0: self.key.1,
                seed: self.key.2,
                index: self.key.3,
                series: self.series,
                step: self.stress.len() as u32,
                phase: s.phase,
                gamma: st.gamma,
                dalpha: st.dalpha,
                sigma_xx: st.stress[0],
                sigma_xy: st.stress[1],
                sigma_yy: st.stress[2],
                pressure: st.pressure,
                tau: st.tau,
                area: st.area,
                delta: st.delta,
                energy: st.energy,
                contacts: st.contacts as u32,
                rattlers: st.rattlers as u32,
                boundary: self.boundary,
            });
        }
        Ok(())
    }

    fn event(&mut self, _: &ChangeEvent, after: &Packing) -> Result<(), SimError> {
        self.after.push(after.clone());
        Ok(())
    }
}

fn pairs_split(v: &[(u32, u32)]) -> (Vec<u32>, Vec<u32>) {
    v.iter().map(|&(i, j)| (i, j)).unzip()
}

/// The response row of one state, and the response itself when it succeeded.
fn response_row(
    key: (u32, f64, u64, u64),
    state: u32,
    gamma: f64,
    p: &Packing,
    pot: Potential,
) -> (ResponseRow, Option<Response>) {
    let t = Instant::now();
    let r = linear_response(p, &pot, &ResponseParams::default());
    let seconds = t.elapsed().as_secs_f64();
    let mut row = ResponseRow {
        n: key.0,
        p0: key.1,
        seed: key.2,
        index: key.3,
        state,
        gamma,
        error: None,
        g: None,
        g_stress: None,
        bulk: None,
        pure_shear: None,
        stable: None,
        gamma_bk: None,
        bk_i: None,
        bk_j: None,
        gamma_mk: None,
        mk_i: None,
        mk_j: None,
        make_complete: None,
        lambda_min: None,
        lambda_max_bound: None,
        residual: None,
        network_contacts: None,
        seconds,
    };
    match r {
        Ok(r) => {
            row.g = Some(r.g);
            row.g_stress = Some(r.g_stress);
            row.bulk = Some(r.bulk);
            row.pure_shear = Some(r.pure_shear);
            row.stable = Some(r.stable);
            row.gamma_bk = r.first_break.map(|e| e.strain);
            row.bk_i = r.first_break.map(|e| e.pair[0]);
            row.bk_j = r.first_break.map(|e| e.pair[1]);
            row.gamma_mk = r.first_make.map(|e| e.strain);
            row.mk_i = r.first_make.map(|e| e.pair[0]);
            row.mk_j = r.first_make.map(|e| e.pair[1]);
            row.make_complete = Some(r.make_complete());
            row.lambda_min = Some(r.lambda_min);
            row.lambda_max_bound = Some(r.lambda_max_bound);
            row.residual = Some(r.residual);
            row.network_contacts = Some(r.network_contacts as u32);
            (row, Some(r))
        }
        Err(e) => {
            row.error = Some(e.to_string());
            (row, None)
        }
    }
}

/// The contact rows of the unstrained packing's response.
fn contact_rows(
    key: (u32, f64, u64, u64),
    p: &Packing,
    r: &Response,
    first_sim: Option<&EventRow>,
    pot: Potential,
) -> Vec<ContactRow> {
    let lr_first = r.first_change().map(|e| e.pair);
    let in_first = |i: u32, j: u32| {
        first_sim.is_some_and(|e| {
            let hit = |a: &[u32], b: &[u32]| {
                a.iter()
                    .zip(b)
                    .any(|(&x, &y)| (x, y) == (i, j) || (y, x) == (i, j))
            };
            hit(&e.made_i, &e.made_j) || hit(&e.broken_i, &e.broken_j)
        })
    };
    r.pairs
        .iter()
        .map(|q| {
            let d = p.radii[q.i as usize] + p.radii[q.j as usize];
            let rr = q.gap + d;
            let force = if q.contact {
                pot.eval(rr, d).1.abs()
            } else {
                0.0
            };
            // in the frame where r̂ = x̂, u = (u∥, u⊥); strain −γ moves the pair along −u
            let gamma_neg = first_root([rr, 0.0], [-q.u_par, -q.u_perp], d);
            ContactRow {
                n: key.0,
                p0: key.1,
                seed: key.2,
                index: key.3,
                i: q.i,
                j: q.j,
                contact: q.contact,
                rattler: q.rattler,
                gap: q.gap,
                force,
                u_par: q.u_par,
                u_perp: q.u_perp,
                gamma_pos: q.strain,
                gamma_neg,
                lr_first: lr_first == Some([q.i, q.j]) && !q.rattler,
                sim_first: in_first(q.i, q.j),
            }
        })
        .collect()
}

/// The creation part of the member's `packings` row, from its stored file.
pub(crate) fn packing_row(
    study: &Study,
    m: &MemberKey,
    jp: &JamkitPacking,
) -> Result<PackingRow, StudyError> {
    let pot = study.potential;
    let p = &jp.packing;
    let file = format!("{}/{}.jamkit", crate::PACKINGS_DIR, study.member_name(m));
    let rec = jamkit_sim::create::CreationRecord::from_header(&jp.meta.extra)
        .map_err(|e| StudyError::Conflict(format!("{file}: {e}")))?;
    if rec.potential != pot {
        return Err(StudyError::Conflict(format!(
            "{file} was made with the {} potential, but the study's is {}",
            rec.potential, pot
        )));
    }
    let mut nl = NeighborList::new(0.3);
    nl.build(p)
        .map_err(|e| StudyError::Conflict(format!("{file}: {e}")))?;
    let obs = Observables::from_evaluation(p, &evaluate(p, &nl, &pot));
    let ra = rattler_analysis(p.n(), &contacts(p, &nl));
    Ok(PackingRow {
        n: m.n as u32,
        p0: m.p0,
        seed: study.seed,
        index: m.index,
        file: file.clone(),
        pressure: obs.pressure,
        phi: obs.phi,
        z: ra.z(),
        contacts: ra.contacts as u32,
        rattlers: ra.n_rattlers as u32,
        excess_contacts: ra.excess_contacts(),
        sigma_xx: obs.stress[0],
        sigma_yy: obs.stress[2],
        sigma_xy: obs.stress[1],
        energy: obs.energy,
        enthalpy: obs.enthalpy,
        lxx: p.cell.lxx(),
        lyx: p.cell.lyx(),
        lyy: p.cell.lyy(),
        iterations: rec.iterations,
        converged: rec.converged(),
        res_force: rec.res_force,
        res_pressure: rec.res_pressure,
        res_shear: rec.res_shear,
        res_tau: rec.res_tau,
        tolerance: rec.tolerance,
        floor: rec.floor,
        create_seconds: rec.seconds,
        termination: rec.termination,
        protocol: rec.protocol,
        g0: None,
        g2: None,
        lambda: None,
        q: None,
        changes_found: 0,
        shear_stop: None,
        relaxations: 0,
        shear_seconds: None,
        problems: None,
        shear_boundaries: Vec::new(),
        shear_stops: Vec::new(),
        shear_robust_relaxations: Vec::new(),
    })
}

/// The `events` row of change `e` of a search in `mode` under `boundary`.
fn event_row(
    key: (u32, f64, u64, u64),
    e: &ChangeEvent,
    mode: SearchMode,
    boundary: Boundary,
) -> EventRow {
    let (made_i, made_j) = pairs_split(&e.change.made);
    let (broken_i, broken_j) = pairs_split(&e.change.broken);
    EventRow {
        n: key.0,
        p0: key.1,
        seed: key.2,
        index: key.3,
        event: e.index as u32,
        kind: e.change.kind,
        gamma_before: e.before.gamma,
        gamma_after: e.after.gamma,
        dalpha_after: e.after.dalpha,
        n_made: made_i.len() as u32,
        n_broken: broken_i.len() as u32,
        made_i,
        made_j,
        broken_i,
        broken_j,
        rattlers_joined: e.change.joined.clone(),
        rattlers_created: e.change.became_rattlers.clone(),
        contacts_after: e.after.contacts as u32,
        rattlers_after: e.after.rattlers as u32,
        sigma_xy_before: e.before.stress[1],
        sigma_xy_after: e.after.stress[1],
        pressure_after: e.after.pressure,
        energy_before: e.before.energy,
        energy_after: e.after.energy,
        g_lr_after: None,
        // the finite difference only: the event search's modulus is its linear response's
        g_fd_after: e.modulus_after.filter(|_| mode == SearchMode::Step),
        rigid: e.rigid,
        boundary,
    }
}

/// Run member `m` on its stored packing `jp` and return its rows. With several boundary
/// conditions the packing is sheared under each; the first (primary) one gives the shear
/// summary of the `packings` row and the post-change linear response.
pub fn run_on(study: &Study, m: &MemberKey, jp: &JamkitPacking) -> Result<MemberRows, StudyError> {
    let key = (m.n as u32, m.p0, study.seed, m.index);
    let mut packing = packing_row(study, m, jp)?;
    let p = &jp.packing;
    let mut events = Vec::new();
    let mut stress = Vec::new();
    let mut after = Vec::new();
    let mut problems: Vec<String> = Vec::new();
    if !packing.converged {
        problems.push(format!("creation: {}", packing.termination));
    }
    let t = Instant::now();
    let primary = study.boundary.first().copied().unwrap_or_default();
    // every search's stop by boundary, the primary first (filled in below)
    let mut secondary_stops: Vec<(Boundary, StopReason, usize)> = Vec::new();
    // the searches under the other boundary conditions: their events and stress rows only
    for &b in study.boundary.iter().skip(1).filter(|_| study.changes > 0) {
        let params = ShearParams {
            changes: study.changes,
            potential: study.potential,
            search: study.search_mode(),
            boundary: b,
            ..Default::default()
        };
        let mut obs = Collector::new(Series::Fit, key, b);
        let run = find_changes(p, &params, &mut obs).map_err(|e| StudyError::Sim {
            stage: "shear",
            cause: e,
        })?;
        if matches!(run.stop, StopReason::NotConverged) {
            problems.push(format!(
                "shear ({b}): stopped not converged after {} change(s)",
                run.events.len()
            ));
        }
        secondary_stops.push((b, run.stop, run.robust_relaxations));
        stress.extend(obs.stress);
        events.extend(
            run.events
                .iter()
                .map(|e| event_row(key, e, params.search, b)),
        );
    }
    let mut primary_events = Vec::new();
    if study.changes > 0 {
        let params = ShearParams {
            changes: study.changes,
            potential: study.potential,
            search: study.search_mode(),
            boundary: primary,
            ..Default::default()
        };
        let mut obs = Collector::new(Series::Fit, key, primary);
        let run = find_changes(p, &params, &mut obs).map_err(|e| StudyError::Sim {
            stage: "shear",
            cause: e,
        })?;
        packing.g0 = run.g0.is_finite().then_some(run.g0);
        packing.g2 = run.fit.map(|f| f.g2);
        packing.lambda = run.fit.map(|f| f.lambda);
        packing.q = run.fit.map(|f| f.q);
        packing.changes_found = run.events.len() as u32;
        packing.shear_stop = Some(run.stop);
        let primary_stop = (primary, run.stop, run.robust_relaxations);
        for (b, stop, robust) in std::iter::once(primary_stop).chain(secondary_stops) {
            packing.shear_boundaries.push(b);
            packing.shear_stops.push(stop);
            packing.shear_robust_relaxations.push(robust as u32);
        }
        packing.relaxations = run.relaxations as u64;
        if matches!(run.stop, StopReason::NotConverged) {
            problems.push(format!(
                "shear: stopped not converged after {} change(s)",
                run.events.len()
            ));
        }
        stress.extend(obs.stress);
        after = obs.after;
        primary_events.extend(
            run.events
                .iter()
                .map(|e| event_row(key, e, params.search, primary)),
        );
    }
    if study.steps > 0 {
        let mut params = ShearParams {
            potential: study.potential,
            boundary: primary,
            ..Default::default()
        };
        params.schedule.units = StrainUnits::Gamma;
        let mut obs = Collector::new(Series::Steps, key, primary);
        let run = shear_steps(p, study.to_strain, study.steps, &params, &mut obs).map_err(|e| {
            StudyError::Sim {
                stage: "fixed-strain steps",
                cause: e,
            }
        })?;
        if matches!(run.stop, StopReason::NotConverged) {
            problems.push("fixed-strain steps: stopped not converged".into());
        }
        stress.extend(obs.stress);
    }
    if study.changes > 0 || study.steps > 0 {
        packing.shear_seconds = Some(t.elapsed().as_secs_f64());
    }
    let mut response = Vec::new();
    let mut contact = Vec::new();
    if study.response {
        let (row, r) = response_row(key, 0, 0.0, p, study.potential);
        if let Some(e) = &row.error {
            problems.push(format!("linear response: {e}"));
        }
        if let Some(r) = r {
            contact = contact_rows(key, p, &r, primary_events.first(), study.potential);
        }
        response.push(row);
        for (k, (ev, q)) in primary_events.iter_mut().zip(&after).enumerate() {
            let (row, _) = response_row(key, k as u32 + 1, ev.gamma_after, q, study.potential);
            if let Some(e) = &row.error {
                problems.push(format!("linear response after change {}: {e}", k + 1));
            }
            ev.g_lr_after = row.g;
            response.push(row);
        }
    }
    packing.problems = (!problems.is_empty()).then(|| problems.join("; "));
    // primary first, as a single-boundary study always had them
    primary_events.extend(events);
    let events = primary_events;
    Ok(MemberRows {
        packing,
        events,
        response,
        contacts: contact,
        stress,
    })
}

/// Run member `m` of `study` with its packing stored under `dir` (created if missing).
pub fn run_member(study: &Study, dir: &Path, m: &MemberKey) -> Result<MemberRows, StudyError> {
    let jp = stored_packing(study, dir, m)?;
    run_on(study, m, &jp)
}
