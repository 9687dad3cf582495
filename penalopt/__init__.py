"""penalopt: robust design optimisation of closed-loop mechanisms.

The penalised objective extends a mechanism's objective past the border of
its assembly domain (Newton–Raphson closure, conditioning of J_v, design
constraints) so that any optimiser sees a finite function everywhere.
"""

__version__ = "0.1.0"
