"""The workbench's whole-robot replay in Newton: k-step multiple shooting of logged commands through the
simulator's own chain (``backend``), its worlds (``shooting``), candidate parameter sets (``candidates``),
results (``result``), the command line (``cli``) and simulated crouch logs (``logs``)."""
