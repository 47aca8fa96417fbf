"""Synthetic field campaigns (demo and test data) in the campaign format.

``generate_campaign(out_dir, seed=0, preset="demo")`` writes a campaign; see
:mod:`autoseg.synth.campaign`. ``python -m autoseg.synth OUT --seed 0 --preset demo`` does the same
from the command line.
"""

from autoseg.synth.campaign import PRESETS, Preset, generate_campaign

__all__ = ["PRESETS", "Preset", "generate_campaign"]
