"""What every gestyle.v1 call shares: the generated stubs, a failed call's
error (GestyleError) and the metadata naming a call's style."""

import grpc

try:
    from ._proto import gestyle_pb2 as pb
    from ._proto import gestyle_pb2_grpc as pb_grpc
except ImportError as e:
    raise ImportError(
        "gestyle: the generated gRPC stubs (gestyle._proto.gestyle_pb2) are "
        "missing: install the package with pip (its build generates them) "
        "or build the CMake target gestyle_python_client and use "
        f"<build>/client/python ({e})") from None

# Metadata naming a call's style, for a proxy hashing on it (ring_hash in
# deploy/k8s/envoy) so a style's calls meet the replica holding its bank.
STYLE_ID_HEADER = "x-gestyle-style-id"


class GestyleError(Exception):
    """A failed call: `code` is the gRPC status code name (e.g. NOT_FOUND)."""

    def __init__(self, rpc: str, code: str, message: str):
        super().__init__(f"{rpc}: {code}: {message}")
        self.rpc = rpc
        self.code = code
        self.message = message


def _error(rpc: str, e: grpc.RpcError) -> GestyleError:
    code = e.code().name if hasattr(e, "code") and e.code() else "UNKNOWN"
    details = e.details() if hasattr(e, "details") else str(e)
    return GestyleError(rpc, code, details or "")

