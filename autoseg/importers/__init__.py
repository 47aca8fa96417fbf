"""Importers: flight logs and datasets -> campaign folders (docs/importers.md).

Each module reads one source into an :class:`~autoseg.importers._campaign.ImportedCampaign`
(poses already in autoseg's conventions, docs/conventions.md); :func:`write_campaign` writes it
atomically. ``autoseg import <kind> ... --out CAMPAIGN`` is the command line over them.
"""

from autoseg.importers._campaign import (
    ImportedCampaign,
    ImportedFrame,
    ImportedTrajectory,
    ImportInputError,
    default_sources,
    local_sources,
    write_campaign,
)

__all__ = [
    "ImportInputError",
    "ImportedCampaign",
    "ImportedFrame",
    "ImportedTrajectory",
    "default_sources",
    "local_sources",
    "write_campaign",
]
