"""Readers, sidecar labels and the Lightning DataModule; the embedded simulator lives in ``datamodules.sim``."""
