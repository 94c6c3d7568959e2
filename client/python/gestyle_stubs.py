#!/usr/bin/env python3
"""Generates gestyle's gRPC stubs from proto/gestyle/v1/gestyle.proto into a
package directory, with the generated import fixed for a subpackage:

    gestyle_stubs.py OUT_DIR      # writes OUT_DIR/gestyle_pb2{,_grpc}.py

The package build (setup.py, build_py) and the CMake target
gestyle_python_client both call generate(); the stubs are never committed.

The compiler: $GESTYLE_PROTOC with $GESTYLE_GRPC_PYTHON_PLUGIN, else
protoc and grpc_python_plugin from PATH (Debian's protobuf-compiler and
protobuf-compiler-grpc: the same protobuf release as python3-protobuf),
else grpc_tools.protoc (pip's grpcio-tools; Debian 12's python3-grpc-tools
1.14 predates proto3 `optional` and cannot compile this proto). The proto
is found at $GESTYLE_PROTO_DIR, else ../../proto from this file.
"""

import importlib.util
import os
import re
import shutil
import subprocess
import sys
import tempfile
from typing import List

HERE = os.path.dirname(os.path.abspath(__file__))
PROTO = "gestyle/v1/gestyle.proto"  # its import path: package gestyle.v1
STUBS = ("gestyle_pb2.py", "gestyle_pb2_grpc.py")


def proto_root() -> str:
    root = os.environ.get("GESTYLE_PROTO_DIR") or os.path.join(
        HERE, os.pardir, os.pardir, "proto")
    root = os.path.normpath(root)
    if not os.path.isfile(os.path.join(root, PROTO)):
        raise RuntimeError(
            f"gestyle_stubs: {os.path.join(root, PROTO)} not found: build from "
            "the gestyle source tree (client/python) or set GESTYLE_PROTO_DIR "
            "to the directory holding gestyle/v1/gestyle.proto")
    return root


def _compilers(out: str) -> List[List[str]]:
    """Command prefixes to try, best first."""
    found = []
    protoc = os.environ.get("GESTYLE_PROTOC") or shutil.which("protoc")
    plugin = (os.environ.get("GESTYLE_GRPC_PYTHON_PLUGIN") or
              shutil.which("grpc_python_plugin"))
    if protoc and plugin:
        found.append([protoc, f"--plugin=protoc-gen-grpc_python={plugin}",
                      f"--grpc_python_out={out}"])
    if importlib.util.find_spec("grpc_tools") is not None:
        found.append([sys.executable, "-m", "grpc_tools.protoc",
                      f"--grpc_python_out={out}"])
    if not found:
        raise RuntimeError(
            "gestyle_stubs: no proto compiler: install protoc and "
            "grpc_python_plugin (apt-get install protobuf-compiler "
            "protobuf-compiler-grpc) or grpcio-tools, or set GESTYLE_PROTOC "
            "and GESTYLE_GRPC_PYTHON_PLUGIN")
    return found


def _fix_imports(grpc_text: str) -> str:
    """The generated service module imports its messages as the top-level
    package gestyle.v1; inside gestyle._proto they sit beside it."""
    fixed, count = re.subn(
        r"^from gestyle\.v1 import gestyle_pb2 as ", "from . import gestyle_pb2 as ",
        grpc_text, flags=re.MULTILINE)
    if count != 1:
        raise RuntimeError("gestyle_stubs: gestyle_pb2_grpc.py does not import "
                           "gestyle.v1.gestyle_pb2 once as expected; the "
                           "import fix needs updating for this compiler")
    return fixed


def generate(out_dir: str) -> List[str]:
    """Writes the stubs into out_dir (created); returns their paths.
    RuntimeError with the compiler's message when it fails."""
    root = proto_root()
    os.makedirs(out_dir, exist_ok=True)
    errors = []
    with tempfile.TemporaryDirectory(prefix="gestyle-stubs-") as tmp:
        for prefix in _compilers(tmp):
            command = prefix + [f"--proto_path={root}", f"--python_out={tmp}",
                                os.path.join(root, PROTO)]
            run = subprocess.run(command, capture_output=True, text=True)
            generated = os.path.join(tmp, "gestyle", "v1")
            if run.returncode == 0 and all(
                    os.path.isfile(os.path.join(generated, s)) for s in STUBS):
                break
            errors.append(f"{' '.join(command)}: exit {run.returncode}: "
                          f"{run.stderr.strip()}")
        else:
            raise RuntimeError("gestyle_stubs: generating the stubs failed:\n" +
                               "\n".join(errors))
        with open(os.path.join(generated, STUBS[0]), encoding="utf-8") as f:
            messages = f.read()
        if re.search(r"^(from|import) gestyle\b", messages, re.MULTILINE):
            raise RuntimeError("gestyle_stubs: gestyle_pb2.py imports another "
                               "gestyle module; the import fix needs updating")
        with open(os.path.join(generated, STUBS[1]), encoding="utf-8") as f:
            service = _fix_imports(f.read())
        paths = []
        for name, text in zip(STUBS, (messages, service)):
            path = os.path.join(out_dir, name)
            with open(path, "w", encoding="utf-8") as f:
                f.write(text)
            paths.append(path)
    return paths


def main(argv: List[str]) -> int:
    if len(argv) != 2:
        print(f"usage: {argv[0]} OUT_DIR", file=sys.stderr)
        return 2
    try:
        generate(argv[1])
    except RuntimeError as e:
        print(e, file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
