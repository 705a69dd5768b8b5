#!/usr/bin/env bash
# Build the workspace (scripts/setup.sh) and run every package's tests with
# pytest from the workspace root (see pytest.ini). Extra arguments go to
# pytest, e.g.  bash scripts/test.sh -m "not integration" -x
#
#   --second-coretype[=TYPE]   (first argument; used by .ci/run) afterwards run
#       the library tests (-m "not integration") once more with
#       OPENBLAS_CORETYPE=TYPE, another BLAS kernel than the machine's default,
#       so that a test that passes only with one kernel's rounding fails here.
#       Without TYPE: Haswell unless numpy already runs Haswell's kernel here (a
#       CPU with AVX2), else Prescott. The pytest arguments apply to the first run
#       only.
#
# Exit code: pytest's, except that "no tests collected" (5) is a failure; with
# --second-coretype non-zero if either run failed.
set -eo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"

second=""
case "${1:-}" in
    --second-coretype) second=auto; shift ;;
    --second-coretype=*) second="${1#*=}"; shift
        if [ -z "$second" ]; then
            echo "test.sh: ERROR: --second-coretype= needs a core type (e.g. Haswell)" >&2
            exit 2
        fi ;;
esac
if [ "$second" = auto ]; then
    if ! grep -qw sse3 /proc/cpuinfo 2>/dev/null && ! grep -qw pni /proc/cpuinfo 2>/dev/null; then
        echo "test.sh: ERROR: --second-coretype: not an x86 CPU with SSE3 (see /proc/cpuinfo);" \
             "name an OpenBLAS core type with --second-coretype=TYPE" >&2
        exit 2
    fi
    # chosen below, once numpy is installed: a kernel other than the one numpy picks here
fi

bash scripts/setup.sh

# shellcheck disable=SC1091
source scripts/env.sh

echo "test.sh: colcon list"
pkgs="$(.venv/bin/colcon list --base-paths src)"
echo "$pkgs"
# A package.xml that does not parse makes colcon fall back to plain Python
# silently; insist that every package is seen as ros.ament_python.
want=$(find src -mindepth 2 -maxdepth 2 -name package.xml | wc -l)
have=$(grep -c '(ros\.ament_python)$' <<<"$pkgs" || true)
if [ "$have" -ne "$want" ]; then
    echo "test.sh: ERROR: $want package.xml files under src/, but colcon sees $have ros.ament_python packages." >&2
    exit 1
fi

# The OpenBLAS kernel numpy actually uses (OPENBLAS_CORETYPE names one; an
# unknown name falls back to the default silently).
blas_kernel() {
    .venv/bin/python - <<'EOF' 2>/dev/null || echo unknown
import ctypes, glob, os, numpy
libs = glob.glob(os.path.join(os.path.dirname(numpy.__file__), os.pardir, 'numpy.libs', '*openblas*'))
lib = ctypes.CDLL(libs[0])
for name in ('scipy_openblas_get_corename64_', 'scipy_openblas_get_corename', 'openblas_get_corename'):
    if hasattr(lib, name):
        f = getattr(lib, name)
        f.restype = ctypes.c_char_p
        print(f().decode())
        break
else:
    print('unknown')
EOF
}

# pytest's exit code, with "no tests collected" (5) turned into a failure
run_pytest() {
    local rc=0
    .venv/bin/python -m pytest "$@" || rc=$?
    if [ "$rc" -eq 5 ]; then
        echo "test.sh: ERROR: pytest collected no tests (exit code 5); treating it as a failure." >&2
        rc=1
    fi
    return "$rc"
}

echo "test.sh: python -m pytest $* (BLAS kernel: $(blas_kernel))"
rc=0
run_pytest "$@" || rc=$?
if [ "$rc" -ne 0 ]; then
    echo "test.sh: pytest failed with exit code $rc." >&2
fi

if [ -n "$second" ]; then
    default_kernel="$(blas_kernel)"
    if [ "$second" = auto ]; then
        # Haswell (AVX2) unless it is the default here (some AVX-512 CPUs run Haswell's
        # kernel), else Prescott (SSE3)
        if [ "$default_kernel" != Haswell ] && grep -qw avx2 /proc/cpuinfo 2>/dev/null; then
            second=Haswell
        else
            second=Prescott
        fi
    fi
    export OPENBLAS_CORETYPE="$second"
    kernel="$(blas_kernel)"
    echo "test.sh: library tests again with OPENBLAS_CORETYPE=$second (BLAS kernel: $kernel;" \
         "default here: $default_kernel)"
    if [ "$kernel" = "$default_kernel" ] && [ "$kernel" != unknown ]; then
        echo "test.sh: WARNING: OPENBLAS_CORETYPE=$second did not change the kernel" \
             "(unknown name, or the default already)." >&2
    fi
    rc2=0
    run_pytest -m "not integration" -q || rc2=$?
    if [ "$rc2" -ne 0 ]; then
        echo "test.sh: library tests failed with OPENBLAS_CORETYPE=$second (exit code $rc2)." >&2
    fi
    echo "test.sh: first run exit code $rc; library tests with OPENBLAS_CORETYPE=$second: $rc2"
    if [ "$rc" -eq 0 ] && [ "$rc2" -ne 0 ]; then
        rc=$rc2
    fi
fi
exit "$rc"
