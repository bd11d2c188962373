"""What plant-server study (plant_server/commands/study.py, with the study file's format) runs:
cases (the study file and its cases), runner (running them), table (the comparison table, its
files and the doc block), flags (what a row's flags say), plots.
"""
