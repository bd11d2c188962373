"""FMU controllers (FMI 2.0 / 3.0 co-simulation) through FMPy, an optional extra
(`pip install 'pantocosim[fmi]'`): binding (which FMU variable feeds or is fed by which plant
signal, pure), instance (the FMI calls), and controllers/fmu.py (the controller the client runs)."""
