#!/usr/bin/env bash
# GPU figures: the 3-link throughput benchmark and the URDF right-hand-side and
# shooting benchmark on a machine with an NVIDIA GPU (JAX with CUDA, diffrax,
# equinox, optax, optimistix and lineax installed; no Pinocchio needed there), in about
# five minutes, beside the CPU figures of benchmarks/results/.
#
#   bash benchmarks/gpu.sh prepare      # here: the URDF models, parsed by Pinocchio,
#                                       # pickled to .gpu/urdf_models.pkl (git-ignored)
#   bash benchmarks/gpu.sh run [OUT]    # there (carry .gpu): results in OUT (default $OUT, else
#                                       # benchmarks/results/gpu)
#   bash benchmarks/gpu.sh smoke        # here, on the CPU: the run with tiny sizes,
#                                       # the 3-link and 6-joint rows
#
# Each benchmark prints its 3-link floor (one batched 8-step integration at batch
# 4096) on the device it ran on: compare GPU and CPU figures through it.
set -euo pipefail
cd "$(dirname "$0")/.."
models=.gpu/urdf_models.pkl
py=${PYTHON:-python3}
[ -x .venv/bin/python ] && [ "${1:-}" != run ] && py=.venv/bin/python

run() {  # run OUT SIZES BATCH [urdf_rhs.py options...]
    local out=$1 sizes=$2 batch=$3
    shift 3
    mkdir -p "$out"
    export PYTHONPATH=$PWD${PYTHONPATH:+:$PYTHONPATH} PYTHONUNBUFFERED=1
    [ -f "$models" ] || { echo "no $models: run 'bash benchmarks/gpu.sh prepare' first" >&2; exit 2; }
    "$py" -c "import jax; print(jax.__version__, jax.devices())" | tee "$out/devices.txt"
    nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv >> "$out/devices.txt" 2>/dev/null || true
    # 3-link chain: Shooting and the default method at each batch size, no subprocess
    # first calls, no SciPy baseline (CPU figures have them).
    timeout 240 "$py" benchmarks/bvp_throughput.py --sizes $sizes --grad-sizes ${sizes%% *} \
        --methods shooting default --scipy-rows 2 --skip-subprocess \
        --out "$out/bvp_throughput.json" 2>&1 | tee "$out/bvp_throughput.log"
    # URDF: the right-hand side per state and Shooting's BVP/s, paper leg and G1.
    timeout 300 "$py" benchmarks/urdf_rhs.py --models "$models" --states "$batch" \
        --batch "$batch" --results "$out/urdf_rhs.json" "$@" 2>&1 | tee "$out/urdf_rhs.log"
}

case "${1:-run}" in
    prepare) "$py" benchmarks/urdf_rhs.py --save-models "$models" ;;
    run) run "${2:-${OUT:-benchmarks/results/gpu}}" "4096 65536" 4096 ;;
    smoke) JAX_PLATFORMS=cpu run "${2:-/tmp/gaitgeo-gpu-smoke}" "64" 64 --only 3-link "6 joints" ;;
    *) echo "usage: bash benchmarks/gpu.sh prepare|run [OUT]|smoke [OUT]" >&2; exit 2 ;;
esac
