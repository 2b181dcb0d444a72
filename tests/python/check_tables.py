"""Read every table of a finished jamkit study with pyarrow and pandas and check it.

Usage: python check_tables.py STUDY_DIR JAMKIT_BINARY

Checks the column types against crates/io/TABLES.md, the provenance metadata, the row counts
against study.toml and the packing files, and a few values against the packing files and
`jamkit info --json`. Exits non-zero with a message on the first failure.
"""

import glob
import json
import os
import subprocess
import sys
import tomllib

import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

KEYS = {"n": pa.uint32(), "p0": pa.float64(), "seed": pa.uint64(), "index": pa.uint64()}
U32, U64, I64, F64, B, S = pa.uint32(), pa.uint64(), pa.int64(), pa.float64(), pa.bool_(), pa.string()
L32 = pa.list_(pa.uint32())
LS = pa.list_(pa.string())
COLUMNS = {
    "packings": dict(file=S, pressure=F64, phi=F64, z=F64, contacts=U32, rattlers=U32,
                     excess_contacts=I64, sigma_xx=F64, sigma_yy=F64, sigma_xy=F64, energy=F64,
                     enthalpy=F64, lxx=F64, lyx=F64, lyy=F64, iterations=U64, termination=S,
                     converged=B, res_force=F64, res_pressure=F64, res_shear=F64, res_tau=F64,
                     tolerance=F64, floor=F64, protocol=S, create_seconds=F64, g0=F64, g2=F64,
                     **{"lambda": F64}, q=F64, changes_found=U32, shear_stop=S, relaxations=U64,
                     shear_seconds=F64, problems=S, shear_boundaries=LS, shear_stops=LS,
                     shear_robust_relaxations=L32),
    "events": dict(event=U32, kind=S, gamma_before=F64, gamma_after=F64, dalpha_after=F64,
                   made_i=L32, made_j=L32, broken_i=L32, broken_j=L32, n_made=U32, n_broken=U32,
                   rattlers_joined=L32, rattlers_created=L32, contacts_after=U32,
                   rattlers_after=U32, sigma_xy_before=F64, sigma_xy_after=F64,
                   pressure_after=F64, energy_before=F64, energy_after=F64, g_lr_after=F64,
                   g_fd_after=F64, rigid=B, boundary=S),
    "response": dict(state=U32, gamma=F64, error=S, g=F64, g_stress=F64, bulk=F64,
                     pure_shear=F64, stable=B, gamma_bk=F64, bk_i=U32, bk_j=U32, gamma_mk=F64,
                     mk_i=U32, mk_j=U32, make_complete=B, lambda_min=F64, lambda_max_bound=F64,
                     residual=F64, network_contacts=U32, seconds=F64),
    "contacts": dict(i=U32, j=U32, contact=B, rattler=B, gap=F64, force=F64, u_par=F64,
                     u_perp=F64, gamma_pos=F64, gamma_neg=F64, lr_first=B, sim_first=B),
    "stress": dict(series=S, step=U32, phase=S, gamma=F64, dalpha=F64, sigma_xx=F64,
                   sigma_xy=F64, sigma_yy=F64, pressure=F64, tau=F64, area=F64, delta=F64,
                   energy=F64, contacts=U32, rattlers=U32, boundary=S),
}


def fail(msg):
    print(f"check_tables: FAILED: {msg}", file=sys.stderr)
    sys.exit(1)


def check(cond, msg):
    if not cond:
        fail(msg)


def load(study_dir, table):
    files = sorted(glob.glob(os.path.join(study_dir, "tables", f"{table}.*.parquet")))
    check(files, f"no {table} files")
    frames = []
    for f in files:
        t = pq.read_table(f)
        meta = {k.decode(): v.decode() for k, v in (t.schema.metadata or {}).items()}
        check(meta.get("jamkit.schema_version") == "4", f"{f}: schema version {meta.get('jamkit.schema_version')}")
        check(meta.get("jamkit.table") == table, f"{f}: table {meta.get('jamkit.table')}")
        for k in ("jamkit.version", "jamkit.commit", "jamkit.study", "jamkit.seed", "jamkit.schedule",
                  "jamkit.protocol", "jamkit.tolerances", "jamkit.task"):
            check(meta.get(k), f"{f}: provenance lacks {k}")
        for name, typ in {**KEYS, **COLUMNS[table]}.items():
            check(name in t.schema.names, f"{f}: missing column {name}")
            got = t.schema.field(name).type
            same = got == typ or (pa.types.is_list(got) and pa.types.is_list(typ) and got.value_type == typ.value_type)
            check(same, f"{f}: column {name} has type {got}, expected {typ}")
        frames.append(t.to_pandas())
    return pd.concat(frames, ignore_index=True), meta


