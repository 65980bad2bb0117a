#!/usr/bin/env bash
# `vkt sweep` on a real Slurm: a single-node cluster set up here from Debian's packages (slurmctld, slurmd,
# slurm-client, munge), the smoke profile swept through it in a temporary copy of the repository, and what only
# a scheduler exercises (slurm/README.md, "Tested on a real scheduler"). Opt-in: `make test-slurm`, never
# `make test`. Needs root (or sudo) for the packages and the daemons, and 2 cores and a few GB of memory.
#
#   bash slurm/test-slurm.sh                      # every phase: sweep, timelimit, scancel
#   bash slurm/test-slurm.sh --phases sweep       # only the smoke sweep
#   bash slurm/test-slurm.sh --keep               # keep the work folder (copies, logs) and Slurm's state
#   bash slurm/test-slurm.sh --phases timelimit,scancel --from WORK/smoke   # reuse a kept sweep's recordings
#
# Phases, each in a copy of the working tree's files that git tracks or would track (not the ignored ones):
#   sweep      `vkt profile smoke`, `vkt sweep` of every stage, wait for the queue: every task COMPLETED, every
#              array queued with afterok on the arrays it reads and started after they ended, every table of
#              the report written, `dvc commit -f`, then `dvc status` up to date.
#   timelimit  the sweep's recordings and one pretraining run made long (the smoke profile cut down to it and
#              its policy), swept; once it has written its first checkpoint its time limit is cut to end 95 s
#              later: Slurm signals it (USR2, 90 s before the limit), submitit requeues it, the limit goes back
#              to an hour and it resumes from its checkpoint; its final weights are compared tensor by tensor
#              with the same run swept without a limit (bit-equal on CPU).
#   scancel    the same run, its head and its evaluation swept; the running pretrain task is cancelled
#              (`scancel`), the arrays after it can never start, they are cancelled and the three stages
#              submitted again: the run resumes from its checkpoint, to the reference's weights, and the
#              head is fitted and evaluated.
# The output is `name: value` lines (tasks, seconds, each check); the exit status is 0 only if every check
# passed. The daemons are stopped on exit, whatever happened; the work folder and Slurm's state are removed
# after a success (kept after a failure, or with --keep).
set -euo pipefail

ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
VENV=${VENV:-$ROOT/.venv}
PY=$VENV/bin/python
PHASES=sweep,timelimit,scancel
KEEP=0
WORK=
FROM=
STATE=${VKT_SLURM_STATE:-/tmp/vkt-slurm-state}  # Slurm's config, spool and daemon logs (one cluster at a time)
PORT=${VKT_SLURM_PORT:-16817}  # slurmctld; slurmd on the next one (not Slurm's 6817, to leave a real one alone)
DEADLINE=${VKT_SLURM_DEADLINE:-5400}  # seconds any one wait for the queue may last

usage() { sed -n '2,26p' "$0" | sed 's/^# \{0,1\}//'; }
while (($#)); do
    case $1 in
        --phases) PHASES=$2; shift 2 ;;
        --keep) KEEP=1; shift ;;
        --work) WORK=$2; shift 2 ;;  # an empty or new folder, kept afterwards
        --from) FROM=$(cd "$2" && pwd); shift 2 ;;
        -h | --help) usage; exit 0 ;;
        *) echo "test-slurm: unknown argument $1" >&2; usage >&2; exit 2 ;;
    esac
done
for phase in ${PHASES//,/ }; do
    case $phase in sweep | timelimit | scancel) ;; *) echo "test-slurm: no phase $phase" >&2; exit 2 ;; esac
done
wants() { [[ ",$PHASES," == *",$1,"* ]]; }
if wants sweep; then
    FROM=
elif [ -z "$FROM" ] || [ ! -d "$FROM/data" ]; then
    echo "test-slurm: timelimit and scancel use the recordings of the sweep phase: add sweep, or --from DIR" >&2
    exit 2
fi
[ -x "$PY" ] || { echo "test-slurm: no $PY (make setup)" >&2; exit 2; }
if [ -e "$STATE" ] && ! grep -qs '^# written by slurm/test-slurm.sh' "$STATE/slurm.conf" && [ -n "$(ls -A "$STATE")" ]
then
    echo "test-slurm: $STATE (VKT_SLURM_STATE) is not a state folder of this script: not touching it" >&2
    exit 2
fi
SUDO=
if [ "$(id -u)" != 0 ]; then SUDO=sudo; fi

