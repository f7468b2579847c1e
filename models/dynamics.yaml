params:
  C1: 0.0
  C2: 2.2532
  Cm1: 7.1755
  Cm2: 2.4165
  Cr2: 0.1108
  Cr0: 0.6735
  g: 9.81
  max_steer_rad: 0.55
surfaces:
  road:
    Cr0: 0.0
    Cr2: 0.2614
    Cm1: 8.7093
    C2: 2.3538
  grass:
    Cr0: 0.791
    Cr2: 0.3244
    Cm1: 8.4565
    C2: 2.494
  mud:
    Cr0: 2.3462
    Cr2: 1.0411
    Cm1: 8.2546
    C2: 2.8112
  wet_leaves:
    Cr0: 0.5874
    Cr2: 0.2878
    Cm1: 7.6369
    C2: 1.1938
  waterhole:
    Cr0: 1.4852
    Cr2: 1.93
    Cm1: 8.1911
    C2: 3.1092
fit:
  command: python -m tools.identify data_dir=data/synth1040 progress=false
  data_dir: data/synth1040
  dataset:
    episodes: 1040
    seed: 0
    world: default
    fingerprint: ecc468fb6ce99921
    complete: false
  episodes: null
  seed: 0
  check_fraction: 0.25
  fit_episodes: 780
  check_episodes: 260
  fit_segments: 61127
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
    cost: 1839485.63
    evaluations: 33
    message: '`ftol` termination condition is satisfied. / `ftol` termination condition
      is satisfied. / `ftol` termination condition is satisfied.'
  runtime_s: 687.2
  metrics_note: open loop from measured starts on held-out episodes; speed_rel = mean|dV|
    / mean V over the horizon's steps, position_m at its end; groups by the start
    row's surface
  metrics:
    initial:
      1s:
        overall:
          segments: 18942
          diverged: 0
          speed_rel: 0.4201
          speed_rms_mps: 0.903
          position_m: 0.8055
        road:
          segments: 7279
          diverged: 0
          speed_rel: 0.2261
          speed_rms_mps: 0.582
          position_m: 0.6147
        grass:
          segments: 6194
          diverged: 0
          speed_rel: 0.4283
          speed_rms_mps: 0.8602
          position_m: 0.7796
        mud:
          segments: 1452
          diverged: 0
          speed_rel: 1.2758
          speed_rms_mps: 1.4281
          position_m: 1.2076
        wet_leaves:
          segments: 1053
          diverged: 0
          speed_rel: 0.4665
          speed_rms_mps: 0.9654
          position_m: 1.0321
        waterhole:
          segments: 1401
          diverged: 0
          speed_rel: 1.4562
          speed_rms_mps: 1.4165
          position_m: 1.1924
        near_obstacle:
          segments: 1563
          diverged: 0
          speed_rel: 0.5533
          speed_rms_mps: 1.0258
          position_m: 0.9234
      3s:
        overall:
          segments: 15327
          diverged: 0
          speed_rel: 0.5555
          speed_rms_mps: 1.1365
          position_m: 3.1196
        road:
          segments: 5916
          diverged: 0
          speed_rel: 0.3482
          speed_rms_mps: 0.8537
          position_m: 2.6065
        grass:
          segments: 5148
          diverged: 0
          speed_rel: 0.5659
          speed_rms_mps: 1.1028
          position_m: 3.0326
        mud:
          segments: 1133
          diverged: 0
          speed_rel: 1.2315
          speed_rms_mps: 1.6075
          position_m: 4.054
        wet_leaves:
          segments: 753
          diverged: 0
          speed_rel: 0.6205
          speed_rms_mps: 1.2255
          position_m: 3.8033
        waterhole:
          segments: 1293
          diverged: 0
          speed_rel: 1.4102
          speed_rms_mps: 1.606
          position_m: 4.1981
        near_obstacle:
          segments: 1084
          diverged: 0
          speed_rel: 0.7048
          speed_rms_mps: 1.2997
          position_m: 3.5947
    fitted_global:
      1s:
        overall:
          segments: 18942
          diverged: 0
          speed_rel: 0.1439
          speed_rms_mps: 0.3694
          position_m: 0.364
        road:
          segments: 7279
          diverged: 0
          speed_rel: 0.1183
          speed_rms_mps: 0.3103
          position_m: 0.3742
        grass:
          segments: 6194
          diverged: 0
          speed_rel: 0.0772
          speed_rms_mps: 0.2337
          position_m: 0.2434
        mud:
          segments: 1452
          diverged: 0
          speed_rel: 0.5278
          speed_rms_mps: 0.6419
          position_m: 0.5297
        wet_leaves:
          segments: 1053
          diverged: 0
          speed_rel: 0.1238
          speed_rms_mps: 0.3625
          position_m: 0.5252
        waterhole:
          segments: 1401
          diverged: 0
          speed_rel: 0.5699
          speed_rms_mps: 0.6162
          position_m: 0.4971
        near_obstacle:
          segments: 1563
          diverged: 0
          speed_rel: 0.181
          speed_rms_mps: 0.4211
          position_m: 0.4125
      3s:
        overall:
          segments: 15327
          diverged: 0
          speed_rel: 0.1921
          speed_rms_mps: 0.4798
          position_m: 1.4536
        road:
          segments: 5916
          diverged: 0
          speed_rel: 0.1634
          speed_rms_mps: 0.429
          position_m: 1.4924
        grass:
          segments: 5148
          diverged: 0
          speed_rel: 0.1265
          speed_rms_mps: 0.3692
          position_m: 1.0823
        mud:
          segments: 1133
          diverged: 0
          speed_rel: 0.5022
          speed_rms_mps: 0.7312
          position_m: 1.8555
        wet_leaves:
          segments: 753
          diverged: 0
          speed_rel: 0.1918
          speed_rms_mps: 0.496
          position_m: 2.1233
        waterhole:
          segments: 1293
          diverged: 0
          speed_rel: 0.5024
          speed_rms_mps: 0.6697
          position_m: 1.7477
        near_obstacle:
          segments: 1084
          diverged: 0
          speed_rel: 0.2518
          speed_rms_mps: 0.5814
          position_m: 1.7689
    fitted:
      1s:
        overall:
          segments: 18942
          diverged: 0
          speed_rel: 0.0617
          speed_rms_mps: 0.1775
          position_m: 0.2489
        road:
          segments: 7279
          diverged: 0
          speed_rel: 0.0398
          speed_rms_mps: 0.1342
          position_m: 0.283
        grass:
          segments: 6194
          diverged: 0
          speed_rel: 0.0492
          speed_rms_mps: 0.127
          position_m: 0.1977
        mud:
          segments: 1452
          diverged: 0
          speed_rel: 0.1735
          speed_rms_mps: 0.2463
          position_m: 0.1914
        wet_leaves:
          segments: 1053
          diverged: 0
          speed_rel: 0.0851
          speed_rms_mps: 0.2323
          position_m: 0.384
        waterhole:
          segments: 1401
          diverged: 0
          speed_rel: 0.1229
          speed_rms_mps: 0.1555
          position_m: 0.1392
        near_obstacle:
          segments: 1563
          diverged: 0
          speed_rel: 0.1424
          speed_rms_mps: 0.346
          position_m: 0.3539
      3s:
        overall:
          segments: 15327
          diverged: 0
          speed_rel: 0.0688
          speed_rms_mps: 0.1986
          position_m: 0.9478
        road:
          segments: 5916
          diverged: 0
          speed_rel: 0.0514
          speed_rms_mps: 0.1682
          position_m: 1.0191
        grass:
          segments: 5148
          diverged: 0
          speed_rel: 0.0565
          speed_rms_mps: 0.1505
          position_m: 0.7613
        mud:
          segments: 1133
          diverged: 0
          speed_rel: 0.147
          speed_rms_mps: 0.2606
          position_m: 0.8733
        wet_leaves:
          segments: 753
          diverged: 0
          speed_rel: 0.0865
          speed_rms_mps: 0.2224
          position_m: 1.6448
        waterhole:
          segments: 1293
          diverged: 0
          speed_rel: 0.1225
          speed_rms_mps: 0.2007
          position_m: 0.6993
        near_obstacle:
          segments: 1084
          diverged: 0
          speed_rel: 0.1386
          speed_rms_mps: 0.3771
          position_m: 1.3343
