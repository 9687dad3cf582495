"""SMS-EMOA through pymoo (Beume, Naujoks & Emmerich 2007): few evaluations per generation.

Each generation asks for ``n_offsprings`` designs (default 4, instead of NSGA-II's
whole population) and keeps the population by non-dominated rank, then by each
design's exclusive hypervolume: the front's spread follows the measure penalopt
reports. Suited to expensive models, where a budget of a few hundred
evaluations must go a long way. The loop, the seeding and the replay are
NSGA-II's (nsga2.py).
"""

from __future__ import annotations

import numpy as np
from pydantic import Field

from .base import register
from .nsga2 import MOEAOptions, PymooMOEA


class SMSEMOAOptions(MOEAOptions):
    n_offsprings: int | None = Field(4, ge=1, description="designs asked per generation (steady state: few)")


@register
class SMSEMOA(PymooMOEA):
    name = "smsemoa"
    Options = SMSEMOAOptions

    def algorithm(self, sampling: np.ndarray):
        from pymoo.algorithms.moo.sms import SMSEMOA as PymooSMSEMOA

        o = self.options
        return PymooSMSEMOA(pop_size=o.pop_size, n_offsprings=o.n_offsprings, sampling=sampling, **self.operators())
