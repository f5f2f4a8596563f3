#!/usr/bin/env bash
# Make the LAMMPS reference data for the MD parity tests (tests/tests/md_parity.rs).
#
#   tests/md/make_reference.sh OUTDIR CASE CELLS
#
# CASE: lj | eam | alloy | fs; CELLS: lattice cells per edge (20 = the 32 000-atom bench case).
# Writes OUTDIR/CASE.data (state after 50 steps of the bench case: positions, images,
# velocities, written by LAMMPS write_data), OUTDIR/CASE.forces (id fx fy fz at step 0 of a
# run started from CASE.data, %.17g) and OUTDIR/CASE.thermo (step temp pe ke etotal press at
# steps 0 and 100 of that run, %.17g) and OUTDIR/CASE.stress (id and the per-atom virial
# `compute stress/atom NULL virial`, c_1[1..6] = xx yy zz xy xz yz, at step 0, %.17g). Needs `lmp` (Debian package lammps) and lammps-data.
set -euo pipefail
out=$1; case=$2; n=$3
mkdir -p "$out"; cd "$out"
export LAMMPS_POTENTIALS=${LAMMPS_POTENTIALS:-/usr/share/lammps/potentials}
pot=$LAMMPS_POTENTIALS
case $case in
  lj)    head="units lj
atom_style atomic
lattice fcc 0.8442"
         pair="pair_style lj/cut 2.5
pair_coeff 1 1 1.0 1.0 2.5"
         make="mass 1 1.0
velocity all create 1.44 87287 loop geom"
         ntypes=1; dt=0.005; nb="neighbor 0.3 bin";;
  eam)   head="units metal
atom_style atomic
lattice fcc 3.615"
         pair="pair_style eam
pair_coeff 1 1 $pot/Cu_u3.eam"
         make="velocity all create 1600.0 376847 loop geom"
         ntypes=1; dt=0.005; nb="neighbor 1.0 bin";;
  alloy) head="units metal
atom_style atomic
lattice fcc 3.56"
         pair="pair_style eam/alloy
pair_coeff * * $pot/CuNi.eam.alloy Cu Ni"
         make="set type 1 type/fraction 2 0.5 4711
velocity all create 1200.0 376847 loop geom"
         ntypes=2; dt=0.002; nb="neighbor 1.0 bin";;
  fs)    head="units metal
atom_style atomic
lattice bcc 2.855"
         pair="pair_style eam/fs
pair_coeff * * $pot/AlFe_mm.eam.fs Fe Al"
         make="set type 1 type/fraction 2 0.2 4711
velocity all create 1200.0 376847 loop geom"
         ntypes=2; dt=0.002; nb="neighbor 1.0 bin";;
  *) echo "unknown case $case" >&2; exit 2;;
esac
cat > in.make_$case <<IN
$head
region box block 0 $n 0 $n 0 $n
create_box $ntypes box
create_atoms 1 box
$pair
$make
$nb
neigh_modify every 1 delay 0 check yes
fix 1 all nve
timestep $dt
run 50
write_data $case.data nocoeff
IN
lmp -in in.make_$case -log none -screen none
cat > in.ref_$case <<IN
$head
read_data $case.data
$pair
$nb
neigh_modify every 1 delay 0 check yes
fix 1 all nve
timestep $dt
thermo_style custom step temp pe ke etotal press
thermo_modify format float %.17g
thermo 100
dump f all custom 1000 $case.dump id fx fy fz
dump_modify f sort id format float %.17g
compute 1 all stress/atom NULL virial
dump s all custom 1000 $case.sdump id c_1[1] c_1[2] c_1[3] c_1[4] c_1[5] c_1[6]
dump_modify s sort id format float %.17g
run 100
IN
lmp -in in.ref_$case -log log.ref_$case -screen none
# forces at step 0 (the first frame of the dump)
awk '/^ITEM: ATOMS/{on=1; next} /^ITEM: TIMESTEP/{if (on) exit} on' $case.dump > $case.forces
awk '/^ITEM: ATOMS/{on=1; next} /^ITEM: TIMESTEP/{if (on) exit} on' $case.sdump > $case.stress
awk '/^ *Step /{on=1; next} /^Loop time/{on=0} on && NF==6' log.ref_$case > $case.thermo
rm -f $case.dump $case.sdump in.make_$case in.ref_$case log.ref_$case
