"""Models, losses and LightningModules for every configuration of the control ladder."""
