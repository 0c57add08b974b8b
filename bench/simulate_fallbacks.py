"""Replay the ranked policy's fallback order on a per-view study (``bench/study_sources.py``'s sources.csv).

Each view of the study has every source's outcome (ranked choice, flat face, face, part grasp) and the ranked
score, so the policy "flat face where the score is below ``--flat-below``, else the face grasp where it is
below ``--face-below``, else the part grasp where it is below ``--part-below``, else the ranked choice" can be
replayed without running it: the FC and robust-FC means per object, then over objects (as Table I's mean
row). ``--faces-from CSV`` takes the face sources that another study of the same views has (a run with other
``FaceConfig`` options and ``--sources flat_face,face`` or ``--sources strip``; repeat it to merge several),
``--parts-from CSV`` the part source (other ``SliceConfig`` options and ``--sources part``).

With ``--source-choice`` the replay is that of ``RankingConfig.source_choice``: every fallback below its
threshold competes with the ranked choice by the quality network's logit of its pose after AVPP (the study's
``*_net`` columns) plus ``--bias SOURCE=OFFSET``; where none is free, the first fallback as without it.
``--parts-enough T`` replays ``source_parts_below``: the part (and wall) grasp competes only where the best
of the others is below ``T``; ``--fallbacks flat_face,face,part,wall`` adds the wall grasp (its columns
from a study with ``--sources wall``, merged by ``--parts-from``).

    python -m bench.simulate_fallbacks OUT/sources.csv --face-below 5 15
    python -m bench.simulate_fallbacks OUT/sources.csv --face-below 15 --source-choice --bias part=-1
"""

from __future__ import annotations

import argparse
import csv
import math
from collections import defaultdict
from pathlib import Path

#: the columns each source has in a study (``bench/study_sources.py``)
SOURCE_FIELDS = ("has", "fc", "rfc", "fail", "net", "sil")
FACE_SOURCES, PART_SOURCES = ("flat_face", "face", "strip"), ("part", "wall")
#: the sources in the policy's order and their thresholds; a study without wall grasps has no ``wall_has``
ORDER = (("flat_face", "flat_below"), ("face", "face_below"), ("strip", "face_below"), ("part", "part_below"),
         ("wall", "face_below"))
LAZY = ("part", "wall")  # made only where the others are below ``--parts-enough``


def read_rows(path: Path, faces_from: Path | list[Path] | None = None, parts_from: Path | None = None
              ) -> list[dict]:
    """The study's rows, the face sources' columns (flat face, face, strip) replaced by those that
    ``faces_from`` has (one study or several, applied in order) and the part source's by those of
    ``parts_from`` (studies of the same objects and views, e.g. with other ``--face`` or ``--part`` options
    and ``--sources``)."""
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    faces = [faces_from] if isinstance(faces_from, Path) else list(faces_from or [])
    merges = [(p, FACE_SOURCES) for p in faces] + [(parts_from, PART_SOURCES)]
    for other_path, sources in merges:
        if other_path is None:
            continue
        with open(other_path, newline="") as f:
            other = {(r["object"], r["view"]): r for r in csv.DictReader(f)}
        for r in rows:
            o = other[(r["object"], r["view"])]
            r.update({f"{s}_{k}": o[f"{s}_{k}"] for s in sources for k in SOURCE_FIELDS if f"{s}_{k}" in o})
    return rows


def _over_objects(per_object: dict[str, list[tuple[float, float]]]) -> tuple[float, float]:
    """``(FC %, robust FC %)``: each object's mean over its views, then the mean over objects."""
    means = [tuple(sum(v[i] for v in vals) / len(vals) for i in range(2)) for vals in per_object.values()]
    return tuple(100.0 * sum(m[i] for m in means) / len(means) for i in range(2))  # type: ignore[return-value]


def replay(rows: list[dict], flat_below: float, face_below: float, part_below: float) -> tuple[float, float]:
    """``(FC %, robust FC %)`` of the policy with these thresholds (per-object means, then over objects)."""
    limits = {"flat_below": flat_below, "face_below": face_below, "part_below": part_below}
    per_object: dict[str, list[tuple[float, float]]] = defaultdict(list)
    for r in rows:
        source = "ranked"
        for name, limit in ORDER:
            if int(r.get(f"{name}_has", 0)) and float(r["score"]) < limits[limit]:
                source = name
                break
        per_object[r["object"]].append((float(r[f"{source}_fc"]), float(r[f"{source}_rfc"])))
    return _over_objects(per_object)


