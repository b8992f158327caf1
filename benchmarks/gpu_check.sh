#!/usr/bin/env bash
# renderer=gsplat and pipeline.device=cuda on a GPU machine, in under 10 minutes, everything it
# measures written to one folder (GPU time is lent rarely and briefly):
#
#   1 env       GPU, driver, torch and CUDA versions                      -> env.txt
#   2 install   the [gsplat] extra (skipped when gsplat imports already)   -> install.log
#   3 compile   gsplat's CUDA kernels, JIT-built on first use for this GPU  -> compile.log (its time)
#   4 tests     the renderer_gsplat tests, CUDA ones included              -> tests.log, tests.xml
#   5 localize  the main job with pipeline.device=cuda renderer=gsplat      -> localize/ (report.md,
#               summary.json); its accuracy table and per-stage times are printed
#   6 timing    renderer=gsplat fwd and fwd+bwd ms on the benchmark views   -> render_timing.jsonl
#   steps.tsv: step, exit status, seconds.  A failed step is recorded and the next ones still run;
#   each step's time limit is cut to what is left of the 10 minutes (BUDGET_S, default 570 s).
#
# usage: benchmarks/gpu_check.sh [--dry-run] [--out DIR] [--preset tiny|small] [--queries N]
#   --dry-run  runs what needs no GPU (env, and the main job's config composed with
#              pipeline.device=cuda renderer=gsplat -> localize_config.yaml); prints the other steps
#   --out      the folder (default gpu_check/<UTC time>)
#   --preset   the synthetic_uav preset of the main job (default tiny)
#   --queries  at most this many queries of the main job (default: all)
# Offline machine: put the gsplat wheel in a folder and run with PIP_FIND_LINKS=folder PIP_NO_INDEX=1.
set -uo pipefail
cd "$(dirname "$0")/.."

DRY_RUN=0
OUT="gpu_check/$(date -u +%Y%m%dT%H%M%SZ)"
PRESET=tiny
QUERIES=""
while [ $# -gt 0 ]; do
  case "$1" in
    --dry-run) DRY_RUN=1 ;;
    --out) OUT="$2"; shift ;;
    --preset) PRESET="$2"; shift ;;
    --queries) QUERIES="$2"; shift ;;
    -h|--help) sed -n '2,22p' "$0"; exit 0 ;;
    *) echo "gpu_check.sh: unknown argument $1 (see --help)" >&2; exit 2 ;;
  esac
  shift
done
PYTHON="${PYTHON:-python}"
mkdir -p "$OUT"
OUT="$(cd "$OUT" && pwd)"
: > "$OUT/steps.tsv"
START=$SECONDS
DEADLINE=$((START + ${BUDGET_S:-570}))

# step NAME TIMEOUT_S NEEDS_GPU(0|1) COMMAND...: run (or, dry and needing the GPU, only print) the
# command with a time limit, its output to the terminal and NAME.log, its status to steps.tsv
step() {
  local name="$1" limit="$2" gpu="$3"
  shift 3
  echo "== $name: $*"
  if [ "$DRY_RUN" = 1 ] && [ "$gpu" = 1 ]; then
    printf '%s\tdry-run\t0\n' "$name" >> "$OUT/steps.tsv"
    return 0
  fi
  local left=$((DEADLINE - SECONDS))
  [ "$left" -lt "$limit" ] && limit=$left
  if [ "$limit" -le 0 ]; then
    echo "== $name skipped: the time budget is spent"
    printf '%s\tno-time\t0\n' "$name" >> "$OUT/steps.tsv"
    return 0
  fi
  local t0=$SECONDS
  timeout "$limit" "$@" 2>&1 | tee "$OUT/$name.log"
  local rc=${PIPESTATUS[0]}
  printf '%s\t%s\t%s\n' "$name" "$rc" "$((SECONDS - t0))" >> "$OUT/steps.tsv"
  [ "$rc" = 0 ] || echo "== $name failed (exit $rc)"
  return 0
}

step env 60 0 "$PYTHON" -c '
import platform, subprocess, torch
print("python", platform.python_version(), "torch", torch.__version__, "cuda build", torch.version.cuda)
print("cuda available", torch.cuda.is_available())
if torch.cuda.is_available():
    print("gpu", torch.cuda.get_device_name(0), "capability %d.%d" % torch.cuda.get_device_capability(0))
try:
    print(subprocess.run(["nvidia-smi", "--query-gpu=name,driver_version,memory.total", "--format=csv"], capture_output=True, text=True).stdout)
except FileNotFoundError:
    print("nvidia-smi not found")
'
[ -f "$OUT/env.log" ] && cp "$OUT/env.log" "$OUT/env.txt"
if [ "$DRY_RUN" = 0 ] && ! grep -q "cuda available True" "$OUT/env.txt"; then
  echo "gpu_check.sh: CUDA is not available to $PYTHON (see $OUT/env.txt); --dry-run runs the steps that need no GPU" >&2
  exit 2
fi

if "$PYTHON" -c "import gsplat, lsgsfw" 2>/dev/null; then
  step install 240 1 "$PYTHON" -c "import gsplat; print('gsplat', gsplat.__version__, 'already installed')"
else
  step install 240 1 "$PYTHON" -m pip install -e '.[gsplat]'
fi

# one architecture (this GPU's) and every core: the JIT build is the longest step
ARCH=""
[ "$DRY_RUN" = 0 ] && ARCH="$("$PYTHON" -c 'import torch; print("%d.%d" % torch.cuda.get_device_capability(0))' 2>/dev/null)"
step compile 420 1 env TORCH_CUDA_ARCH_LIST="$ARCH" MAX_JOBS="$(nproc)" "$PYTHON" -c '
import time
t = time.perf_counter()
from gsplat.cuda._backend import _C
assert _C is not None, "gsplat did not build its CUDA extension (is nvcc on PATH, CUDA_HOME set?)"
print(f"gsplat CUDA extension ready in {time.perf_counter() - t:.1f} s")
'

step tests 180 1 "$PYTHON" -m pytest -q tests/plugins/renderer_gsplat -m "slow or not slow" -rs --junitxml="$OUT/tests.xml" \
  --ignore=tests/plugins/renderer_gsplat/test_gpu_check_dry_run.py

LOCALIZE=(localize "dataset.preset=$PRESET" pipeline.device=cuda renderer=gsplat progress=false "hydra.run.dir=$OUT/localize")
[ -n "$QUERIES" ] && LOCALIZE+=("query.limit=$QUERIES")
if [ "$DRY_RUN" = 1 ]; then  # the main job's config, composed (needs no GPU): what the GPU run would use
  step compose 120 0 "$PYTHON" -m lsgsfw.cli "${LOCALIZE[@]}" --cfg job
  [ -f "$OUT/compose.log" ] && cp "$OUT/compose.log" "$OUT/localize_config.yaml"
fi
step localize 300 1 env LSGSFW_CACHE="${LSGSFW_CACHE:-$OUT/cache}" "$PYTHON" -m lsgsfw.cli "${LOCALIZE[@]}"
if [ -f "$OUT/localize/report.md" ]; then
  echo "== accuracy and per-stage times ($OUT/localize/report.md)"
  cat "$OUT/localize/report.md"
fi

step timing 120 1 "$PYTHON" benchmarks/gsplat_timing.py --device cuda --out "$OUT/render_timing.jsonl"

echo "== steps (step, exit status, seconds); total $((SECONDS - START)) s; everything is in $OUT"
cat "$OUT/steps.tsv"
