#!/usr/bin/env bash
# Recordings of the scenes as shipped at commit 1d231e2, made by that commit's binary (issue 10).
#
# usage: tests/legacy/make.sh OUT_DIR [coupled|solo]
#
#   coupled (default): OUT_DIR/<scene>/{run.mcap,summary.json} for every scene of scenes/ at that commit
#     that `atp run` takes (the three full-MD references first, then the coupled scenes against them),
#     all with --memory, each from a fresh working directory (so 2D kernels are computed, not loaded from
#     a cache); OUT_DIR/times.tsv: scene, seconds, bytes of run.mcap. tests/tests/legacy.rs replays them
#     (ATP_LEGACY_DIR=OUT_DIR).
#   solo: OUT_DIR/continuum/<scene>.json (`atp continuum-run`) and OUT_DIR/md/<scene>.json (`atp md-run`),
#     the summary.json of each (tests/legacy/continuum, tests/legacy/md were made so).
#
# The old binary: $ATP_OLD_BIN if set, else built here from `git archive 1d231e2` into $ATP_LEGACY_SRC
# (default ${TMPDIR:-/tmp}/atp-legacy-src-1d231e2), target dir <that>/target; a second call reuses the build
# (about 10 min on 2 cores from nothing). The ambient CARGO_TARGET_DIR is ignored on purpose: never share a
# target dir with the new code's build. Cargo decides freshness of workspace crates by file mtimes, and
# `git archive` stamps the commit's time, so the two trees would take each other's artifacts.
# The scenes are always those of the old commit, whatever the work tree holds.
set -euo pipefail

commit=1d231e204206b1b4a8833d63c917f878d450dfe4
here=$(cd "$(dirname "$0")" && pwd)
repo=$(cd "$here/../.." && pwd)

[ $# -ge 1 ] && [ $# -le 2 ] || { sed -n '2,19p' "$0" >&2; exit 2; }
mode=${2:-coupled}
case $mode in coupled|solo) ;; *) echo "make.sh: unknown mode $mode (coupled|solo)" >&2; exit 2 ;; esac
mkdir -p "$1"
out=$(cd "$1" && pwd)

git -C "$repo" cat-file -e "$commit^{commit}" 2>/dev/null || {
    echo "make.sh: commit $commit not in $repo (a shallow clone? git fetch --unshallow)" >&2
    exit 2
}

# The old source (scenes; the build).
src=${ATP_LEGACY_SRC:-${TMPDIR:-/tmp}/atp-legacy-src-${commit:0:7}}
if [ ! -f "$src/.atp-legacy-complete" ]; then
    rm -rf "$src"
    mkdir -p "$src"
    git -C "$repo" archive "$commit" | tar -x -C "$src"
    touch "$src/.atp-legacy-complete"
fi

bin=${ATP_OLD_BIN:-}
if [ -z "$bin" ]; then
    target=$src/target
    echo "make.sh: building atp at ${commit:0:7} in $src (target $target)" >&2
    t0=$(date +%s)
    (cd "$src" && CARGO_TARGET_DIR="$target" cargo build --release --locked --bin atp)
    echo "make.sh: built in $(( $(date +%s) - t0 )) s" >&2
    bin=$target/release/atp
fi
[ -x "$bin" ] || { echo "make.sh: no executable old binary at $bin" >&2; exit 2; }
bin=$(cd "$(dirname "$bin")" && pwd)/$(basename "$bin")

work=$(mktemp -d "${TMPDIR:-/tmp}/atp-legacy-work.XXXXXX")
trap 'rm -rf "$work"' EXIT

now() { date +%s.%N; }

if [ "$mode" = coupled ]; then
    # scene, then its reference (a scene made earlier in this list), or nothing.
    scenes=(
        "chain1d-fullmd"
        "lattice2d-fullmd"
        "lattice2d-patch-fullmd"
        "chain1d chain1d-fullmd"
        "lattice2d lattice2d-fullmd"
        "lattice2d-patch lattice2d-patch-fullmd"
        "lattice2d-thermal"
    )
    printf 'scene\tseconds\tbytes\n' >"$out/times.tsv"
    for entry in "${scenes[@]}"; do
        read -r name ref <<<"$entry"
        dir=$work/$name
        mkdir -p "$dir"
        args=(run "$src/scenes/$name.toml" --out "$dir/out" --memory)
        [ -n "${ref:-}" ] && args+=(--reference "$out/$ref")
        t0=$(now)
        (cd "$dir" && "$bin" "${args[@]}")
        t1=$(now)
        mkdir -p "$out/$name"
        cp "$dir/out/run.mcap" "$dir/out/summary.json" "$out/$name/"
        printf '%s\t%.2f\t%s\n' "$name" "$(awk "BEGIN{print $t1 - $t0}")" "$(stat -c %s "$out/$name/run.mcap")" \
            >>"$out/times.tsv"
    done
    cat "$out/times.tsv" >&2
else
    # continuum-run: simple_shear and every scene of scenes/continuum (each takes under 2 s here).
    continuum=(simple_shear)
    for f in "$src"/scenes/continuum/*.toml; do continuum+=("continuum/$(basename "$f" .toml)"); done
    mkdir -p "$out/continuum" "$out/md"
    for name in "${continuum[@]}"; do
        dir=$work/c-$(basename "$name")
        mkdir -p "$dir"
        t0=$(now)
        (cd "$dir" && "$bin" continuum-run "$src/scenes/$name.toml" --out "$dir/out" >"$dir/log" 2>&1) \
            || { cat "$dir/log" >&2; exit 1; }
        t1=$(now)
        cp "$dir/out/summary.json" "$out/continuum/$(basename "$name").json"
        printf 'continuum-run %s %.2f s\n' "$name" "$(awk "BEGIN{print $t1 - $t0}")" >&2
    done
    pot=${LAMMPS_POTENTIALS:-/usr/share/lammps/potentials}
    for name in lj-bench eam-bench; do
        if [ "$name" = eam-bench ] && [ ! -f "$pot/Cu_u3.eam" ]; then
            echo "make.sh: skipping md/$name: no $pot/Cu_u3.eam (Debian package lammps-data)" >&2
            continue
        fi
        dir=$work/m-$name
        mkdir -p "$dir"
        t0=$(now)
        (cd "$dir" && LAMMPS_POTENTIALS="$pot" "$bin" md-run "$src/scenes/md/$name.toml" --out "$dir/out" \
            >"$dir/log" 2>&1) || { cat "$dir/log" >&2; exit 1; }
        t1=$(now)
        cp "$dir/out/summary.json" "$out/md/$name.json"
        printf 'md-run %s %.2f s\n' "$name" "$(awk "BEGIN{print $t1 - $t0}")" >&2
    done
fi
