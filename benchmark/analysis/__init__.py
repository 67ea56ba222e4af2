"""Reading results back: profiles, summaries, seed statistics and regression checks of rows
(:mod:`benchmark.analysis.statistics`), problems that changed under one name
(:mod:`benchmark.analysis.problem_changes`) and the comparison of results folders
(:mod:`benchmark.analysis.folders`).

Above :mod:`benchmark.store`, which it reads; it runs nothing.
"""
