# BADGR's reward over the ensemble's mean predictions (planner/control/reward.py): collision,
# goal bearing and bumpiness per step, plus a preference weight per predicted event class.
_target_: planner.control.reward.BadgrReward
position_weight: 1.0          # a_pos: angle between the predicted position and the goal / pi
bumpiness_weight: 0.5         # a_bum
discount: 1.0                 # gamma per step (1: the paper's plain sum)
event_weights: null           # null: the defaults in reward.py; else class -> weight of its mean probability
scored_steps: null            # only the first K predicted steps count (null: all)
