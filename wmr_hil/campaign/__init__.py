"""Campaigns: many seeded runs of scenario variants on dask.distributed.

A campaign sits above the runner: :mod:`.variants` turns a campaign file into plain
argument sets, :mod:`.execute` maps them over a cluster (an embedded ``LocalCluster`` or
one by address), :mod:`.task` runs one in a worker and returns its row, :mod:`.store`
appends the rows to the results folder, :mod:`.report` summarises them. Nothing below
the runner knows that a campaign exists. See ``docs/campaigns.md``.
"""

from wmr_hil.campaign.variants import Campaign, load_campaign

__all__ = ["Campaign", "load_campaign"]
