#!/usr/bin/env bash
# One fit of a ladder row over several nodes: DDP with one SLURM task per GPU. Lightning
# reads SLURM's environment (ranks, master address) itself. Build the labels and the frame
# cache once beforehand, on a filesystem every node sees (see docs/scaling.md):
#
#   DATA=/shared/lmdrive CONFIG=configs/paper/ru_sidecar.yaml sbatch scripts/slurm_fit.sh [fit overrides]
#
#SBATCH --job-name=ru-sidecar-fit
#SBATCH --nodes=2
#SBATCH --ntasks-per-node=4
#SBATCH --gpus-per-node=4
#SBATCH --cpus-per-task=8
#SBATCH --time=24:00:00
set -euo pipefail
CONFIG="${CONFIG:-configs/paper/ru_sidecar.yaml}"
DATA="${DATA:?set DATA to the dataset root on the shared filesystem}"
RUN="${RUN:-runs/paper/$(basename "$CONFIG" .yaml)/seed0}"
srun .venv/bin/python -m lit_modules.fit --config "$CONFIG" \
    --data.config.root "$DATA" --trainer.default_root_dir "$RUN" \
    --trainer.num_nodes "$SLURM_JOB_NUM_NODES" --trainer.devices "$SLURM_NTASKS_PER_NODE" \
    --trainer.strategy ddp "$@"
