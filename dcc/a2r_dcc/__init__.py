"""The Audio2Rig DCC core: what the Maya tool and the Blender add-on share, in the standard library only.

It imports in any DCC's Python (``mayapy``, Blender's) with nothing installed: it reads the
``a2r.keys/1`` document that ``a2r animate`` prints, maps controller names onto the scene's
attributes, plans the edits (retakes of regions or frame ranges keep the animator's other keys),
runs the ``a2r`` executable, and writes deliveries for ``a2r ingest``. Each DCC's package only
translates a :class:`Plan` into its own calls.
"""

from .delivery import DeliveryError, shot_yaml, write_delivery
from .keysdoc import Channel, Key, KeysDocument, KeysError
from .names import MappingError, NameMap, Resolution, load_name_map, resolve
from .plan import CurveEdit, Plan, make_plan
from .runner import AnimateRequest, RunError, list_characters, parse_emotion_keys, run_animate
from .splice import Splice, parse_frames, retake, splice

__version__ = "0.1.0"
__all__ = [
    "AnimateRequest",
    "Channel",
    "CurveEdit",
    "DeliveryError",
    "Key",
    "KeysDocument",
    "KeysError",
    "MappingError",
    "NameMap",
    "Plan",
    "Resolution",
    "RunError",
    "Splice",
    "list_characters",
    "load_name_map",
    "make_plan",
    "parse_emotion_keys",
    "parse_frames",
    "resolve",
    "retake",
    "run_animate",
    "shot_yaml",
    "splice",
    "write_delivery",
]
