"""Hand models: kinematic tree, collision geometry, GCP frame and closing motion of end-effectors.

Hands are described by YAML files (schema in :mod:`shared.hands.description`); ``panda`` and
``three_finger`` ship in ``shared/hands/data``.
"""

from shared.hands.description import HandDescription, parse_hand_yaml, read_hand_file
from shared.hands.hand import Finger, Hand, Pad
from shared.hands.registry import list_hands, load_hand

__all__ = [
    "Finger",
    "Hand",
    "HandDescription",
    "Pad",
    "list_hands",
    "load_hand",
    "parse_hand_yaml",
    "read_hand_file",
]
