"""The paper's Table I (Schmidt et al., ICRA 2018, section IV) as data, and its YCB counterparts.

Read from the paper's text (``../shared/paper/``): 256 grasps per object, 300 displaced copies for the
average force closure; quality is Simox's normalised epsilon (the paper prints decimal commas).
"""

from __future__ import annotations

PAPER_COLUMNS = ("Object Name", "Grasp is valid", "Average Force Closure", "Quality", "AVPP necessary")

# object -> (valid %, average force closure %, quality, AVPP necessary %)
PAPER_TABLE_I: dict[str, tuple[float, float, float, float]] = {
    "bottle3": (82, 40, 0.12, 42),
    "salt": (94, 63, 0.29, 57),
    "oil": (91, 74, 0.19, 40),
    "hammer10": (91, 37, 0.11, 75),
    "cup": (100, 78, 0.32, 51),
    "appletea": (81, 50, 0.20, 59),
    "apple": (100, 90, 0.35, 6),
    "cheerios": (66, 12, 0.04, 89),
    "bottle4": (96, 80, 0.36, 32),
    "bottle5": (93, 82, 0.32, 22),
    "banana": (96, 43, 0.15, 53),
    "bleach": (96, 84, 0.32, 18),
    "hammer11": (93, 46, 0.10, 68),
    "spraybottle": (88, 58, 0.13, 48),
    "softcake": (66, 22, 0.11, 85),
    "hammer8": (89, 27, 0.06, 83),
    "softball": (95, 74, 0.27, 37),
    "spam12_oz": (81, 63, 0.18, 54),
    "hammer7": (89, 26, 0.06, 78),
}

# YCB object name -> the paper's objects of the same kind (the paper used the KIT / YCB-like models)
YCB_COUNTERPARTS: dict[str, tuple[str, ...]] = {
    "021_bleach_cleanser": ("bleach",),
    "011_banana": ("banana",),
    "013_apple": ("apple",),
    "065-a_cups": ("cup",),
    "054_softball": ("softball",),
    "048_hammer": ("hammer7", "hammer8", "hammer10", "hammer11"),
    "010_potted_meat_can": ("spam12_oz",),
}

# our column for each of the paper's numeric columns
OUR_COLUMN = {
    "Grasp is valid": "valid_pct",
    "Average Force Closure": "avg_force_closure_pct",
    "Quality": "quality",
    "AVPP necessary": "avpp_pct",
}


def paper_mean() -> tuple[float, float, float, float]:
    """The unweighted mean of the paper's 19 rows (valid %, average FC %, quality, AVPP %)."""
    rows = list(PAPER_TABLE_I.values())
    valid, avg_fc, quality, avpp = (round(sum(r[i] for r in rows) / len(rows), 3 if i == 2 else 1)
                                    for i in range(4))
    return valid, avg_fc, quality, avpp


def counterparts(object_name: str) -> tuple[str, ...]:
    """The paper's rows for one of our objects (by name, ``ycb-`` prefix ignored); empty when none."""
    name = object_name.removeprefix("ycb-")
    return YCB_COUNTERPARTS.get(name, ())
