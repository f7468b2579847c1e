# @package hydra.launcher
# Your SLURM cluster: edit these, then python -m tools.study -m +experiment=NAME hydra/launcher=cluster
# (submitit's own keys: hydra-submitit-launcher's SlurmQueueConf, e.g. qos, account, constraint,
# additional_parameters). Point `store=` at a folder every node sees.
defaults:
  - submitit_slurm
partition: null             # e.g. cpu; null: the cluster's default partition
timeout_min: 240
cpus_per_task: 4
gpus_per_node: 0
mem_gb: 16
