"""What plant-server calibrate (plant_server/commands/calibrate.py) does: fit (fitting parameters
to a table), report (the parameter file and the report written), stat_table (the published
table), steady (steady runs), checks and report_checks (what the fit means), settings.
"""
