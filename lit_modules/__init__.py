"""Models, losses and LightningModules for every configuration of the control ladder."""

import os

# OpenMP threads sleep at barriers instead of spinning. With a spinning team, one other
# busy process on a two-core machine made a two-thread step 2.4-2.8x slower; sleeping,
# 1.5-1.6x at the same speed alone (benchmarks/contention.py). Read when torch loads its
# OpenMP runtime, so it is set here, before any module of the package imports torch; a
# value already in the environment wins.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
