#!/usr/bin/env bash
# Installs every Debian 12 package that pelletdem's build, tests and tools need.
# Idempotent; run as root (or with sudo) on a bare Debian 12 machine.
set -euo pipefail
PKGS=(
  build-essential cmake ninja-build pkg-config git
  libgrpc++-dev libgrpc-dev protobuf-compiler-grpc libprotobuf-dev protobuf-compiler
  libeigen3-dev libhdf5-dev hdf5-tools libspdlog-dev libfmt-dev libgtest-dev libgmock-dev
  libcli11-dev libbenchmark-dev nlohmann-json3-dev
  gnuplot-nox  # pelletdem plot (Figures 7 and 8)
  chromium python3-pil  # tests/python/test_report.py: the report opened in headless Chromium, its screenshot read
  openssl  # the TLS test makes its own certificate
  clang libclang-rt-14-dev  # tests/fuzz: libFuzzer, ASan, UBSan over the scenario JSON (runtimes: -rt-)
  liggghts  # bench/compare-liggghts.sh: the LIGGGHTS-PUBLIC baseline (pulls Open MPI)
  python3 python3-grpcio python3-protobuf python3-h5py python3-numpy python3-matplotlib
  python3-meshio  # tests: an independent XDMF reader of the snapshots (VTK's own readers: python3-paraview below, which conflicts with python3-vtk9)
  paraview python3-paraview  # tests/python/test_paraview.py: pvpython and pvbatch open the snapshots; its vtkmodules read them in test_snapshots.py
  xvfb xauth  # xvfb-run: Debian's pvbatch renders through X only (the test's and docs' pictures)
  python3-venv python3-setuptools python3-wheel  # pip install ./python (tests/python/test_package.py)
  slurmctld slurmd slurm-client slurm-wlm-basic-plugins munge  # --executor slurm, deploy/slurm/local-cluster.sh
)
SUDO=""
if [ "$(id -u)" != 0 ]; then SUDO=sudo; fi
missing=()
for p in "${PKGS[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -eq 0 ]; then
  echo "install-deps: all ${#PKGS[@]} packages present"
  exit 0
fi
echo "install-deps: installing ${missing[*]}"
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq
$SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
