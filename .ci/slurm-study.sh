#!/usr/bin/env bash
# A real single-node Slurm cluster on localhost (recipe: shared/design/slurm-local.md): a
# small study runs as a 4-task array job through examples/slurm/study.sh, and `jamkit report`
# on its directory must equal the single-process run's. The daemons this script starts are
# stopped by PID on every exit (trap). Needs root (apt-get). Usage: .ci/slurm-study.sh JAMKIT
set -euo pipefail
JAMKIT=$(realpath "$1")
ROOT=$(cd "$(dirname "$0")/.." && pwd)
T0=$(date +%s.%N)
if ! command -v slurmctld >/dev/null || ! command -v munged >/dev/null; then
  apt-get update -q >/dev/null
  DEBIAN_FRONTEND=noninteractive apt-get install -y -q --no-install-recommends slurm-wlm munge >/dev/null
fi
W=$(mktemp -d /tmp/jamkit-slurm.XXXXXX)
S=$W/slurm
mkdir -p "$S/state" "$S/spool" "$S/log"
export SLURM_CONF=$S/slurm.conf
MUNGE_PID=""
cleanup() {
  local rc=$?
  for f in "$S/slurmd.pid" "$S/slurmctld.pid"; do
    if [ -s "$f" ]; then kill -TERM "$(cat "$f")" 2>/dev/null || true; fi
  done
  if [ -n "$MUNGE_PID" ]; then
    sleep 1
    kill -TERM "$MUNGE_PID" 2>/dev/null || true
  fi
  if [ $rc -ne 0 ] && [ -d "$S/log" ]; then tail -n 20 "$S"/log/*.log >&2 || true; fi
  rm -rf "$W"
  exit $rc
}
trap cleanup EXIT

# munge: ours unless one is already running
[ -s /etc/munge/munge.key ] || { /usr/sbin/mungekey --create; chown munge:munge /etc/munge/munge.key; }
if ! munge -n 2>/dev/null | unmunge >/dev/null 2>&1; then
  install -d -o munge -g munge -m 0755 /run/munge
  runuser -u munge -- /usr/sbin/munged
  for _ in $(seq 50); do [ -s /run/munge/munged.pid ] && break; sleep 0.1; done
  MUNGE_PID=$(cat /run/munge/munged.pid)
  munge -n | unmunge >/dev/null
fi

cat > "$SLURM_CONF" <<CONF
ClusterName=jamkitci
SlurmctldHost=localhost
SlurmUser=root
AuthType=auth/munge
StateSaveLocation=$S/state
SlurmdSpoolDir=$S/spool
SlurmctldPidFile=$S/slurmctld.pid
SlurmdPidFile=$S/slurmd.pid
SlurmctldLogFile=$S/log/slurmctld.log
SlurmdLogFile=$S/log/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
MpiDefault=none
ReturnToService=2
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
MailProg=/bin/true
MinJobAge=4
SchedulerParameters=batch_sched_delay=0,sched_min_interval=0
NodeName=localhost CPUs=$(nproc) State=UNKNOWN
PartitionName=debug Nodes=ALL Default=YES MaxTime=INFINITE State=UP
CONF
slurmctld
slurmd
for _ in $(seq 100); do scontrol show node localhost 2>/dev/null | grep -q 'State=IDLE' && break; sleep 0.2; done
scontrol show node localhost | grep -q 'State=IDLE'

cat > "$W/study.toml" <<'TOML'
name = "slurm check"
seed = 5
n = [16]
pressure = [1e-2, 1e-3]
count = 4
changes = 2
response = true
TOML
"$JAMKIT" study "$W/study.toml" --out "$W/single" --threads 2 --quiet
T1=$(date +%s.%N)
mkdir -p "$W/job"
(cd "$W/job" && JAMKIT="$JAMKIT" timeout 120 sbatch --array=0-3 --wait --export=ALL \
  "$ROOT/examples/slurm/study.sh" "$W/study.toml" "$W/array" >/dev/null)
T2=$(date +%s.%N)
ls "$W/array/tables"/packings.t0000[0-3]of00004.parquet >/dev/null
"$JAMKIT" report "$W/array" >/dev/null
"$JAMKIT" report "$W/single" >/dev/null
diff "$W/single/report.md" "$W/array/report.md"
diff "$W/single/ensembles.csv" "$W/array/ensembles.csv"
echo "slurm: 4-task array job of $(ls "$W"/array/packings | wc -l) members: report equals the single-process run; sbatch --wait $(awk "BEGIN{printf \"%.1f\", $T2 - $T1}") s, whole check $(awk "BEGIN{printf \"%.1f\", $(date +%s.%N) - $T0}") s"
