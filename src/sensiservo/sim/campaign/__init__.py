"""Monte Carlo campaigns: many initial poses, every method from each, nothing lost.

One module per job:

- :mod:`.config` -- what a campaign is (:class:`CampaignConfig`) and its ``campaign.json``;
- :mod:`.grid` -- initial poses on a convergence-domain grid (the rotation study);
- :mod:`.trials` -- trial ``i`` from ``(campaign seed, i)`` only (pose, errors, noise seed);
- :mod:`.rows` -- the results file's schema; every outcome from a :class:`~sensiservo.sim.summary.RunSummary`;
- :mod:`.engines` -- a unit of work trial by trial, or a batch of trials on the batched engine;
- :mod:`.backends` -- serial, a local process pool, a Dask cluster (:func:`execute`);
- :mod:`.results` -- ``results.csv``: appended, resumed, read back (as typed columns), finalized;
- :mod:`.columns` -- the rows as typed columns (numpy arrays), what the summary and figures read;
- :mod:`.stats` -- per-method statistics with Wilson intervals (the summary of a results file);
- :mod:`.studies` -- robustness studies, the rotation study, the plan of a command.

Results: ``results.csv`` in the output folder, one row per trial x method (columns
:data:`CSV_FIELDS`), appended (and flushed) as each trial finishes; ``campaign.json`` holds the
configuration. A campaign that was interrupted is resumed from the folder: only the trials
without a complete set of rows run again. A method that raises is recorded as ``failed`` with
its error and the campaign goes on. When the campaign completes the CSV is rewritten sorted by
trial and method, so the same campaign gives the same file on any backend (except the
``elapsed_s`` column, wall time).
"""

from .backends import MAX_SOLO_CRASHES, check_scheduler, execute
from .config import CampaignConfig, CampaignError
from .engines import ENGINES, batchable, default_engine, run_trial, run_trial_batch, run_unit
from .grid import DomainGrid
from .results import (
    CONFIG_FILE,
    RESULTS_FILE,
    finalize,
    load_config,
    open_campaign,
    read_columns,
    read_results,
)
from .columns import Columns
from .rows import CSV_FIELDS, failed_rows
from .stats import method_stats, summarize, wilson_interval
from .studies import STUDIES, STUDY_GROUPS, study_configs
from .trials import Trial, TrialBatch, make_trial, trial_scenario

__all__ = [
    "method_stats",
    "summarize",
    "wilson_interval",
    "CSV_FIELDS",
    "CONFIG_FILE",
    "RESULTS_FILE",
    "CampaignConfig",
    "CampaignError",
    "DomainGrid",
    "Trial",
    "make_trial",
    "trial_scenario",
    "run_trial",
    "run_trial_batch",
    "run_unit",
    "TrialBatch",
    "batchable",
    "ENGINES",
    "default_engine",
    "MAX_SOLO_CRASHES",
    "failed_rows",
    "open_campaign",
    "execute",
    "finalize",
    "read_results",
    "read_columns",
    "Columns",
    "load_config",
    "check_scheduler",
    "STUDIES",
    "STUDY_GROUPS",
    "study_configs",
]
