"""Offline sidecar labels S_t = (B_t, G_t, C_t, F_t), built from simulator state."""
