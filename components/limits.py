"""Upper bounds of the integer and size parameters, in one place (docs/reliability.md,
"Parameter bounds").

Each is checked where the model takes the value, before anything is allocated or built
(``components.checks.integer(..., maximum=...)``); the FMUs declare it as the variable's
``max`` in their model description (so any master can see it, and this project's refuses a
scenario beyond it before any FMU is loaded), and refuse a larger value set by a host. The
bounds keep each allocation below about a gigabyte and each FMU's initialisation below a
minute, with a wide margin over the values the paper and the studies use (in brackets: the
defaults).
"""
from __future__ import annotations

SUBSTEPS = 1000            # RK4 sub-steps per step of the vehicle and the EKF [10, 5]: each is
#                            a stage of the compiled step function
NMPC_SUBSTEPS = 20         # RK4 sub-steps per shooting interval [1]: each is in the NLP's graph
STRIPS = 100               # hull strips of the pitch moment M_E [8]: arrays of strips x components
WAVE_COMPONENTS = 4096     # resampled sea components [0: the measured bins, about 100]
RECORD_LENGTH = 3600.0     # s, the DSWP's buoy record [60]
RECORD_SAMPLES = 36_000    # record_length / dt [600]
OVERSAMPLING = 16          # the least-squares frequency grid's refinement [2]
LS_ELEMENTS = 2 ** 25      # the least-squares design matrix, samples x 2 frequencies (256 MB) [64 800]
UPDATE_INTERVAL = 36_000   # steps between two spectrum estimates [1] (a record of samples)
LAG_STEPS = 50             # steps of the controllers' lag compensation [0]
MAX_ITER = 100_000         # solver iterations [-1: the solver's default, 100]
STUDY_WORKERS = 256        # local Dask worker processes of a study [the number of cores]
