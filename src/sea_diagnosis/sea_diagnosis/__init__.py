"""Diagnosis of the sim-to-real gap (thesis sec. 6.9, ch. 7): where, which, how far.

Pure Python (no ROS).  Modules, in the order a diagnosis uses them:

data        a recorded run (bag or in-memory record) as signals + re-simulation inputs
runner      compiled re-simulation: plant + driver calibration + controller (+ delay)
compare     band-limited bench-vs-model residuals, noise floor, effective samples
lines       gain/phase at the excited lines, bench-vs-model line errors
locate      where: causal chain, links, frequency, regimes
candidates  the library of candidate effects and component mismatches
fitting     bounded 1-D/2-D parameter search, uncertainty, likelihood
engine      the diagnosis: split, nominal, candidates, forward selection, verdict
ambiguity   look-alike candidates and the experiments that separate them
calibrate   joint grey-box fit on healthy runs -> calibrated profile (calibrate, then diagnose)
report      Markdown + JSON + plots
validation  harness: withheld effects, blind diagnosis, scores
"""

from .candidates import CANDIDATES, Candidate, ParamDef, candidate_names
from .data import BenchRun, from_record, load_bag
from .engine import Diagnosis, DiagnosisOptions, diagnose
from .errors import DiagnosisError

__all__ = ['CANDIDATES', 'BenchRun', 'Candidate', 'Diagnosis', 'DiagnosisError',
           'DiagnosisOptions', 'ParamDef', 'candidate_names', 'diagnose', 'from_record',
           'load_bag']
