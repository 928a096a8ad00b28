# Simulator-state teacher† (sim_state), cpu preset. Written by python -m lit_modules.presets.
seed_everything: 0
trainer:
  default_root_dir: runs/cpu/sim_state/seed0
  accelerator: auto
  devices: 1
  gradient_clip_val: 1.0
  log_every_n_steps: 10
  max_steps: 1200
  max_epochs: 12
  precision: 32-true
  val_check_interval: 400
  check_val_every_n_epoch: null
model:
  config:
    config_id: sim_state
    interface: sim_state
    encoder:
      backbone: lcnet_035
      pretrained_path: weights/lcnet_035_pretrained.safetensors
      history_grad: false
      frozen_stages: 3
    planner:
      hidden: 128
      layers: 2
      heads: 4
      mlp_ratio: 4.0
      dropout: 0.1
      slot_layers: 1
    losses:
      wp: 1.0
      obj: 0.0
      attr: 0.0
      sel: 0.0
      dyn: 0.0
      fwd: 0.5
      wpd: 0.0
      final: 0.0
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
    root: data/quick
    generate_preset: quick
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
    - 128
    - 96
    views:
    - front
    - left
    - right
    - rear
    history: 2
    sample_interval: 2
    eval_sample_interval: 10
    sidecar_in_eval: true
    seed: 0
    subset_val_size: 256
    loader:
      batch_size: 16
      num_workers: 0
      pin_memory: false
    teacher:
      mode: none
      file: null
    cache:
      enabled: true
      dir: null
      frozen_features: true
run:
  checkpoint_every_n_steps: 400
  subset_val_every_n_steps: 200
  early_stop_patience: 3
  resume: true
