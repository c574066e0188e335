"""Campaigns: many seeded runs of scenario variants on dask.distributed.

A campaign sits above the runner: :mod:`.variants` turns a campaign file into plain
argument sets (:mod:`.checks` validates it without enumerating it), :mod:`.execute` starts
or reaches a cluster (an embedded ``LocalCluster`` or one by address), :mod:`.dispatch`
sends the runs in batches and bounds every wait, :mod:`.task` runs them in a worker and
returns their rows, :mod:`.store` appends the rows to the results folder in one declared
schema (:mod:`.schema`), :mod:`.report` summarises them. Nothing below
the runner knows that a campaign exists. See ``docs/campaigns.md``.
"""

from wmr_hil.campaign.variants import Campaign, load_campaign

__all__ = ["Campaign", "load_campaign"]
