"""The campaign layer's one exception type."""

from __future__ import annotations

from hil.errors import HilError


class CampaignError(HilError):
    """A campaign that cannot run (bad spec, a results folder of another campaign, no cluster)."""
