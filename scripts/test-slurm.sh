#!/usr/bin/env bash
# Starts a single-node Slurm cluster on this machine (Debian slurm-wlm + munge; slurmctld and
# slurmd on localhost with a generated slurm.conf, proctrack/linuxproc, task/none), submits the
# sharded index of a simulated survey as an array job plus its finishing job
# (scripts/slurm/submit-index.sh), waits, checks the index is byte-identical to a local run, and
# shuts the cluster down. Needs root (munge key, daemons) and the build in build/.
#   scripts/test-slurm.sh            (installs slurm-wlm and munge when missing)
#   IMAGES=600 SIZE_M=24 SHARDS=8 scripts/test-slurm.sh   a larger survey (default 24 images over
#                                    4 m, 4 shards); prints the wall times of the array job and of
#                                    local runs on one thread and on every CPU
set -euo pipefail
cd "$(dirname "$0")/.."
root=$(pwd)
bin=$root/build/src/underloc/cli/underloc
[ -x "$bin" ] || { echo "test-slurm: build first (scripts/build.sh)" >&2; exit 1; }
if ! command -v slurmctld > /dev/null || ! command -v munged > /dev/null; then
  DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends slurm-wlm munge > /dev/null
fi
work=$(mktemp -d /tmp/underloc-slurm.XXXXXX)
host=$(hostname -s)
cpus=$(nproc)
export SLURM_CONF=$work/slurm.conf
cleanup() {
  scontrol shutdown > /dev/null 2>&1 || true
  sleep 1
  [ -f "$work/munged.pid" ] && kill "$(cat "$work/munged.pid")" 2> /dev/null || true
  if [ "${KEEP:-0}" != 1 ]; then rm -rf "$work"; fi
}
trap cleanup EXIT

# munge: a fresh key and a daemon of our own (socket in the work folder).
mkdir -p "$work/munge"
dd if=/dev/urandom of="$work/munge/munge.key" bs=1024 count=1 status=none
chmod 400 "$work/munge/munge.key"
munged --force --key-file="$work/munge/munge.key" --socket="$work/munge/socket" \
  --pid-file="$work/munged.pid" --log-file="$work/munged.log" --seed-file="$work/munge/seed"

mkdir -p "$work/state" "$work/spool"
cat > "$SLURM_CONF" << CONF
ClusterName=underloc-test
SlurmctldHost=$host
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
AuthInfo=socket=$work/munge/socket
CredType=cred/munge
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
MpiDefault=none
ReturnToService=2
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
StateSaveLocation=$work/state
SlurmdSpoolDir=$work/spool
SlurmctldPidFile=$work/slurmctld.pid
SlurmdPidFile=$work/slurmd.pid
SlurmctldLogFile=$work/slurmctld.log
SlurmdLogFile=$work/slurmd.log
SlurmctldPort=16817
SlurmdPort=16818
NodeName=$host CPUs=$cpus State=UNKNOWN
PartitionName=test Nodes=$host Default=YES MaxTime=INFINITE State=UP
CONF
slurmctld -c
slurmd -c
for _ in $(seq 60); do
  sinfo -h -o %T 2> /dev/null | grep -qE "idle|mixed" && break
  sleep 1
done
sinfo -h -o "%P %T %N" | grep -qE "idle|mixed" || {
  echo "test-slurm: the node did not come up" >&2
  tail -20 "$work/slurmctld.log" "$work/slurmd.log" >&2
  exit 1
}

images=${IMAGES:-24}
size_m=${SIZE_M:-4}
shards=${SHARDS:-4}
"$bin" simulate --quiet --out "$work/sim" --seed 4 --preset easy --visits 1 --size-m "$size_m" \
  --images-per-visit "$images"
flags=(--vlad-clusters 16)
t0=$(date +%s.%N)
UNDERLOC=$bin SBATCH_OPTIONS="-o $work/slurm-%A_%a.out" \
  scripts/slurm/submit-index.sh "$shards" "$work/sim/visit_1" "$work/idx-slurm" "${flags[@]}" \
  > "$work/finish.jobid"
finish=$(cat "$work/finish.jobid")
for _ in $(seq 36000); do
  squeue -h -j "$finish" 2> /dev/null | grep -q . || break
  sleep 1
done
t1=$(date +%s.%N)
[ -f "$work/idx-slurm/index.json" ] || {
  echo "test-slurm: the finishing job did not produce index.json" >&2
  cat "$work"/slurm-*.out >&2 || true
  exit 1
}
"$bin" index --quiet --dataset "$work/sim/visit_1" --out "$work/idx-local" "${flags[@]}" --threads 1
t2=$(date +%s.%N)
"$bin" index --quiet --dataset "$work/sim/visit_1" --out "$work/idx-local-all" "${flags[@]}" \
  --threads "$cpus"
t3=$(date +%s.%N)
status=0
for f in index.json global.bin vocabulary.bin; do
  cmp -s "$work/idx-slurm/$f" "$work/idx-local/$f" || { echo "test-slurm: $f differs" >&2; status=1; }
done
diff -r "$work/idx-slurm/features" "$work/idx-local/features" > /dev/null ||
  { echo "test-slurm: feature files differ" >&2; status=1; }
[ "$(ls "$work/idx-slurm/shards" | wc -l)" = "$shards" ] ||
  { echo "test-slurm: not $shards shard reports" >&2; status=1; }
awk -v a="$t0" -v b="$t1" -v c="$t2" -v d="$t3" -v n="$cpus" -v s="$shards" -v i="$images" 'BEGIN {
  printf "test-slurm: %d images: %d-shard array job + finish %.1f s, local index %.1f s on 1 thread, %.1f s on %s threads\n", i, s, b - a, c - b, d - c, n }'
[ $status = 0 ] && echo "test-slurm: index byte-identical to the local run: PASS"
exit $status
