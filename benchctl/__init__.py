"""benchctl: protocols, a nonlinear simulator, recording and analysis for the pneumatic vane-motor servo bench.

Section, equation, figure and table numbers cited as "thesis §3.2.2", "eq. 3.17" throughout the
package refer to the thesis the bench and its model come from: reference [T] in ``docs/model.md``.
The contracts (commands, exit codes, run folders, signals) are in ``docs/architecture.md``.
"""

__version__ = "0.1.0"
