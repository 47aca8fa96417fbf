"""Generate the campaigns the refiner and confidence measurements use (docs/results.md).

* ``demo``: the campaign ``make demo`` labels (seed 0, Kentucky River near Frankfort, KY);
* ``other``: another seed (7) and site (the Ohio River at Madison, IN), same preset;
* ``tune``: a third seed (11) and site (the Green River near Bowling Green, KY), 3 x 12 frames,
  for fitting and tuning only (``bench/fit_confidence.py``); no reported figure comes from it.

    .venv/bin/python bench/generate_campaigns.py demo /tmp/h10/demo
"""

from __future__ import annotations

import argparse

from autoseg.synth import generate_campaign
from autoseg.synth.world import Site

SITES = {
    "demo": (0, None, None),
    "other": (
        7,
        Site(
            name="ohio-river-madison",
            lat=38.7359,
            lon=-85.3797,
            geoid_height_m=-32.2,
            river_level_m=139.0,
        ),
        None,
    ),
    "tune": (
        11,
        Site(
            name="green-river-bowling-green",
            lat=37.0,
            lon=-86.45,
            geoid_height_m=-31.0,
            river_level_m=125.0,
        ),
        12,
    ),
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("which", choices=sorted(SITES))
    parser.add_argument("out")
    args = parser.parse_args()
    seed, site, frames = SITES[args.which]
    path = generate_campaign(args.out, seed=seed, preset="demo", site=site, frames=frames)
    print(f"campaign written to {path}")


if __name__ == "__main__":
    main()
