//! mps-fem: the Moving Particle Semi-implicit method (MPS) for the fluid,
//! after Zhang, Zhao & Wan (2022), "Moving Particle Semi-implicit method
//! coupled with Finite Element Method for hydroelastic responses of floating
//! structures in waves". Equation numbers in the doc comments are that
//! paper's.
//!
//! The fluid core: [`kernel`] (Eq. 3), [`operators`] (Eqs. 4-7, 9, 11),
//! [`neighbours`] (background grid), [`surface`] (Eqs. 10-11),
//! [`collision`] (Eqs. 12-13), [`pressure`] (Eq. 8 and its solver), the
//! fractional step in [`fluid`] and its wave [`damping`] zones. [`state`] holds the whole simulation in one
//! value; [`case`] reads case files, [`scene`] makes their particles, [`run`]
//! drives a run folder, [`frame`] and [`vtk`] write results, [`progress`]
//! shows how far a long job is; [`table`] reads the CSV series back and
//! [`front`] takes a dam break's surge front from the frames;
//! [`accuracy`] measures a run's error against its reference and [`study`]
//! runs a case at several resolutions and charts error against wall time;
//! [`memory`] reads the process's peak memory; [`stability`] measures a
//! run's health (pressure noise, disorder, wall penetration); [`advice`]
//! is what `check` advises on an over-modelled scene, [`bandwidth`] the
//! PPE's memory bandwidth against the machine's.
//!
//! The structure (Section 2.2): [`beam`] elements (2D/3D, Euler-Bernoulli
//! or Timoshenko, from a beam table) and [`hexahedron`] elements for
//! solids (Eq. 14), assembled in [`sparse`] CSR matrices with a sparse
//! Cholesky factorisation and the paper's BiCGSTAB; [`newmark`] integrates
//! Eq. 14 with Rayleigh damping (Eq. 15); [`rigid`] the rigid-body motion
//! (Eqs. 16-20), [`mooring`] mooring springs, and [`body`] the
//! rigid-flexible body (Eqs. 21-22).
//!
//! Pre-processing (mps-gen, Section 4.2.1): [`stl`] reads, checks and
//! repairs triangle meshes, [`voxel`] makes body-fitted wall, dummy and
//! interior particles on the fluid's lattice (and a case's tank), and
//! [`particle_set`] is the particle-set VTU they are exchanged in.
//! [`sections`] derives beam section properties from particle sets
//! (beam-props, Eqs. 25-27).
//!
//! Beyond one machine (issue 10): [`comm`] passes the messages (one
//! process, threads as ranks, or MPI with the `mpi` feature) and
//! [`domain`] spreads the fluid over ranks in slabs with ghosts; the PPE's
//! solver runs across them ([`pressure::Ppe::solve_on`]).
//!
//! Post-processing of run folders (post): [`series`] reads the whole frames
//! and the case as run; [`probes`] (the solver's probe definition, shared),
//! [`gauges`] (free-surface elevation), [`deformation`] (delta_max and
//! Delta of Section 4.1) and [`motions`] (surge, heave, pitch) write time
//! series.

pub mod accuracy;
pub mod advice;
pub mod bandwidth;
pub mod beam;
pub mod bench;
pub mod block_sparse;
pub mod body;
pub mod case;
pub mod checkpoint;
pub mod collision;
pub mod comm;
pub mod coupling;
pub mod damping;
pub mod deformation;
pub mod domain;
pub mod envelope;
pub mod fluid;
pub mod frame;
pub mod front;
pub mod gauges;
pub mod hexahedron;
pub mod kernel;
pub mod memory;
pub mod mooring;
pub mod motions;
pub mod multigrid;
pub mod neighbours;
pub mod newmark;
pub mod operators;
pub mod particle_set;
pub mod particles;
pub mod pressure;
pub mod probes;
pub mod progress;
pub mod reduce;
pub mod rigid;
pub mod run;
pub mod scene;
pub mod sections;
pub mod series;
pub mod sparse;
pub mod stability;
pub mod state;
pub mod stl;
pub mod study;
pub mod surface;
pub mod sweep;
pub mod table;
pub mod trouble;
pub mod vector;
pub mod voxel;
pub mod vtk;
pub mod waves;
