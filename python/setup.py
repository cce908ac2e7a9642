"""The pelletdem Python package: a client of pelletdemd and readers of its HDF5 results.

`pip install ./python` (offline on Debian 12, in a virtual environment made with
--system-site-packages, against Debian's python3-grpcio and python3-protobuf): the gRPC stubs
are generated at build time from ../proto with Debian's protoc and grpc_python_plugin
(protobuf-compiler-grpc), so they always match the server's schema.
"""
import os
import shutil
import subprocess

from setuptools import setup
from setuptools.command.build_py import build_py

HERE = os.path.dirname(os.path.abspath(__file__))
PROTO = os.path.join(HERE, "..", "proto")
PROTOS = ["pelletdem/v1/scenario.proto", "pelletdem/v1/service.proto"]


def generate_stubs(out_dir):
    """Writes pelletdem/v1/*_pb2*.py under out_dir from ../proto."""
    protoc = os.environ.get("PROTOC") or shutil.which("protoc")
    plugin = os.environ.get("GRPC_PYTHON_PLUGIN") or shutil.which("grpc_python_plugin")
    if not protoc or not plugin:
        raise SystemExit("pelletdem: protoc and grpc_python_plugin are needed to build the stubs "
                         "(Debian: apt-get install protobuf-compiler protobuf-compiler-grpc)")
    if not os.path.isdir(PROTO):
        raise SystemExit(f"pelletdem: no proto folder at {PROTO} (build from the repository's python/)")
    subprocess.run([protoc, "-I", PROTO, "--python_out=" + out_dir, "--grpc_out=" + out_dir,
                    "--plugin=protoc-gen-grpc=" + plugin, *PROTOS], check=True)
    with open(os.path.join(out_dir, "pelletdem", "v1", "__init__.py"), "w") as f:
        f.write('"""The pelletdem.v1 gRPC stubs, generated from proto/ when the package was built."""\n')


class BuildWithStubs(build_py):
    def run(self):
        super().run()
        generate_stubs(self.build_lib)


def version():
    # the solver's version (CMake's project version), so that the package names the schema it was
    # built from
    with open(os.path.join(HERE, "..", "CMakeLists.txt")) as f:
        for line in f:
            if "project(pelletdem" in line and "VERSION" in line:
                return line.split("VERSION")[1].split()[0].strip(")")
    return "0"


setup(
    name="pelletdem",
    version=version(),
    description="Client of the pelletdem DEM service (pelletdemd) and readers of its HDF5 results",
    packages=["pelletdem"],
    python_requires=">=3.9",
    # Debian's python3-grpcio and python3-protobuf (and python3-h5py, python3-numpy for the
    # readers) are what it is tested against; none is downloaded
    install_requires=[],
    cmdclass={"build_py": BuildWithStubs},
)
