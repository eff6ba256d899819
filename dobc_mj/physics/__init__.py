"""The MuJoCo side: the MJCF generator, the simulation (the only code with the env that touches MjModel and
MjData), its compiled kernels and the batched sweep, the exact linear reference and the validation."""
