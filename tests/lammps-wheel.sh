#!/usr/bin/env bash
# The LAMMPS-backed md engine against the PyPI wheel `lammps` (LAMMPS 22 Jul 2025: C++ exceptions,
# OPENMP), the same cross-engine tests as with the Debian library (tests/tests/lammps.rs).
#
#   tests/lammps-wheel.sh [VENV]        VENV default /tmp/lmpwheel (made and filled if missing)
#
# Environment: CARGO_TARGET_DIR (default <repo>/target), LAMMPS_WHEEL (default 2025.7.22.4.0),
# MPICH_WHEEL (default 5.0.2). Idempotent: an existing venv with both packages is reused.
#
# The wheel's liblammps.so.0 needs libmpi.so.12 (PyPI `mpich`, in <venv>/lib): LD_LIBRARY_PATH on it
# suffices, dlopen resolves the library's dependencies through it. Nothing else of the environment is
# changed; the build is the repository's own (no LAMMPS at build time).
set -euo pipefail

VENV=${1:-/tmp/lmpwheel}
LAMMPS_WHEEL=${LAMMPS_WHEEL:-2025.7.22.4.0}
MPICH_WHEEL=${MPICH_WHEEL:-5.0.2}
ROOT=$(cd "$(dirname "$0")/.." && pwd)
export CARGO_TARGET_DIR=${CARGO_TARGET_DIR:-$ROOT/target}

say() { printf '\n== %s\n' "$*"; }

# 1. The venv (skipped when it already has both packages).
if [ -x "$VENV/bin/python" ] && "$VENV/bin/pip" show lammps mpich >/dev/null 2>&1; then
    say "venv $VENV exists: lammps $("$VENV/bin/pip" show lammps | sed -n 's/^Version: //p'), mpich $("$VENV/bin/pip" show mpich | sed -n 's/^Version: //p')"
else
    say "making $VENV (lammps==$LAMMPS_WHEEL, mpich==$MPICH_WHEEL)"
    python3 -m venv "$VENV"
    "$VENV/bin/pip" install --quiet "lammps==$LAMMPS_WHEEL" "mpich==$MPICH_WHEEL"
fi
SITE=$("$VENV/bin/python" -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')
LIB=$SITE/lammps/liblammps.so.0
MPI_DIR=$VENV/lib
for f in "$LIB" "$MPI_DIR/libmpi.so.12"; do
    [ -e "$f" ] || { echo "not found: $f" >&2; exit 1; }
done
echo "liblammps: $LIB"
echo "libmpi:    $MPI_DIR/libmpi.so.12"
if ! LD_LIBRARY_PATH=$MPI_DIR${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH} ldd "$LIB" | grep -q 'libmpi.so.12 => /'; then
    echo "libmpi.so.12 does not resolve from $MPI_DIR" >&2
    exit 1
fi

# 2. The binary the tests drive, then the tests against the wheel.
cd "$ROOT"
say "cargo build --release --bin atp (CARGO_TARGET_DIR=$CARGO_TARGET_DIR)"
cargo build --release --bin atp
say "cross-engine tests against the wheel"
export ATP_LAMMPS_LIBRARY=$LIB
export LD_LIBRARY_PATH=$MPI_DIR${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}
export ATP_CI=1 # a library that does not load is a failure here, not a skip
log=$(mktemp /tmp/lammps-wheel-tests.XXXXXX)
set +e
cargo test --release -p atp-tests --test lammps -- --nocapture --test-threads 1 2>&1 | tee "$log"
rc=${PIPESTATUS[0]}
set -e

say "results (wheel $LAMMPS_WHEEL, $LIB)"
grep -E '^test |md_out|differs by|skipping|^test result' "$log" || true
rm -f "$log"
if [ "$rc" -eq 0 ]; then
    echo "PASS: every LAMMPS test passed against the wheel"
else
    echo "FAIL: cargo test exited $rc"
fi
exit "$rc"
