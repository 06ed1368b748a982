#!/usr/bin/env bash
# A CUDA 13.0 toolkit for `cargo build --release --features cuda` without a system
# install: NVIDIA's redistributable wheels from PyPI (nvcc, NVVM, headers, the runtime,
# cuBLAS, cuRAND, NVRTC) unpacked into DIR, with the unversioned library names the linker
# wants. Where the machine has no NVIDIA driver (a build machine), a link-time stub of
# the driver library is made from cuda.h; the binary then loads the real libcuda.so.1 of
# the machine it runs on. Prints the environment to export for the build.
#
# Usage: scripts/cuda_from_pypi.sh [DIR (target/cuda-13.0)] [COMPUTE_CAP]
#   eval "$(scripts/cuda_from_pypi.sh)" && cargo build --release --features cuda
# COMPUTE_CAP is the GPU's that will run the binary: 90 for H100 / H200, 80 for A100, 89
# for L4 / RTX 40xx. By default this machine's first GPU's (nvidia-smi), else 90; the
# kernels are built for that one only (the build reads CUDA_COMPUTE_CAP before nvidia-smi).
# CUDA_STUB=1 makes the stub even where a driver is installed (to check that path).
# To run the binary, the machine needs the NVIDIA driver (CUDA 13 needs driver 580 or
# newer) and these libraries on the loader's path: LD_LIBRARY_PATH=DIR/root/nvidia/cu13/lib.
set -euo pipefail
DIR=${1:-target/cuda-13.0}
CAP=${2:-$( (nvidia-smi --query-gpu=compute_cap --format=csv,noheader 2>/dev/null || true) | awk 'NR == 1 { gsub(/\./, ""); print }')}
CAP=${CAP:-90}
mkdir -p "$DIR/wheels"
DIR=$(cd "$DIR" && pwd)
python3 -m pip download --no-deps -q -d "$DIR/wheels" \
  "nvidia-cuda-nvcc==13.0.*" "nvidia-nvvm==13.0.*" "nvidia-cuda-crt==13.0.*" "nvidia-cuda-runtime==13.0.*" \
  "nvidia-cuda-cccl==13.0.*" "nvidia-cublas==13.0.*" "nvidia-cuda-nvrtc==13.0.*" "nvidia-curand==10.4.*" >&2
for w in "$DIR"/wheels/*.whl; do unzip -q -o "$w" -d "$DIR/root"; done
ROOT=$DIR/root/nvidia/cu13
for lib in cublas cublasLt cudart nvrtc; do ln -sf "lib$lib.so.13" "$ROOT/lib/lib$lib.so"; done
ln -sf libcurand.so.10 "$ROOT/lib/libcurand.so"

LDCONFIG=$(command -v ldconfig || echo /sbin/ldconfig)
if [ -n "${CUDA_STUB:-}" ] || ! "$LDCONFIG" -p 2>/dev/null | grep 'libcuda\.so ' >/dev/null; then
  # Every driver entry point cuda.h declares (after its macros pick the versioned
  # names), as an empty function in a library named libcuda.so.1: enough to link.
  mkdir -p "$ROOT/lib/stubs"
  gcc -E -P -I"$ROOT/include" "$ROOT/include/cuda.h" \
    | grep -oE 'CUresult +cu[A-Za-z0-9_]+ *\(' | sed -E 's/CUresult +//; s/ *\($//' | sort -u \
    | sed 's/.*/void &(void) {}/' >"$ROOT/lib/stubs/cuda_stub.c"
  gcc -shared -fPIC -Wl,-soname,libcuda.so.1 -o "$ROOT/lib/stubs/libcuda.so" "$ROOT/lib/stubs/cuda_stub.c"
  echo "no NVIDIA driver here: linking against a stub of libcuda ($(wc -l <"$ROOT/lib/stubs/cuda_stub.c") entry points)" >&2
fi

printf 'export CUDA_HOME=%q CUDA_PATH=%q CUDA_COMPUTE_CAP=%q PATH=%q:"$PATH"\n' "$ROOT" "$ROOT" "$CAP" "$ROOT/bin"
