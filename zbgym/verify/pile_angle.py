"""The angle of repose of a LAMMPS pile, measured as the repose bench measures its own
(zbgym.benches.silhouette, four azimuths): the last line of `zbgym export lammps --bench
repose`'s deck runs it on the deck's final.dump and prints

    zbgym-observable angle_of_repose_deg 18.42

    python -m zbgym.verify.pile_angle final.dump [RADIUS_M]

The dump's fifth column, where it has one, gives each sphere's radius (a fill of several sizes);
RADIUS_M gives one radius for all.
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np


def pile_angle(dump_text: str, radius: float | None = None) -> float:
    from ..benches import silhouette
    from .lammps import read_dump

    rows = read_dump(dump_text)
    if radius is None:
        if rows.shape[1] < 5:
            raise ValueError("pile_angle: the dump has no radius column (id x y z radius); give RADIUS_M")
        radius = rows[:, 4]
    return float(np.mean([v.angle_deg for v in silhouette.measure(rows[:, 1:4], radius)]))


def main(argv=None) -> int:
    args = sys.argv[1:] if argv is None else argv
    if len(args) not in (1, 2):
        print("usage: python -m zbgym.verify.pile_angle final.dump [RADIUS_M]", file=sys.stderr)
        return 2
    angle = pile_angle(Path(args[0]).read_text(), float(args[1]) if len(args) == 2 else None)
    print(f"zbgym-observable angle_of_repose_deg {angle:.12g}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
