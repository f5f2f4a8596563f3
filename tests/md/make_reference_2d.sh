#!/usr/bin/env bash
# Make the LAMMPS reference data for the 2D MD parity tests (atomistic/tests/md_parity_2d.rs).
#
#   tests/md/make_reference_2d.sh OUTDIR CASE CELLS
#
# CASE: lj2d     — `dimension 2`, `boundary p p p`, `lattice hex 0.9`,
#                  `region box block 0 CELLS 0 CELLS -0.5 0.5`, `create_atoms 1 box`;
#       lj2d_pfp — `boundary p f p`: the box is 2 cells wider than the atoms on both sides
#                  along y (free surfaces, no atom lost), atoms from
#                  `create_atoms 1 region atoms` with `region atoms block 0 CELLS 0 CELLS -0.5 0.5`.
# Both: units lj, mass 1, lj/cut 2.5, T = 0.5, dt 0.005, neighbor 0.3 bin, every 1 delay 0 check yes,
# fix nve + fix enforce2d.
# Writes OUTDIR/CASE.lattice (id x y of the atoms as create_atoms made them, %.17g),
# OUTDIR/CASE.lattice_thermo (step temp pe ke etotal press of that perfect lattice at rest, `run 0`),
# OUTDIR/CASE.data (state after 50 steps: positions, images, velocities, LAMMPS write_data),
# OUTDIR/CASE.forces (id fx fy at step 0 of a run started from CASE.data, %.17g) and
# OUTDIR/CASE.thermo (step temp pe ke etotal press at steps 0 and 100 of that run, %.17g).
# Needs `lmp` (Debian package lammps).
set -euo pipefail
out=$1; case=$2; n=$3
mkdir -p "$out"; cd "$out"
case $case in
  lj2d)     boundary="p p p"; boxy="0 $n"; create="create_atoms 1 box";;
  lj2d_pfp) boundary="p f p"; boxy="-2 $((n + 2))"
            create="region atoms block 0 $n 0 $n -0.5 0.5
create_atoms 1 region atoms";;
  *) echo "unknown case $case" >&2; exit 2;;
esac
head="units lj
dimension 2
boundary $boundary
atom_style atomic"
pair="pair_style lj/cut 2.5
pair_coeff 1 1 1.0 1.0 2.5"
cat > in.make_$case <<IN
$head
lattice hex 0.9
region box block 0 $n $boxy -0.5 0.5
create_box 1 box
$create
mass 1 1.0
write_dump all custom $case.ldump id x y modify sort id format float %.17g
$pair
neighbor 0.3 bin
thermo_style custom step temp pe ke etotal press
thermo_modify format float %.17g
run 0
velocity all create 0.5 87287 loop geom
neighbor 0.3 bin
neigh_modify every 1 delay 0 check yes
fix 1 all nve
fix 2 all enforce2d
timestep 0.005
run 50
write_data $case.data nocoeff
IN
lmp -in in.make_$case -log log.make_$case -screen none
cat > in.ref_$case <<IN
$head
read_data $case.data
$pair
neighbor 0.3 bin
neigh_modify every 1 delay 0 check yes
fix 1 all nve
fix 2 all enforce2d
timestep 0.005
thermo_style custom step temp pe ke etotal press
thermo_modify format float %.17g
thermo 100
dump f all custom 1000 $case.dump id fx fy
dump_modify f sort id format float %.17g
run 100
IN
lmp -in in.ref_$case -log log.ref_$case -screen none
awk '/^ITEM: ATOMS/{on=1; next} on' $case.ldump > $case.lattice
awk '/^ *Step /{on=1; next} /^Loop time/{exit} on && NF==6' log.make_$case > $case.lattice_thermo
# forces at step 0 (the first frame of the dump)
awk '/^ITEM: ATOMS/{on=1; next} /^ITEM: TIMESTEP/{if (on) exit} on' $case.dump > $case.forces
awk '/^ *Step /{on=1; next} /^Loop time/{on=0} on && NF==6' log.ref_$case > $case.thermo
rm -f $case.dump $case.ldump in.make_$case in.ref_$case log.make_$case log.ref_$case
