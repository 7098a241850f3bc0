"""Checks before and after a run.

- :mod:`pamsim.checks.files`: ``pamsim check``, any file pamsim reads, told apart by kind;
- :mod:`pamsim.checks.preflight`: a scenario checked before integrating (start state,
  pressures, step);
- :mod:`pamsim.checks.diagnostics`: the joint's reach, the one definition of an
  oscillation, and the loop's health after a run.
"""
