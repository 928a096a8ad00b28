# The converged recipe, cpu preset. Written by python -m lit_modules.presets.
trainer:
  max_steps: 150000
  max_epochs: -1
  val_check_interval: 1000
model:
  config:
    losses:
      scaled: true
data:
  config:
    eval_sample_interval: 2
run:
  checkpoint_every_n_steps: 1000
  subset_val_every_n_steps: 0
  early_stop_patience: 10
  lr_decays: 3
  lr_decay_patience: 4
