#!/usr/bin/env bash
# The MPI tests (issue 10), where Open MPI is present: builds mps-fem with
# the `mpi` feature into target/mpi (or $CARGO_TARGET_DIR) and runs tests/mpi.rs, which launches
# `mpirun -np 2` and `-np 3` against one process. Installs Open MPI and
# libclang from Debian's packages when they are missing and apt-get can.
# The default suite (tests/run.sh) needs none of this.
set -euo pipefail
cd "$(dirname "$0")/.."
if ! command -v mpirun >/dev/null || ! command -v mpicc >/dev/null; then
    if command -v apt-get >/dev/null && [ "$(id -u)" = 0 ]; then
        apt-get install -y -q openmpi-bin libopenmpi-dev libclang-dev >/dev/null
    else
        echo "error: mpirun and mpicc not found: install Open MPI (Debian: apt-get install openmpi-bin libopenmpi-dev libclang-dev)" >&2
        exit 2
    fi
fi
# Open MPI refuses root without these (containers, CI machines).
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
cargo test --release -p mps-fem --features mpi --target-dir "${CARGO_TARGET_DIR:-target/mpi}" --test mpi -- --test-threads 1 "$@"
