"""gestyle: the Python client of the gestyle gesture-style service.

    import gestyle
    client = gestyle.Client("127.0.0.1:50051")
    bvh_text = client.stylize_clip(content="content.bvh", style="happy.bvh")

gestyle.Client wraps every call of gestyle.v1.GestyleService (see
gestyle.client; its streams run in gestyle.stream and resume on another
replica as gestyle.resume says); gestyle.bvh reads and writes BVH clips with
the frame-rate snapping of the C++ reader (gestyle.snap_fps). Clips and
streams may be on any humanoid rig the server has a profile for
(Client.rig_profiles() lists them; or a custom profile's JSON): see
Client.stylize's rig, units, up and quaternion_order. gestyle.Playout (gestyle.playout) yields a stream's
poses on their time codes at a steady rate, for a live avatar
(Client.stylize(..., playout=True)).
"""

from . import bvh
from .bvh import snap_fps
from .client import (DEFAULT_SERVER, METHODS, TLS, Client, check_strength,
                     lower_body_value, method_value, rig_options,
                     style_dir_clips)
from .resume import DEFAULT_RESUME_WINDOW, Resumed
from .rpc import GestyleError
from .stream import FLUSH, QUATERNION_ORDERS, Frame, Pose, quaternion_order_value
from .playout import PLAYOUT_MARGIN, Playout, burst_frames, playout_delay

__version__ = "0.1.0"

__all__ = [
    "Client", "DEFAULT_RESUME_WINDOW", "DEFAULT_SERVER", "FLUSH", "Frame",
    "GestyleError", "METHODS", "PLAYOUT_MARGIN", "Playout", "Pose",
    "QUATERNION_ORDERS", "Resumed", "TLS", "burst_frames",
    "bvh", "check_strength", "lower_body_value", "method_value",
    "playout_delay", "quaternion_order_value", "rig_options", "snap_fps",
    "style_dir_clips",
]


def __getattr__(name):
    # The list of rig profiles is the server's (it was copied here once).
    if name == "RIG_PROFILES":
        raise AttributeError(
            "gestyle.RIG_PROFILES is gone: the server owns its rig profiles; "
            "gestyle.Client(...).rig_profiles() lists them")
    raise AttributeError(f"module 'gestyle' has no attribute {name!r}")
