"""Transcription: a :class:`formulations.Problem` as a solvable model.

:mod:`.nlp` builds the relaxed NLP (multiple shooting in CasADi; the result of a solve in
:mod:`.nlp_result`), :mod:`.pyomo_model` translates its graph into a Pyomo model for algebraic
solvers, :mod:`.jit` compiles CasADi functions to C.
"""