def replay_choice(rows: list[dict], flat_below: float, face_below: float, part_below: float,
                  bias: dict[str, float], parts_enough: float = math.inf,
                  sources: tuple[str, ...] = ("flat_face", "face", "part"),
                  walls_enough: float | None = None) -> tuple[float, float]:
    """``(FC %, robust FC %)`` of the source choice (see the module doc) with these thresholds and biases,
    the fallbacks ``sources`` competing (add ``"wall"`` for the wall grasp, from ``--parts-from``); with
    ``walls_enough`` the wall grasp is made only where the best of all the others is below it."""
    limits = {"flat_below": flat_below, "face_below": face_below, "part_below": part_below}
    per_object: dict[str, list[tuple[float, float]]] = defaultdict(list)
    for r in rows:
        options = [("ranked", float(r["ranked_net"]))]
        for name, limit in ORDER:
            if name == "wall" and walls_enough is not None:
                if max(v for _, v in options) >= walls_enough:
                    continue  # not made
            elif name in LAZY and max(v for n, v in options if n not in LAZY) >= parts_enough:
                continue  # not made
            if name not in sources or not int(r.get(f"{name}_has", 0)):
                continue
            if float(r["score"]) < limits[limit]:
                options.append((name, float(r[f"{name}_net"]) + bias.get(name, 0.0)))
        values = [v if math.isfinite(v) else -math.inf for _, v in options]
        if any(math.isfinite(v) for v in values):
            source = options[max(range(len(values)), key=values.__getitem__)][0]
        else:
            source = options[min(1, len(options) - 1)][0]
        per_object[r["object"]].append((float(r[f"{source}_fc"]), float(r[f"{source}_rfc"])))
    return _over_objects(per_object)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("sources", type=Path)
    ap.add_argument("--faces-from", type=Path, action="append", default=[],
                    help="face sources' columns from another study (repeat: applied in order)")
    ap.add_argument("--parts-from", type=Path, help="the part source's columns from another study")
    ap.add_argument("--flat-below", type=float, nargs="+", default=[1e9])
    ap.add_argument("--face-below", type=float, nargs="+", default=[5.0])
    ap.add_argument("--part-below", type=float, nargs="*", default=[], help="default: the face threshold")
    ap.add_argument("--source-choice", action="store_true", help="replay RankingConfig.source_choice")
    ap.add_argument("--bias", action="append", default=[], metavar="SOURCE=OFFSET",
                    help="with --source-choice: a source's offset (flat_face, face, part)")
    ap.add_argument("--fallbacks", default="flat_face,face,part",
                    help="with --source-choice: the competing sources (comma list; add wall)")
    ap.add_argument("--walls-enough", type=float, nargs="+", default=[None],
                    help="with --source-choice: RankingConfig.source_walls_below (several: a sweep)")
    ap.add_argument("--parts-enough", type=float, default=math.inf,
                    help="with --source-choice: RankingConfig.source_parts_below")
    a = ap.parse_args()
    bias = {k: float(v) for k, v in (kv.split("=", 1) for kv in a.bias)}
    rows = read_rows(a.sources, a.faces_from, a.parts_from)
    print(f"{len(rows)} views; flat_below face_below part_below: FC % / robust FC %")
    for flat in a.flat_below:
        for face in a.face_below:
            for part in a.part_below or [face]:
                for walls in a.walls_enough:
                    fc, rfc = (replay_choice(rows, flat, face, part, bias, a.parts_enough,
                                             tuple(a.fallbacks.split(",")), walls) if a.source_choice
                               else replay(rows, flat, face, part))
                    label = "" if walls is None else f" walls<{walls:g}"
                    print(f"{flat:g} {face:g} {part:g}{label}: {fc:.1f} / {rfc:.1f}")


if __name__ == "__main__":
    main()
