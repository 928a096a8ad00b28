# RU-sidecar, teacher-aligned (ru_sidecar_teacher), paper preset. Written by python -m lit_modules.presets.
seed_everything: 0
trainer:
  default_root_dir: runs/paper/ru_sidecar_teacher/seed0
  accelerator: auto
  devices: 1
  gradient_clip_val: 1.0
  log_every_n_steps: 10
  max_steps: 50000
  max_epochs: 12
  precision: bf16-mixed
  val_check_interval: 2000
  check_val_every_n_epoch: null
model:
  config:
    config_id: ru_sidecar_teacher
    interface: student
    encoder:
      backbone: convnext_tiny
      pretrained_path: null
      history_grad: true
      frozen_stages: 0
    planner:
      hidden: 512
      layers: 8
      heads: 8
      mlp_ratio: 4.0
      dropout: 0.1
      slot_layers: 3
    losses:
      wp: 1.0
      obj: 1.0
      attr: 0.5
      sel: 1.0
      dyn: 1.0
      fwd: 0.5
      wpd: 0.05
      final: 0.05
      fwdT: 0.0
      sel_rank: 0.0
      scaled: false
    n_slots: 16
    k: 5
  lr: 0.0002
  weight_decay: 0.0001
  lr_schedule: constant
  warmup_steps: 0
  fused_adamw: true
data:
  config:
    root: data/lmdrive
    generate_preset: null
    labels:
      dir: null
      build: true
      workers: 2
    splits:
      mode: route
      ratio:
      - 0.759129
      - 0.120435
      - 0.120435
      seed: 0
    image_size:
    - 224
    - 224
    views:
    - front
    - left
    - right
    - rear
    history: 3
    sample_interval: 1
    eval_sample_interval: 1
    sidecar_in_eval: true
    seed: 0
    subset_val_size: 4096
    loader:
      batch_size: 128
      num_workers: 8
      pin_memory: true
    teacher:
      mode: valid
      file: runs/paper/sim_state/teacher.parquet
    cache:
      enabled: true
      dir: null
      frozen_features: false
run:
  checkpoint_every_n_steps: 1000
  subset_val_every_n_steps: 1000
  early_stop_patience: 4
  resume: true