def main():
    study_dir, jamkit = sys.argv[1], sys.argv[2]
    with open(os.path.join(study_dir, "study.toml"), "rb") as f:
        study = tomllib.load(f)
    ens = study.get("ensembles") or [(n, p) for n in study["n"] for p in study["pressure"]]
    members = len(ens) * study["count"]

    tables = {}
    for t in COLUMNS:
        tables[t], meta = load(study_dir, t)
    pk, ev, re, co, st = (tables[t] for t in ("packings", "events", "response", "contacts", "stress"))
    check(tomllib.loads(meta["jamkit.study"]) == study, "provenance study differs from study.toml")

    # row counts
    check(len(pk) == members, f"packings: {len(pk)} rows for {members} members")
    files = glob.glob(os.path.join(study_dir, "packings", "*.jamkit"))
    check(len(files) == members, f"{len(files)} packing files for {members} members")
    check(not pk.duplicated(["n", "p0", "seed", "index"]).any(), "a member appears twice")
    keys = ["n", "p0", "seed", "index"]
    boundaries = study.get("boundary", ["fixed-area"])
    boundaries = [boundaries] if isinstance(boundaries, str) else boundaries
    check(set(ev.boundary) <= set(boundaries), f"events: boundaries {set(ev.boundary)} not in the study's {boundaries}")
    ev = ev[ev.boundary == boundaries[0]]  # the primary boundary: summary and response rows
    per_member = ev.groupby(keys).size()
    for _, r in pk.iterrows():
        k = (r.n, r.p0, r.seed, r["index"])
        check(per_member.get(k, 0) == r.changes_found, f"{r.file}: {per_member.get(k, 0)} events, changes_found {r.changes_found}")
        if study.get("changes", 0) > 0:
            check(list(r.shear_boundaries) == boundaries, f"{r.file}: shear_boundaries {list(r.shear_boundaries)}, study {boundaries}")
            check(len(r.shear_stops) == len(boundaries) and r.shear_stops[0] == r.shear_stop, f"{r.file}: shear_stops {list(r.shear_stops)}, shear_stop {r.shear_stop}")
            check(len(r.shear_robust_relaxations) == len(boundaries), f"{r.file}: shear_robust_relaxations {list(r.shear_robust_relaxations)}, study {boundaries}")
    if study.get("response"):
        check((re.state == 0).sum() == members, "response: one state-0 row per member")
        check(len(re) == members + len(ev), f"response: {len(re)} rows for {members} members + {len(ev)} events")
        ok = re[re.state == 0].merge(pk, on=keys)
        good = ok[ok.error.isna()]
        nc = co[co.contact & ~co.rattler].groupby(keys).size()
        for _, r in good.iterrows():
            k = (r.n, r.p0, r.seed, r["index"])
            check(nc.get(k, 0) == r.contacts, f"{r.file}: {nc.get(k, 0)} network contact rows, N_c = {r.contacts}")
        check(((co.gap < 0) == co.contact).all(), "contacts: gap < 0 exactly for contacts")
        check((co.force[~co.contact] == 0).all() and (co.force[co.contact] > 0).all(), "contacts: forces")
        check((co.u_perp >= 0).all(), "contacts: u_perp >= 0")
    if study.get("changes", 0) > 0:
        fit = st[(st.series == "fit") & (st.boundary == boundaries[0])]
        starts = fit[fit.phase == "start"]
        check(len(starts) == members and (starts.gamma == 0).all(), "stress: one start row at γ = 0 per member")
    if study.get("steps", 0) > 0:
        check((st.series == "steps").sum() == members * (study["steps"] + 1), "stress: steps rows")

    # values against the packing files and `jamkit info --json`
    for _, r in pk.head(4).iterrows():
        path = os.path.join(study_dir, r.file)
        header = {}
        with open(path) as f:
            for line in f:
                if line.startswith("#"):
                    break
                if "=" in line:
                    a, b = line.split("=", 1)
                    header[a.strip()] = b.strip()
        check(int(header["n"]) == r.n and float(header["p0"]) == r.p0, f"{path}: n/p0 differ from the table")
        check(int(header["index"]) == r["index"] and int(header["seed"]) == r.seed, f"{path}: seed/index")
        check(float(header["lxx"]) == r.lxx and float(header["lyy"]) == r.lyy, f"{path}: box")
        check(int(header["iterations"]) == r.iterations and header["termination"] == r.termination, f"{path}: creation record")
        info = json.loads(subprocess.run([jamkit, "info", path, "--json"], check=True, capture_output=True, text=True).stdout)
        for col, key in (("phi", "phi"), ("pressure", "pressure"), ("z", "z"), ("energy", "energy"), ("sigma_xy", "sigma_xy")):
            a, b = float(r[col]), float(info[key])
            check(abs(a - b) <= 1e-12 * max(abs(a), abs(b), 1e-300), f"{path}: {col} {a} vs info {b}")
        check(int(info["contacts"]) == r.contacts and int(info["rattlers"]) == r.rattlers, f"{path}: contacts/rattlers vs info")

    print(f"check_tables: OK: {members} members; rows: packings {len(pk)}, events {len(ev)}, response {len(re)}, contacts {len(co)}, stress {len(st)}")


if __name__ == "__main__":
    main()
