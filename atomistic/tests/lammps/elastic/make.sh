#!/usr/bin/env bash
# LAMMPS reference for the Cauchy–Born elastic constants (atomistic/tests/elastic.rs):
# runs in.elastic (this directory) with `lmp` for bcc Fe (Mendelev 2003, eam/fs) and fcc Cu
# (Mishin 2001, eam/alloy) at the strains eps = 1e-6 (LAMMPS examples/ELASTIC's amplitude; the
# one compared with the analytic constants) and 1e-4, and writes
#
#   $1 (default atomistic/tests/data/elastic_lammps.txt)        the table the tests read
#   $2 (default the same name with _raw before .txt)            every `print` of every run
#
# The lattice constant is LAMMPS's own zero-pressure one (secant on its `press`, in.elastic),
# started from the guess in the table below. Environment: LMP (default lmp), ATP_POTENTIALS
# (default /usr/share/lammps/potentials). Needs bash, awk; about 2 s.
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
out=${1:-$here/../../data/elastic_lammps.txt}
raw=${2:-${out%.txt}_raw.txt}
lmp=${LMP:-lmp}
pots=${ATP_POTENTIALS:-/usr/share/lammps/potentials}
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT

# The version line of the log ("LAMMPS (29 Sep 2021 - Update 2)").
echo 'print ok' >"$tmp/v.in"
"$lmp" -in "$tmp/v.in" -log "$tmp/v.log" -screen none
version=$(head -n 1 "$tmp/v.log")

{
  echo "# LAMMPS finite-strain elastic constants of EAM crystals, made by"
  echo "# atomistic/tests/lammps/elastic/make.sh (in.elastic). Units: a in Å, C in GPa (bar × 1e-4;"
  echo "# LAMMPS metal nktv2p = 1.6021765e6 bar per eV/Å³), pe_atom in eV (compute pe/atom, mean),"
  echo "# pressure of the unstrained crystal in bar. a: LAMMPS's zero-pressure lattice constant"
  echo "# (secant iteration on its press of the perfect crystal, from a0). C11 = mean(C11, C22, C33),"
  echo "# C12 = mean of the six off-diagonal normal entries, C44 = mean(C44, C55, C66)."
  echo "lmp_version $version"
  echo "# potential style element lattice a0 a eps C11 C12 C44 pe_atom pressure_bar"
} >"$out"
: >"$raw"

# potential style element lattice a0 cells
cases="Fe_mm.eam.fs eam/fs Fe bcc 2.855 6
Cu_mishin1.eam.alloy eam/alloy Cu fcc 3.615 5"

for eps in 1e-6 1e-4; do
  while read -r pot style elem lat a0 n; do
    res="$tmp/res.txt"
    : >"$res"
    "$lmp" -in "$here/in.elastic" -log "$tmp/log.lammps" -screen none \
      -var pot "$pots/$pot" -var style "$style" -var elem "$elem" -var lat "$lat" \
      -var a0 "$a0" -var n "$n" -var eps "$eps" -var out "$res"
    { echo "run $pot $style $elem $lat a0 $a0 cells $n eps $eps"; cat "$res"; } >>"$raw"
    awk -v pot="$pot" -v style="$style" -v elem="$elem" -v lat="$lat" -v a0="$a0" '
      $1 == "a" { a = $2 } $1 == "eps" { eps = $2 }
      $1 == "pe_atom_ave" { pe = $2 } $1 == "pressure_bar" { p = $2 }
      $1 == "C_row" { for (d = 1; d <= 6; d++) C[$2, d] = $(d + 2); rows++ }
      END {
        if (rows != 6) { print "make.sh: " pot ": no elastic constants in the lmp output" > "/dev/stderr"; exit 1 }
        c11 = (C[1,1] + C[2,2] + C[3,3]) / 3
        c12 = (C[1,2] + C[1,3] + C[2,3] + C[2,1] + C[3,1] + C[3,2]) / 6
        c44 = (C[4,4] + C[5,5] + C[6,6]) / 3
        printf "%s %s %s %s %s %s %s %.17g %.17g %.17g %s %s\n", pot, style, elem, lat, a0, a, eps, c11, c12, c44, pe, p
      }' "$res" >>"$out"
  done <<<"$cases"
done
