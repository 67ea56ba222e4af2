"""MPC machinery: solving the same NLP many times, fast.

:mod:`.fast_mpc` holds the warm-started, parameterised NLP of the receding horizon (its
settings and solve options in :mod:`.settings`), :mod:`.rti` the real-time iteration (one SQP
step per sample), :mod:`.nlp_choice` the compile-time warm-up that picks fatrop or Ipopt.
"""
