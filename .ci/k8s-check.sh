#!/usr/bin/env bash
# CI: docs/cluster/k8s_push_campaign.yaml (or the manifest given) checked offline against
# Kubernetes' own JSON schemas, strictly (an unknown field is an error), for 1.29, the oldest
# release with backoffLimitPerIndex, and the newest the validator knows. kubernetes-validate (PyPI)
# ships the schemas; kubectl's --dry-run=client cannot stand in, it still asks a server. Then what
# a schema cannot say: an Indexed Job that runs shard ${JOB_COMPLETION_INDEX}/N with N its
# completions into a folder of its own, and a claim of the file's own that several nodes can mount.
set -euo pipefail
fail() { echo "k8s-check.sh: $*" >&2; exit 1; }
cd "$(dirname "$0")/.."
M=${1:-docs/cluster/k8s_push_campaign.yaml}
[[ -f $M ]] || fail "no file $M"
if ! python3 -c 'import kubernetes_validate' 2>/dev/null; then
    python3 -m pip install --quiet --disable-pip-version-check kubernetes-validate==1.37.0 >/tmp/k8s-check-pip.log 2>&1 ||
        { cat /tmp/k8s-check-pip.log; fail "could not install kubernetes-validate"; }
fi
python3 - "$M" <<'EOF'
import re, sys, yaml
import kubernetes_validate as kv

path = sys.argv[1]
def fail(why):
    sys.exit(f"k8s-check.sh: {path}: {why}")
try:
    docs = [d for d in yaml.safe_load_all(open(path)) if d is not None]
except yaml.YAMLError as e:
    fail(f"not YAML: {e}")
versions = ["1.29.0", kv.latest_version()]
for d in docs:
    if not isinstance(d, dict) or "kind" not in d or "apiVersion" not in d:
        fail("a document without kind and apiVersion")
    for v in versions:
        try:
            kv.validate(d, v, strict=True)
        except kv.SchemaNotFoundError:
            fail(f"Kubernetes {v} has no {d['kind']} in {d['apiVersion']}")
        except (kv.ValidationError, kv.InvalidSchemaError) as e:
            fail(f"{d['kind']} {d.get('metadata', {}).get('name', '?')} is invalid for Kubernetes {v}: "
                 + (str(e).splitlines() or [type(e).__name__])[0])
jobs = [d for d in docs if d["apiVersion"] == "batch/v1" and d["kind"] == "Job"]
if len(jobs) != 1:
    fail(f"{len(jobs)} batch/v1 Jobs, not one")
spec = jobs[0]["spec"]
if spec.get("completionMode") != "Indexed":
    fail(f"completionMode is {spec.get('completionMode')!r}, not 'Indexed'")
n = spec.get("completions")
if not isinstance(n, int) or n < 1 or not 1 <= spec.get("parallelism", 1) <= n:
    fail("completions must be a positive count and parallelism between 1 and it")
pod = spec["template"]["spec"]
if pod.get("restartPolicy") != "Never":
    fail("restartPolicy must be Never (a pod per attempt, as backoffLimitPerIndex needs)")
for c in pod["containers"]:
    cmd = " ".join(c.get("command", []) + c.get("args", []))
    if "sweep" not in cmd:
        continue
    idx = r'(\$\{JOB_COMPLETION_INDEX\}|\$JOB_COMPLETION_INDEX\b|\$\(JOB_COMPLETION_INDEX\))'
    m = re.search(r'--shard[ =]"?' + idx + r'/(\d+)', cmd)
    if not m:
        fail(f"container {c['name']}: no --shard \"${{JOB_COMPLETION_INDEX}}/N\" in {cmd!r}")
    if int(m.group(2)) != n:
        fail(f"container {c['name']}: --shard .../{m.group(2)} but completions: {n}")
    if not re.search(r'--out[ =]"?\S*' + idx, cmd):
        fail(f"container {c['name']}: --out is not a folder of its own index (JOB_COMPLETION_INDEX)")
    break
else:
    fail("no container runs `passive-impedance sweep`")
claims = {d["metadata"]["name"]: d for d in docs if d["kind"] == "PersistentVolumeClaim"}
for vol in pod.get("volumes", []):
    name = vol.get("persistentVolumeClaim", {}).get("claimName")
    if name in claims and "ReadWriteMany" not in claims[name]["spec"].get("accessModes", []):
        fail(f"claim {name} is mounted by {n} pods at once but is not ReadWriteMany")
print(f"k8s-check.sh: {path}: {len(docs)} documents valid for Kubernetes {' and '.join(versions)}; "
      f"an Indexed Job of {n} shards")
EOF
