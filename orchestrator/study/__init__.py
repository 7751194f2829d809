"""Studies: the paper's matrix of sea states x controllers (Section "Results") over many
wave-phase and noise seeds, run on Dask distributed, with a report (docs/architecture.md,
"Study execution").

Modules (no import cycle; each imports only those above it):

* :mod:`.planning` - the study file's format, selection, the plan and each run's job;
* :mod:`.worker` - what a Dask worker does with a job (FMU cache, one process per run);
* :mod:`.execution` - the client: executor, streaming results, study.json, progress, faults;
* :mod:`.statistics` - means with Student t intervals, paired reductions, Wilson rates;
* :mod:`.results` - a study folder's runs as the report reads them;
* :mod:`.figures` - the report's figures; :mod:`.report` - the report itself;
* :mod:`.command` - ``python -m orchestrator.study`` (and ``python -m orchestrator run STUDY``).
"""
from .planning import (COST, DEFAULT_COMPARE, EXPERIMENT_KEYS, LABELS, MAX_SEEDS, Comparison, Controller,  # noqa: F401
                       RunSpec, Study, StudyError, StudyInterrupted, fmu_content_hash, fmu_names, fmu_source_hash,
                       is_study, load, parse, parse_run, plan, prepare_fmus, run_record, scenario_data, select, task)
from .execution import StudyOutcome, run_study  # noqa: F401
from .command import cli_run, main  # noqa: F401
