"""The FMPy-based co-simulation master (docs/architecture.md, "Layout"): a scenario file
(:mod:`orchestrator.scenario`) is resolved into a checked system of FMU instances and
connections (:mod:`orchestrator.system`), stepped by a fixed-step master algorithm
(:mod:`orchestrator.master`) that reports every step to observers (recorder, progress bar,
metrics: :mod:`orchestrator.observers`), and written to a results folder
(:mod:`orchestrator.run`). :mod:`orchestrator.inprocess` steps the same models without FMI,
as an independent second implementation of the paper's loop.

Command line: ``python -m orchestrator run|list|describe|build`` (:mod:`orchestrator.cli`).
"""
