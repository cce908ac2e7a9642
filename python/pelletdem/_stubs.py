"""The gRPC stubs: generated into the package when it was built (setup.py); when the package is
used from the repository's source tree instead (PYTHONPATH=python), generated once per process
from the repository's proto/ into a temporary folder that joins the package's path."""
import os
import shutil
import subprocess
import sys
import tempfile


def _generate_from_source():
    import pelletdem
    proto = os.path.normpath(os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "proto"))
    protoc = os.environ.get("PROTOC") or shutil.which("protoc")
    plugin = os.environ.get("GRPC_PYTHON_PLUGIN") or shutil.which("grpc_python_plugin")
    if not (os.path.isdir(proto) and protoc and plugin):
        raise ImportError("pelletdem: the package has no gRPC stubs (install it with `pip install ./python`, "
                          "or have protoc, grpc_python_plugin and the repository's proto/ next to it)")
    out = tempfile.mkdtemp(prefix="pelletdem-stubs-")
    subprocess.run([protoc, "-I", proto, "--python_out=" + out, "--grpc_out=" + out,
                    "--plugin=protoc-gen-grpc=" + plugin,
                    "pelletdem/v1/scenario.proto", "pelletdem/v1/service.proto"], check=True)
    open(os.path.join(out, "pelletdem", "v1", "__init__.py"), "w").close()
    pelletdem.__path__.append(os.path.join(out, "pelletdem"))


try:
    from pelletdem.v1 import scenario_pb2, service_pb2, service_pb2_grpc  # noqa: F401
except ImportError:
    sys.modules.pop("pelletdem.v1", None)
    _generate_from_source()
    from pelletdem.v1 import scenario_pb2, service_pb2, service_pb2_grpc  # noqa: F401,E402