say() { printf '%s test-slurm: %s\n' "$(date +%T)" "$*" >&2; }
REPORTED=0
result() { [ "$1" != ok ] || REPORTED=1; printf '%s: %s\n' "$1" "$2"; }
FAILED=0
check() {  # check NAME COMMAND...: a result line `NAME: ok` or `NAME: FAILED`
    local name=$1
    shift
    if "$@"; then result "$name" ok; else result "$name" FAILED; FAILED=1; fi
}
die() { say "error: $*"; result ok false; exit 1; }

# --- the cluster --------------------------------------------------------------------------------------------
install_packages() {
    local missing=() p
    for p in munge slurmctld slurmd slurm-client; do
        dpkg-query -W -f='${Status}\n' "$p" 2>/dev/null | grep -q 'ok installed' || missing+=("$p")
    done
    if ((${#missing[@]})); then
        say "installing ${missing[*]}"
        $SUDO apt-get update -qq
        $SUDO env DEBIAN_FRONTEND=noninteractive \
            apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
    fi
    [ -s /etc/munge/munge.key ] || $SUDO runuser -u munge -- /usr/sbin/mungekey --create
}

MUNGED_STARTED=0
start_munge() {
    if munge -n </dev/null 2>/dev/null | unmunge >/dev/null 2>&1; then return; fi  # a munged is serving
    $SUDO install -d -o munge -g munge -m 0755 /run/munge
    $SUDO runuser -u munge -- /usr/sbin/munged
    MUNGED_STARTED=1
    for _ in $(seq 20); do
        munge -n </dev/null 2>/dev/null | unmunge >/dev/null 2>&1 && return
        sleep 0.5
    done
    die "munged does not answer (see /var/log/munge/munged.log)"
}

stop_pid_file() {  # stop_pid_file FILE NAME: the daemon NAME whose pid FILE holds; wait until it is gone
    local file=$1 name=$2 pid
    [ -s "$file" ] || return 0
    pid=$(cat "$file")
    # a pid file left by a killed run may name a process that is no longer that daemon
    if [ "$(ps -o comm= -p "$pid" 2>/dev/null)" = "$name" ] && $SUDO kill "$pid" 2>/dev/null; then
        for _ in $(seq 50); do $SUDO kill -0 "$pid" 2>/dev/null || break; sleep 0.2; done
    fi
    $SUDO rm -f "$file"
}

write_config() {
    local host node
    host=$(hostname -s)
    # the node as slurmd sees it (CPUs, sockets, cores, threads, memory), reached on the loopback address
    node=$(slurmd -C | head -n 1)
    [[ $node == NodeName=* ]] || die "slurmd -C printed no node line: $node"
    node=${node#NodeName=* }
    $SUDO mkdir -p "$STATE/ctld" "$STATE/slurmd" "$STATE/log"
    $SUDO tee "$STATE/slurm.conf" >/dev/null <<EOF
# written by slurm/test-slurm.sh: one node, daemons as root, no cgroups, no accounting database
ClusterName=vkt
SlurmctldHost=$host(127.0.0.1)
SlurmctldPort=$PORT
SlurmdPort=$((PORT + 1))
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
StateSaveLocation=$STATE/ctld
SlurmdSpoolDir=$STATE/slurmd
SlurmctldPidFile=$STATE/slurmctld.pid
SlurmdPidFile=$STATE/slurmd.pid
SlurmctldLogFile=$STATE/log/slurmctld.log
SlurmdLogFile=$STATE/log/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
MpiDefault=none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/filetxt
JobCompLoc=$STATE/log/jobcomp.log
# finished jobs stay in scontrol show job (no sacct without a database) until the cluster is stopped
MinJobAge=86400
ReturnToService=2
SchedulerType=sched/backfill
# a requeued task may start 120 s after its requeue (Slurm's BeginTime); look for it every 10 s, not 60
SchedulerParameters=sched_interval=10
KillWait=30
# a requeued task appends to its logs, so the log of every leg is kept
JobFileAppend=1
NodeName=$host NodeAddr=127.0.0.1 $node State=UNKNOWN
PartitionName=vkt Nodes=$host Default=YES MaxTime=INFINITE State=UP
EOF
}

start_slurm() {
    export SLURM_CONF=$STATE/slurm.conf
    stop_slurm  # daemons a killed run of this script left behind (their pid files are ours)
    $SUDO rm -rf "$STATE"
    write_config
    $SUDO env SLURM_CONF="$SLURM_CONF" slurmctld
    $SUDO env SLURM_CONF="$SLURM_CONF" slurmd
    local state=''
    for _ in $(seq 60); do
        state=$(sinfo -h -N -o %t 2>/dev/null || true)
        [ "$state" = idle ] && break
        sleep 1
    done
    [ "$state" = idle ] || die "the node is not idle after 60 s (sinfo: ${state:-no answer}; logs in $STATE/log)"
    say "cluster up: $(sinfo -h -o '%P %D node(s), %c CPUs, %m MB, %t') (config $SLURM_CONF)"
}

stop_slurm() {
    [ -f "$STATE/slurm.conf" ] || return 0
    if [ -s "$STATE/slurmctld.pid" ] && scontrol ping >/dev/null 2>&1; then
        scancel --user "$(id -un)" 2>/dev/null || true
        for _ in $(seq 60); do  # until every job step is gone (slurmstepd outlives slurmd)
            [ -z "$(squeue -h -o %i 2>/dev/null)" ] && break
            sleep 1
        done
    fi
    stop_pid_file "$STATE/slurmd.pid" slurmd
    stop_pid_file "$STATE/slurmctld.pid" slurmctld
}

cleanup() {
    local status=$?
    set +e
    ((status == 0 || REPORTED)) || result ok false
    stop_slurm
    if ((MUNGED_STARTED)); then stop_pid_file /run/munge/munged.pid munged; fi
    if ((status == 0 && KEEP == 0)); then
        if ((WORK_MADE)); then rm -rf "$WORK"; fi  # a --work folder is the caller's
        $SUDO rm -rf "$STATE"
    elif [ -n "$WORK" ] && ! rmdir "$WORK" 2>/dev/null; then  # an empty one goes
        say "work folder kept: $WORK (Slurm's config, state and logs: $STATE)"
    fi
    exit "$status"
}

# --- the repository copies ----------------------------------------------------------------------------------
copy_repo() {  # copy_repo DEST: the working tree's files that git tracks or would (not the ignored ones: no
    local dest=$1  # .venv, data, runs), as they are now, in a fresh git repository
    mkdir -p "$dest"
    (
        cd "$ROOT"
        git ls-files -z --cached --others --exclude-standard |
            while IFS= read -r -d '' f; do [ -f "$f" ] && printf '%s\0' "$f"; done |  # not the deleted ones
            tar --null -T - -cf -
    ) | tar -xf - -C "$dest"
    git -C "$dest" init -q
}

in_copy() {  # in_copy DIR COMMAND...: run it there, with the copy's own packages before the venv's
    local dir=$1 paths
    shift
    paths=$(printf '%s:' "$dir"/packages/*/src)
    (cd "$dir" && PYTHONPATH="${paths%:}" "$@")
}

cluster_profile() {  # cluster_profile FILE LOGS [FIELD: VALUE lines...]: a profile of this one-node cluster
    local file=$1 logs=$2
    shift 2
    {
        echo "cluster: slurm"
        echo "partition: vkt"
        echo "gpus_per_node: 0"
        echo "cpus_per_task: 1        # two tasks at once on the 2 cores"
        echo "mem_gb: 2               # not a consumable here (CR_Core)"
        echo "array_parallelism: 2"
        echo "log_folder: $logs/%j"
        printf '%s\n' "$@"
    } >"$file"
}

JOBS=()
SUBMITTED=
sweep() {  # sweep COPY OUT ARGS...: `vkt sweep ARGS`, its lines in OUT; JOBS: the array ids it queued
    local copy=$1 out=$2
    shift 2
    in_copy "$copy" "$VENV/bin/vkt" sweep "$@" >"$out" 2>"$out.err" || { cat "$out" "$out.err" >&2; return 1; }
    sed 's/^/  /' "$out" >&2
    mapfile -t JOBS < <(sed -n 's/.* -> job \([0-9]*\)$/\1/p' "$out")
    ((${#JOBS[@]})) || { say "vkt sweep queued nothing"; return 1; }
    SUBMITTED=$(IFS=,; echo "${JOBS[*]}")
}

sweep_tasks() {  # the tasks of a sweep, from its lines ("13 tasks, at most 2 at once", "1 task:")
    awk '/ -> job /{for (i = 2; i < NF; i++) if ($(i + 1) ~ /^tasks?[,:]/) {n += $i; break}} END {print n + 0}' "$1"
}
queued() { squeue -h -r -j "$1" -o "%i %t %r" 2>/dev/null || true; }  # the tasks of these arrays still queued

wait_queue() {  # wait_queue IDS: 0 once they left the queue, 3 if the rest can never start, 4 past DEADLINE
    local ids=$1 start=$SECONDS rest last='' line stuck=0
    while :; do
        rest=$(queued "$ids")
        [ -z "$rest" ] && return 0
        # nothing runs, nothing waits for anything but arrays, and an array waits for one that failed: three
        # polls in a row (a dependency just satisfied is still "Dependency" until the next scheduling pass)
        if ! grep -qv ' PD Dependency' <<<"$rest" && grep -q 'DependencyNeverSatisfied' <<<"$rest"; then
            stuck=$((stuck + 1))
            ((stuck < 3)) || return 3
        else
            stuck=0
        fi
        line="$(grep -c ' R ' <<<"$rest" || true) running, $(grep -c ' PD ' <<<"$rest" || true) pending"
        if grep -q 'DependencyNeverSatisfied' <<<"$rest"; then line+=", some never to start"; fi
        [ "$line" != "$last" ] && say "queue: $line ($((SECONDS - start)) s)" && last=$line
        ((SECONDS - start < DEADLINE)) || return 4
        sleep 5
    done
}

# Checks in Python: the states, times and dependencies Slurm reports, the tables, the weights.
CHECK=
write_checks() {
    CHECK=$WORK/checks.py
    cat >"$CHECK" <<'PYTHON'
"""Checks of slurm/test-slurm.sh: python checks.py COMMAND ARGS (exit status 0: passed)."""

import re
import subprocess
import sys
from datetime import datetime
from pathlib import Path


def tasks(ids: str) -> list[dict]:
    """Every task of these arrays (comma-separated ids), finished or not: id, array id, state, start, end,
    restarts (MinJobAge keeps finished jobs in slurmctld's memory; there is no sacct without a database)."""
    out = subprocess.run(["scontrol", "-o", "show", "job"], capture_output=True, text=True, check=True).stdout
    found, wanted = [], set(ids.split(","))
    for line in out.splitlines():
        fields = dict(re.findall(r"(\w+)=(\S*)", line))
        if fields.get("ArrayJobId", fields["JobId"]) not in wanted:
            continue
        found.append(
            {
                "id": fields["JobId"],
                "array": fields.get("ArrayJobId", fields["JobId"]),
                "task": fields.get("ArrayTaskId"),
                "name": fields["JobName"],
                "state": fields["JobState"],
                "start": fields["StartTime"],
                "end": fields["EndTime"],
                "restarts": int(fields.get("Restarts", 0)),
                "dependency": fields.get("Dependency", ""),
            }
        )
    return found


def sweep_lines(path: str) -> dict[str, tuple[list[str], list[str]]]:
    """array id -> (its tasks, the tasks it waits for), DVC's names, from `vkt sweep`'s lines."""
    arrays = {}
    for line in Path(path).read_text().splitlines():
        if match := re.match(r"\w+ .*? \[([^]]+)\](?:; after (.+?))? -> job (\d+)$", line):
            arrays[match.group(3)] = (match.group(1).split(", "), match.group(2).split(", ") if match.group(2) else [])
    return arrays


def when(value: str) -> datetime:
    return datetime.fromisoformat(value)


def completed(out: str, expected: str) -> int:
    """Every task of the arrays of a sweep COMPLETED, as many as expected (an int, or '-' for any)."""
    arrays = sweep_lines(out)
    found = tasks(",".join(arrays))
    bad = [f"{t['id']} ({t['name']}) {t['state']}" for t in found if t["state"] != "COMPLETED"]
    print(f"{len(found)} tasks in {len(arrays)} arrays, {len(found) - len(bad)} COMPLETED", file=sys.stderr)
    for line in bad:
        print(f"  not completed: {line}", file=sys.stderr)
    return int(bad != [] or (expected != "-" and len(found) != int(expected)))


def ordered(out: str) -> int:
    """Every task started at or after each task it waits for ended, and each array was queued with afterok on
    exactly those tasks (the dependencies recorded at submission): an array's id where it waits for all of that
    array's tasks, else each task's <array id>_<index>."""
    arrays = sweep_lines(out)
    every = tasks(",".join(arrays))
    where = {name: (job, i) for job, (names, _) in arrays.items() for i, name in enumerate(names)}
    slurm = {(t["array"], int(t["task"]) if t["task"] is not None else 0): t for t in every}
    failures = 0
    for job, (names, after) in arrays.items():
        start = min(when(slurm[job, i]["start"]) for i in range(len(names)))
        for before in after:
            end = when(slurm[where[before]]["end"])
            if start < end:
                print(f"{job} ({names[0]}...) started {start} before {before} ended {end}", file=sys.stderr)
                failures += 1
    recorded = Path(out + ".deps").read_text().split("\n") if Path(out + ".deps").is_file() else []
    dependencies = dict(line.split(" ", 1) for line in recorded if " " in line)
    for job, (names, after) in arrays.items():
        wanted = set()
        for other, (theirs, _) in arrays.items():
            mine = [i for i, name in enumerate(theirs) if name in after]
            whole = mine and len(mine) == len(theirs)
            wanted |= {other} if whole else {f"{other}_{i}" if len(theirs) > 1 else other for i in mine}
        text = dependencies.get(job, "(null)")
        got = set(re.findall(r"(\d+(?:_\d+)?)(?:_\*)?\(", text))
        kinds = set(re.findall(r"(\w+):\d+", text))
        if got != wanted or (wanted and kinds != {"afterok"}):
            print(f"{job} ({names[0]}...): queued with {text}, expected afterok on {sorted(wanted)}", file=sys.stderr)
            failures += 1
    return int(failures > 0)


def tables(copy: str) -> int:
    """Every table the report stage declares on the sweep's results (its own declared_tables, run in the copy), in
    reports/tables, with its rules."""
    declared = (
        "from vkt_pipeline.profiles import load_params\n"
        "from vkt_pipeline.stages.report import declared_tables\n"
        "print(*(t.name for ts in declared_tables(load_params()) for t in ts))"
    )
    names = subprocess.run(
        [sys.executable, "-c", declared], cwd=copy, capture_output=True, text=True, check=True
    ).stdout.split()
    missing = []
    for name in names:
        path = Path(copy, "reports/tables", f"{name}.tex")
        text = path.read_text() if path.is_file() else ""
        if "\\toprule" not in text or "\\bottomrule" not in text:
            missing.append(name)
    print(f"{len(names) - len(missing)} of {len(names)} tables: {', '.join(names)}", file=sys.stderr)
    if missing:
        print(f"  missing or without rules: {missing}", file=sys.stderr)
    return int(bool(missing) or not names)


def final_weights(run: Path) -> Path:
    steps = sorted(run.glob("checkpoints/step_*/model.safetensors"))
    if not steps:
        raise SystemExit(f"no checkpoint in {run}")
    return steps[-1]


def same_weights(a: str, b: str) -> int:
    """The last checkpoints of two run folders: the same step and bit-equal tensors."""
    import torch
    from safetensors.torch import load_file

    left, right = final_weights(Path(a)), final_weights(Path(b))
    x, y = load_file(left), load_file(right)
    differ = sorted(k for k in x.keys() & y.keys() if not torch.equal(x[k], y[k]))
    print(
        f"{left.parent.name} vs {right.parent.name}: {len(x)} and {len(y)} tensors, {len(differ)} differ",
        file=sys.stderr,
    )
    return int(left.parent.name != right.parent.name or x.keys() != y.keys() or bool(differ))


def restarts(ids: str, least: str, most: str) -> int:
    """Every task of these arrays was requeued (Slurm's Restarts) between least and most times."""
    found = tasks(ids)
    print(" ".join(f"{t['id']} {t['state']} restarts={t['restarts']}" for t in found), file=sys.stderr)
    return int(not found or any(not int(least) <= t["restarts"] <= int(most) for t in found))


def scenario_params(source: str, dest: str, run: str, steps: str, every: str) -> int:
    """The smoke profile with one pretraining run, `steps` long, a checkpoint every `every` steps, and only the
    policies on that backbone."""
    import yaml

    raw = yaml.safe_load(Path(source).read_text())
    runs = raw["pretrain"]["runs"]
    raw["pretrain"]["runs"] = {run: {**runs[run], "steps": int(steps)}}
    raw["pretrain"]["train"] |= {"checkpoint_every": int(every), "keep_steps": [], "log_every": int(every)}
    raw["policies"] = {k: v for k, v in raw["policies"].items() if v.get("backbone") == run}
    Path(dest).write_text(yaml.safe_dump(raw, sort_keys=False))
    return 0


def downstream(copy: str, params: str, stage: str) -> int:
    """The stage and every stage after it (dvc.yaml's graph), in pipeline order."""
    import yaml

    from vkt_pipeline.sweep import dvc_stages, expand_pipeline

    pipeline = expand_pipeline(dvc_stages(copy), yaml.safe_load(Path(params).read_text()))
    chosen = {stage}
    for s in pipeline:
        if chosen & set(s.after):
            chosen.add(s.name)
    print(" ".join(s.name for s in pipeline if s.name in chosen))
    return 0


if __name__ == "__main__":
    command, *args = sys.argv[1:]
    sys.exit(globals()[command](*args))
PYTHON
}

checks() { "$PY" "$CHECK" "$@"; }
record_dependencies() {  # what Slurm holds each array of a sweep for, right after submission
    squeue -h -j "$SUBMITTED" -o "%F %E" | sort -u >"$1.deps"
}
dvc_clean() {  # dvc_clean COPY: `dvc status` says nothing changed
    local status
    status=$(in_copy "$1" "$VENV/bin/dvc" status 2>&1) || { echo "$status" >&2; return 1; }
    echo "$status" | tail -n 3 | sed 's/^/  dvc status: /' >&2
    ! grep -q -E 'changed|modified|new|deleted|not in cache' <<<"$status"
}

# --- phase sweep: the smoke profile, every stage --------------------------------------------------------------
SMOKE=
phase_sweep() {
    SMOKE=$WORK/smoke
    say "sweep: copying the repository to $SMOKE"
    copy_repo "$SMOKE"
    in_copy "$SMOKE" "$VENV/bin/vkt" profile smoke >/dev/null
    cluster_profile "$WORK/smoke.yaml" "$WORK/logs/smoke" "timeout_min: 60"
    local start=$SECONDS rc=0 tasks
    say "sweep: submitting every stage"
    sweep "$SMOKE" "$WORK/sweep.out" --cluster "$WORK/smoke.yaml" || die "vkt sweep failed"
    record_dependencies "$WORK/sweep.out"
    tasks=$(sweep_tasks "$WORK/sweep.out")
    wait_queue "$SUBMITTED" || rc=$?
    result sweep_seconds $((SECONDS - start))
    result sweep_arrays "${#JOBS[@]}"
    result sweep_tasks "$tasks"
    ((rc == 0)) || { squeue -r -j "$SUBMITTED" >&2; die "the sweep did not finish (wait status $rc)"; }
    check sweep_completed checks completed "$WORK/sweep.out" "$tasks"
    check sweep_afterok checks ordered "$WORK/sweep.out"
    check sweep_tables in_copy "$SMOKE" "$PY" "$CHECK" tables .
    say "sweep: dvc commit -f"
    start=$SECONDS
    if ! in_copy "$SMOKE" "$VENV/bin/dvc" commit -f -q >"$WORK/commit.log" 2>&1; then
        tail -n 20 "$WORK/commit.log" >&2
        die "dvc commit -f failed"
    fi
    result commit_seconds $((SECONDS - start))
    check sweep_dvc_status dvc_clean "$SMOKE"
}

# --- phases timelimit and scancel: one long pretraining run -------------------------------------------------
# A copy with the sweep's recordings and the smoke profile cut down to one pretraining run, long enough for a
# time limit and a scancel to land in the middle of it, and the one policy on that backbone.
RUN=${VKT_SLURM_RUN:-vkt_specialized_metaworld}
# 900 steps: 100-150 s here (6-9 steps/s); the time limit is cut after the first checkpoint (step 20), and the
# signal comes within Slurm's 30 s check of that, at step 300 or so: a machine more than 3x faster may finish
# first (timelimit_requeued fails): raise it
STEPS=${VKT_SLURM_STEPS:-900}
EVERY=${VKT_SLURM_EVERY:-20}
LONG=
long_copy() {
    [ -z "$LONG" ] || return 0
    LONG=$WORK/long
    say "long: $RUN for $STEPS steps, a checkpoint every $EVERY, in $LONG"
    copy_repo "$LONG"
    rm -rf "${LONG:?}/data"  # the copy's tracked files there (data/imported/README.md) are the sweep's too
    cp -al "$SMOKE/data" "$LONG/data"  # read only: hard links
    checks scenario_params "$SMOKE/params.yaml" "$LONG/params.yaml" "$RUN" "$STEPS" "$EVERY"
    cluster_profile "$WORK/long.yaml" "$WORK/logs/long" "timeout_min: 120"
}

task_log() { cat "$WORK/logs/$1/$2"/*_log.err 2>/dev/null || true; }  # task_log PROFILE TASK: submitit's log
resumed_from() { grep -o 'resuming .* from step [0-9]*' | sed 's/.* //' | paste -sd, -; }

REFERENCE=
reference_run() {  # the run swept without a limit, kept as $WORK/reference
    [ -z "$REFERENCE" ] || return 0
    long_copy
    local rc=0 start=$SECONDS
    say "reference: $RUN without a limit"
    rm -rf "${LONG:?}/runs/pretrain/$RUN"
    sweep "$LONG" "$WORK/reference.out" --cluster "$WORK/long.yaml" --stages pretrain || die "vkt sweep failed"
    local job=$SUBMITTED
    wait_queue "$job" || rc=$?
    result reference_seconds $((SECONDS - start))
    ((rc == 0)) || die "the reference run did not finish (wait status $rc)"
    check reference_completed checks completed "$WORK/reference.out" 1
    check reference_uninterrupted checks restarts "$job" 0 0
    REFERENCE=$WORK/reference
    cp -a "$LONG/runs/pretrain/$RUN" "$REFERENCE"
}

seconds_of() {  # seconds_of ELAPSED: squeue's %M ([days-][hours:]minutes:seconds) in seconds
    local days=0 rest=$1 total=0 part
    if [[ $rest == *-* ]]; then days=${rest%%-*}; rest=${rest#*-}; fi
    for part in ${rest//:/ }; do total=$((total * 60 + 10#$part)); done
    echo $((days * 86400 + total))
}

phase_timelimit() {
    long_copy
    local rc=0 start=$SECONDS job task elapsed limit log
    say "timelimit: $RUN, its time limit cut to end 95 s after its first checkpoint"
    rm -rf "${LONG:?}/runs/pretrain/$RUN"
    cluster_profile "$WORK/limited.yaml" "$WORK/logs/limited" "timeout_min: 60" "max_retries: 8"
    sweep "$LONG" "$WORK/limited.out" --cluster "$WORK/limited.yaml" --stages pretrain || die "vkt sweep failed"
    job=$SUBMITTED
    task=$(squeue -h -r -j "$job" -o %i | head -n 1)  # submitit submits a lone task as a job, not an array
    [ -n "$task" ] || die "job $job is not in the queue"
    # sized by the run's progress, not by seconds: the signal lands after its first checkpoint, mid-run
    for _ in $(seq 2400); do
        if [ "$(squeue -h -j "$task" -o %t 2>/dev/null)" = R ] && last_checkpoint >/dev/null; then break; fi
        sleep 0.25
    done
    last_checkpoint >/dev/null || die "$RUN wrote no checkpoint"
    elapsed=$(seconds_of "$(squeue -h -j "$task" -o %M)")
    limit=$((elapsed + 95))  # submitit asks for USR2 90 s before the limit
    scontrol update JobId="$task" TimeLimit="$((limit / 60)):$((limit % 60))" || die "scontrol update failed"
    result timelimit_cut_at "$(last_checkpoint), ${elapsed} s into the task"
    for _ in $(seq 1200); do  # until submitit has requeued it; then its next leg may run to the end
        grep -qs 'submitit: Requeued job' "$WORK/logs/limited/$job"*/*_log.err && break
        sleep 0.25
    done
    scontrol update JobId="$task" TimeLimit=60 || die "scontrol update failed"
    wait_queue "$job" || rc=$?
    result timelimit_seconds $((SECONDS - start))
    ((rc == 0)) || die "the time-limited run did not finish (wait status $rc)"
    log=$(task_log limited "$job")
    result timelimit_signals "$(grep -c '^[0-9:]* submitit: Caught signal SIGUSR2' <<<"$log" || true)"
    result timelimit_requeues "$(grep -c '^[0-9:]* submitit: Requeued job' <<<"$log" || true)"
    result timelimit_resumed_from "$(resumed_from <<<"$log")"
    check timelimit_completed checks completed "$WORK/limited.out" 1
    # at least one requeue; on a loaded machine the requeued leg can start before its limit is raised back, and
    # Slurm requeues it again (restarts=2, resumed from 80 then 180: seen once, with a control beside it)
    check timelimit_requeued checks restarts "$job" 1 8
    check timelimit_resumed grep -q 'resuming .* from step [1-9]' <<<"$log"
    mv "$LONG/runs/pretrain/$RUN" "$WORK/limited"
    reference_run
    check timelimit_same_weights checks same_weights "$WORK/limited" "$REFERENCE"
}

phase_scancel() {
    long_copy
    reference_run
    local rc=0 start=$SECONDS first task='' cancelled at_cancel at_end log
    local stages=(pretrain fit_head evaluate)  # the run's stage and those after it that its policy has
    say "scancel: ${stages[*]} of $RUN; its running task is cancelled"
    rm -rf "${LONG:?}/runs/pretrain/$RUN"
    sweep "$LONG" "$WORK/scancel.out" --cluster "$WORK/long.yaml" --stages "${stages[@]}" || die "vkt sweep failed"
    first=$SUBMITTED
    task=${JOBS[0]}
    for _ in $(seq 1200); do  # until the task runs and has written a checkpoint
        if [ "$(squeue -h -j "$task" -o %t 2>/dev/null)" = R ] && last_checkpoint >/dev/null; then break; fi
        sleep 0.5
    done
    at_cancel=$(last_checkpoint) || die "$RUN never wrote a checkpoint"
    scancel "$task"
    cancelled=$SECONDS
    while [ -n "$(queued "$task")" ]; do sleep 1; done
    at_end=$(last_checkpoint || true)
    result scancel_after "$at_cancel"
    result scancel_task_ended_after_s $((SECONDS - cancelled))
    result scancel_checkpoint_at_end "$at_end"
    result scancel_state "$(squeue -h -t all -j "$task" -o %T)"
    wait_queue "$first" || rc=$?
    result scancel_waiting "$(squeue -h -j "$first" -o '%j:%r' | paste -sd, -)"
    check scancel_holds_the_rest test "$rc" = 3
    # slurm/README.md's recovery: cancel what can never start, submit the stage and those after it again
    scancel "$first"
    wait_queue "$first" || true
    sweep "$LONG" "$WORK/resubmit.out" --cluster "$WORK/long.yaml" --stages "${stages[@]}" || die "vkt sweep failed"
    record_dependencies "$WORK/resubmit.out"
    rc=0
    wait_queue "$SUBMITTED" || rc=$?
    result scancel_seconds $((SECONDS - start))
    ((rc == 0)) || die "the stages submitted again did not finish (wait status $rc)"
    log=$(task_log long "${JOBS[0]}")
    local resumed
    resumed=$(resumed_from <<<"$log")
    result scancel_resumed_from "$resumed"
    check scancel_resubmitted_completed checks completed "$WORK/resubmit.out" -
    check scancel_afterok checks ordered "$WORK/resubmit.out"
    # it resumed, and from a step short of the end: the cancelled task did not train on after SIGTERM
    resumed=${resumed##*,}
    check scancel_resumed test "${resumed:-0}" -gt 0 -a "${resumed:-0}" -lt "$STEPS"
    check scancel_same_weights checks same_weights "$LONG/runs/pretrain/$RUN" "$REFERENCE"
    check scancel_evaluated evaluated
}
evaluated() { compgen -G "$LONG/results/eval/*/repeat_*.json" >/dev/null; }  # the policy's evaluation records
last_checkpoint() {  # the newest checkpoint of the long run: step_000040
    local found
    found=$(compgen -G "$LONG/runs/pretrain/$RUN/checkpoints/step_*" | sort | tail -n 1) || return 1
    [ -n "$found" ] && basename "$found"
}

# --- main ---------------------------------------------------------------------------------------------------
TOTAL=$SECONDS
WORK_MADE=0
if [ -z "$WORK" ]; then
    WORK=$(mktemp -d "${TMPDIR:-/tmp}/vkt-test-slurm.XXXXXX")
    WORK_MADE=1
elif [ -e "$WORK" ] && [ -n "$(ls -A "$WORK")" ]; then
    echo "test-slurm: --work $WORK is not empty" >&2
    exit 2
else
    mkdir -p "$WORK"
    WORK=$(cd "$WORK" && pwd)
fi
trap cleanup EXIT
trap 'exit 130' INT TERM
export PATH="$VENV/bin:$PATH" OMP_NUM_THREADS="${OMP_NUM_THREADS:-1}"
export MUJOCO_GL="${MUJOCO_GL:-osmesa}"
export PYOPENGL_PLATFORM="${PYOPENGL_PLATFORM:-$MUJOCO_GL}"
install_packages
start_munge
start_slurm
result slurm "$(sinfo -V)"
write_checks
if wants sweep; then phase_sweep; else SMOKE=$FROM; fi
if wants timelimit; then phase_timelimit; fi
if wants scancel; then phase_scancel; fi
result seconds $((SECONDS - TOTAL))
if ((FAILED)); then result ok false; exit 1; fi
result ok true
