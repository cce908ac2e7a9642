#!/usr/bin/env bash
# ctest fixture of the Slurm tests: starts (or stops) the one-machine cluster of
# deploy/slurm/local-cluster.sh in DIR. Without the Slurm packages it says so and succeeds: the
# tests then skip themselves with the same message (CI installs the packages).
#   cluster_fixture.sh start|stop DIR
set -uo pipefail
here=$(cd "$(dirname "$0")" && pwd)
script=$here/../../deploy/slurm/local-cluster.sh
# ports of their own: a cluster started by hand on the script's default ports may be running
export PELLETDEM_SLURM_PORT=${PELLETDEM_SLURM_PORT:-16827}
"$script" "$1" --dir "$2"
rc=$?
if [ $rc -eq 2 ]; then
  echo "SKIP: the Slurm packages are missing (deploy/install-deps.sh installs them); the Slurm tests skip"
  exit 0
fi
exit $rc
