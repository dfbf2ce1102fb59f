#!/usr/bin/env bash
# CI: the Slurm job-array sample on a real one-node Slurm (22.05, Debian's slurm-wlm + munge), as
# root: installs and starts munged, slurmctld and slurmd if they are not running (they are left
# running), submits docs/cluster/slurm_push_campaign.sh as documented on
# docs/cluster/small_push_campaign.ron with 4 array tasks, merges the shards and checks that the
# merged cases.csv equals the unsharded run's but for wall_seconds.
#
#   bash .ci/slurm.sh target/release/passive-impedance
set -euo pipefail
fail() { echo "slurm.sh: $*" >&2; exit 1; }
[[ $# -eq 1 && -x $1 ]] || fail "usage: .ci/slurm.sh PATH/TO/passive-impedance (an executable)"
BIN=$(realpath "$1")
cd "$(dirname "$0")/.."
ROOT=$PWD
SAMPLE=$ROOT/docs/cluster/slurm_push_campaign.sh
SWEEP=$ROOT/docs/cluster/small_push_campaign.ron
NAME=small_push_campaign # the sweep's name
[[ $(id -u) -eq 0 ]] || fail "needs root (it installs and starts Slurm)"

# --- install -------------------------------------------------------------------------------
if ! command -v sbatch >/dev/null || ! command -v slurmd >/dev/null || ! command -v munged >/dev/null; then
    export DEBIAN_FRONTEND=noninteractive
    (apt-get install -y slurm-wlm munge >/dev/null 2>&1 ||
        { apt-get update >/dev/null 2>&1 && apt-get install -y slurm-wlm munge >/dev/null 2>&1; }) ||
        fail "could not install slurm-wlm and munge with apt-get"
fi

# --- munge ---------------------------------------------------------------------------------
mkdir -p /etc/munge /run/munge /var/lib/munge /var/log/munge
[[ -s /etc/munge/munge.key ]] || dd if=/dev/urandom bs=1 count=1024 of=/etc/munge/munge.key status=none
chown -R munge:munge /etc/munge /run/munge /var/lib/munge /var/log/munge
chmod 400 /etc/munge/munge.key
if ! munge -n 2>/dev/null | unmunge >/dev/null 2>&1; then
    su -s /bin/sh munge -c /usr/sbin/munged
    for _ in $(seq 20); do munge -n 2>/dev/null | unmunge >/dev/null 2>&1 && break; sleep 0.5; done
    munge -n | unmunge >/dev/null || fail "munged does not answer (see /var/log/munge/munged.log)"
fi

# --- slurm.conf for this host --------------------------------------------------------------
H=$(hostname -s)
NODE=$(slurmd -C | head -1) # this host's NodeName=H CPUs=... RealMemory=..., as slurmd sees it
[[ $NODE == "NodeName=$H "* ]] || fail "slurmd -C gave '$NODE', not a line for $H"
mkdir -p /etc/slurm /var/spool/slurmctld /var/spool/slurmd /var/log/slurm
CONF=/etc/slurm/slurm.conf
MARK="# written by .ci/slurm.sh"
NEW=$(
    cat <<EOF
$MARK: a one-node Slurm for testing the job-array sample
ClusterName=local
SlurmctldHost=$H(127.0.0.1)
AuthType=auth/munge
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
StateSaveLocation=/var/spool/slurmctld
SlurmdSpoolDir=/var/spool/slurmd
SlurmUser=root
SlurmctldPidFile=/run/slurmctld.pid
SlurmdPidFile=/run/slurmd.pid
SlurmctldLogFile=/var/log/slurm/slurmctld.log
SlurmdLogFile=/var/log/slurm/slurmd.log
ReturnToService=2
MailProg=/bin/true
$NODE NodeAddr=127.0.0.1 State=UNKNOWN
PartitionName=debug Nodes=$H Default=YES MaxTime=INFINITE State=UP
EOF
)
# a pid file names a live daemon of that name (not a stale file whose pid was reused)
running() { [[ -s $1 && $(cat "/proc/$(cat "$1")/comm" 2>/dev/null) == "$2" ]]; }
if [[ ! -f $CONF ]] || [[ $(cat "$CONF") != "$NEW" ]]; then
    [[ ! -f $CONF ]] || head -1 "$CONF" | grep -qF "$MARK" || fail "$CONF exists and is not ours: not replacing it"
    printf '%s\n' "$NEW" >"$CONF"
    for daemon in slurmd slurmctld; do # daemons of an older config of ours
        if running "/run/$daemon.pid" "$daemon"; then
            pid=$(cat "/run/$daemon.pid")
            kill "$pid"
            for _ in $(seq 50); do kill -0 "$pid" 2>/dev/null || break; sleep 0.2; done
        fi
    done
fi
running /run/slurmctld.pid slurmctld || /usr/sbin/slurmctld
running /run/slurmd.pid slurmd || /usr/sbin/slurmd

# --- wait for the node ---------------------------------------------------------------------
state=""
for i in $(seq 60); do
    state=$(sinfo -h -N -n "$H" -o %T 2>/dev/null || true)
    [[ $state == idle ]] && break
    # a node left down or drained by an earlier run is put back once
    if [[ $i -eq 5 && $state =~ ^(down|drain) ]]; then scontrol update nodename="$H" state=resume 2>/dev/null || true; fi
    sleep 1
done
[[ $state == idle ]] || fail "node $H not idle after 60 s (state '${state:-none}'); see /var/log/slurm/slurmctld.log and slurmd.log"

# --- the sample, as documented, with 4 array tasks -----------------------------------------
T=$(mktemp -d /tmp/slurm-ci.XXXXXX)
cd "$T"
export PASSIVE_IMPEDANCE=$BIN
JOB=$(sbatch --parsable --array=0-3 "$SAMPLE" "$SWEEP")
JOB=${JOB%%;*}
echo "slurm.sh: job array $JOB submitted in $T"
logs() {
    for f in "$T"/*.out; do [[ -e $f ]] && { echo "--- $f"; cat "$f"; }; done
    echo "--- /var/log/slurm/slurmd.log (last lines)"
    tail -n 20 /var/log/slurm/slurmd.log 2>/dev/null || true
}
for _ in $(seq 600); do
    [[ -z $(squeue -h -j "$JOB" 2>/dev/null || true) ]] && break
    sleep 1
done
[[ -z $(squeue -h -j "$JOB" 2>/dev/null || true) ]] || { scancel "$JOB" || true; logs; fail "job $JOB not done after 10 minutes"; }
# the tasks' states (kept by slurmctld for MinJobAge, 300 s) and their output
bad=$(scontrol -o show job "$JOB" 2>/dev/null | grep -o 'JobState=[A-Z_]*' | grep -vx 'JobState=COMPLETED' |
    sort | uniq -c | sed 's/JobState=//' | xargs || true)
dirs=() missing=""
for i in 0 1 2 3; do
    [[ -f shards/$i/$NAME/cases.csv ]] || missing+=" $i"
    dirs+=("shards/$i/$NAME")
done
[[ -z $bad && -z $missing ]] ||
    { logs; fail "job array $JOB failed: tasks not COMPLETED: ${bad:-none}; shards without cases.csv:${missing:- none} (kept in $T)"; }

# --- merge, the unsharded run, and the comparison ------------------------------------------
"$BIN" sweep merge "${dirs[@]}" --out merged >merge.log 2>&1 || { cat merge.log; fail "sweep merge failed"; }
"$BIN" sweep "$SWEEP" --out single >single.log 2>&1 || { cat single.log; fail "the unsharded sweep failed"; }
python3 - merged/$NAME/cases.csv single/$NAME/cases.csv <<'EOF' || fail "the merged cases.csv differs from the unsharded run's (kept in $T)"
import csv, sys
def rows(path):
    with open(path, newline="") as f:
        table = list(csv.reader(f))
    if not table or "wall_seconds" not in table[0]:
        sys.exit(f"{path}: no wall_seconds column in the header")
    w = table[0].index("wall_seconds")
    return [r[:w] + r[w + 1:] for r in table]
merged, single = rows(sys.argv[1]), rows(sys.argv[2])
if len(merged) != len(single):
    sys.exit(f"{len(merged) - 1} rows merged, {len(single) - 1} unsharded")
for n, (a, b) in enumerate(zip(merged, single)):
    if a != b:
        sys.exit(f"line {n + 1} differs:\n  merged:    {a}\n  unsharded: {b}")
print(f"slurm.sh: 4 shards merged equal the unsharded run in all {len(single) - 1} rows (wall_seconds aside)")
EOF
cd /
rm -rf "$T"
