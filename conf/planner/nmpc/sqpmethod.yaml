# The surrogate NLP of planner/nmpc=ipopt solved by casadi's sqpmethod with qrqp
# (planner/control/nmpc_surrogate.py): about 2x faster, rarely stops at a worse local optimum.
# Every other key as in ipopt.yaml (nlp.options here are sqpmethod's).
defaults:
  - ipopt
  - _self_

_target_: planner.control.nmpc_surrogate.SqpNMPC
