params:
  C1: 0.0
  C2: 2.239
  Cm1: 7.0493
  Cm2: 2.3958
  Cr2: 0.0772
  Cr0: 0.77
  g: 9.81
  max_steer_rad: 0.55
surfaces:
  road:
    Cr0: 0.0
    Cr2: 0.264
    Cm1: 8.696
    C2: 2.3381
  grass:
    Cr0: 0.8282
    Cr2: 0.337
    Cm1: 8.5625
    C2: 2.4216
  mud:
    Cr0: 2.3299
    Cr2: 1.035
    Cm1: 8.1619
    C2: 2.8687
  wet_leaves:
    Cr0: 0.568
    Cr2: 0.2692
    Cm1: 7.397
    C2: 1.2121
  waterhole:
    Cr0: 1.46
    Cr2: 1.8705
    Cm1: 8.0979
    C2: 3.1493
fit:
  command: python -m tools.identify data_dir=data/synth160k progress=false
  data_dir: data/synth160k
  dataset:
    episodes: 614
    seed: 0
    world: default
    fingerprint: bfc37d6fe33cae0f
    complete: false
  episodes: null
  seed: 0
  check_fraction: 0.25
  fit_episodes: 460
  check_episodes: 154
  fit_segments: 32655
  segment_steps: 5
  dt: 0.2
  surfaces:
  - road
  - grass
  - mud
  - wet_leaves
  - waterhole
  per_surface:
  - Cr0
  - Cr2
  - Cm1
  - C2
  too_little_data: []
  loss: soft_l1
  residual_scale:
    speed_mps: 0.1
    position_m: 0.1
    yaw_rad: 0.05
  max_nfev: 100
  solver:
    cost: 994787.29
    evaluations: 32
    message: '`ftol` termination condition is satisfied. / `ftol` termination condition
      is satisfied. / `ftol` termination condition is satisfied.'
  runtime_s: 114.9
  metrics_note: open loop from measured starts on held-out episodes; speed_rel = mean|dV|
    / mean V over the horizon's steps, position_m at its end; groups by the start
    row's surface
  metrics:
    initial:
      1s:
        overall:
          segments: 12014
          diverged: 0
          speed_rel: 0.4201
          speed_rms_mps: 0.906
          position_m: 0.8134
        road:
          segments: 5189
          diverged: 0
          speed_rel: 0.2249
          speed_rms_mps: 0.5857
          position_m: 0.6194
        grass:
          segments: 3159
          diverged: 0
          speed_rel: 0.4253
          speed_rms_mps: 0.87
          position_m: 0.8031
        mud:
          segments: 1229
          diverged: 0
          speed_rel: 1.3016
          speed_rms_mps: 1.4292
          position_m: 1.203
        wet_leaves:
          segments: 739
          diverged: 0
          speed_rel: 0.4559
          speed_rms_mps: 0.9171
          position_m: 1.0265
        waterhole:
          segments: 944
          diverged: 0
          speed_rel: 1.5176
          speed_rms_mps: 1.3375
          position_m: 1.1067
        near_obstacle:
          segments: 754
          diverged: 0
          speed_rel: 0.5987
          speed_rms_mps: 1.0741
          position_m: 0.9805
      3s:
        overall:
          segments: 9745
          diverged: 0
          speed_rel: 0.5556
          speed_rms_mps: 1.1402
          position_m: 3.0657
        road:
          segments: 4170
          diverged: 0
          speed_rel: 0.3516
          speed_rms_mps: 0.8739
          position_m: 2.5814
        grass:
          segments: 2609
          diverged: 0
          speed_rel: 0.5559
          speed_rms_mps: 1.1124
          position_m: 2.9947
        mud:
          segments: 1002
          diverged: 0
          speed_rel: 1.2571
          speed_rms_mps: 1.6206
          position_m: 4.09
        wet_leaves:
          segments: 542
          diverged: 0
          speed_rel: 0.5733
          speed_rms_mps: 1.1109
          position_m: 3.3596
        waterhole:
          segments: 850
          diverged: 0
          speed_rel: 1.4317
          speed_rms_mps: 1.5242
          position_m: 3.838
        near_obstacle:
          segments: 572
          diverged: 0
          speed_rel: 0.7456
          speed_rms_mps: 1.309
          position_m: 3.7002
    fitted_global:
      1s:
        overall:
          segments: 12014
          diverged: 0
          speed_rel: 0.1506
          speed_rms_mps: 0.3795
          position_m: 0.3828
        road:
          segments: 5189
          diverged: 0
          speed_rel: 0.118
          speed_rms_mps: 0.3144
          position_m: 0.3796
        grass:
          segments: 3159
          diverged: 0
          speed_rel: 0.086
          speed_rms_mps: 0.2712
          position_m: 0.2766
        mud:
          segments: 1229
          diverged: 0
          speed_rel: 0.5155
          speed_rms_mps: 0.619
          position_m: 0.5085
        wet_leaves:
          segments: 739
          diverged: 0
          speed_rel: 0.1225
          speed_rms_mps: 0.3464
          position_m: 0.5451
        waterhole:
          segments: 944
          diverged: 0
          speed_rel: 0.5529
          speed_rms_mps: 0.5672
          position_m: 0.4293
        near_obstacle:
          segments: 754
          diverged: 0
          speed_rel: 0.1747
          speed_rms_mps: 0.4014
          position_m: 0.4273
      3s:
        overall:
          segments: 9745
          diverged: 0
          speed_rel: 0.2072
          speed_rms_mps: 0.5102
          position_m: 1.5024
        road:
          segments: 4170
          diverged: 0
          speed_rel: 0.1709
          speed_rms_mps: 0.4555
          position_m: 1.5
        grass:
          segments: 2609
          diverged: 0
          speed_rel: 0.1563
          speed_rms_mps: 0.4681
          position_m: 1.2541
        mud:
          segments: 1002
          diverged: 0
          speed_rel: 0.5081
          speed_rms_mps: 0.7363
          position_m: 1.9061
        wet_leaves:
          segments: 542
          diverged: 0
          speed_rel: 0.174
          speed_rms_mps: 0.4412
          position_m: 1.7998
        waterhole:
          segments: 850
          diverged: 0
          speed_rel: 0.4475
          speed_rms_mps: 0.5825
          position_m: 1.4446
        near_obstacle:
          segments: 572
          diverged: 0
          speed_rel: 0.2359
          speed_rms_mps: 0.5326
          position_m: 1.7485
    fitted:
      1s:
        overall:
          segments: 12014
          diverged: 0
          speed_rel: 0.0596
          speed_rms_mps: 0.1687
          position_m: 0.2602
        road:
          segments: 5189
          diverged: 0
          speed_rel: 0.0392
          speed_rms_mps: 0.1348
          position_m: 0.2898
        grass:
          segments: 3159
          diverged: 0
          speed_rel: 0.0482
          speed_rms_mps: 0.1315
          position_m: 0.2187
        mud:
          segments: 1229
          diverged: 0
          speed_rel: 0.1628
          speed_rms_mps: 0.227
          position_m: 0.1881
        wet_leaves:
          segments: 739
          diverged: 0
          speed_rel: 0.0877
          speed_rms_mps: 0.2314
          position_m: 0.421
        waterhole:
          segments: 944
          diverged: 0
          speed_rel: 0.1252
          speed_rms_mps: 0.1345
          position_m: 0.128
        near_obstacle:
          segments: 754
          diverged: 0
          speed_rel: 0.131
          speed_rms_mps: 0.3107
          position_m: 0.3556
      3s:
        overall:
          segments: 9745
          diverged: 0
          speed_rel: 0.0657
          speed_rms_mps: 0.1809
          position_m: 0.9547
        road:
          segments: 4170
          diverged: 0
          speed_rel: 0.0507
          speed_rms_mps: 0.1688
          position_m: 1.0086
        grass:
          segments: 2609
          diverged: 0
          speed_rel: 0.055
          speed_rms_mps: 0.15
          position_m: 0.8393
        mud:
          segments: 1002
          diverged: 0
          speed_rel: 0.1395
          speed_rms_mps: 0.2392
          position_m: 0.8876
        wet_leaves:
          segments: 542
          diverged: 0
          speed_rel: 0.0826
          speed_rms_mps: 0.2078
          position_m: 1.4512
        waterhole:
          segments: 850
          diverged: 0
          speed_rel: 0.1072
          speed_rms_mps: 0.1435
          position_m: 0.657
        near_obstacle:
          segments: 572
          diverged: 0
          speed_rel: 0.1129
          speed_rms_mps: 0.2747
          position_m: 1.1773
