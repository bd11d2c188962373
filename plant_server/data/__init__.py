"""The data files the plant side reads (TOML tables, each saying where its numbers come from),
located here once. Their names are a contract: scenarios and docs name them.
"""
from __future__ import annotations

from pathlib import Path

DATA_DIR = Path(__file__).resolve().parent

CATENARIES_FILE = DATA_DIR / "catenaries.toml"         # the FE catenary systems (SYT 7.0/9.8, SYT 15/15)
EN50318_FILE = DATA_DIR / "en50318.toml"               # the EN 50318 reference model and its ranges
PANTOGRAPHS_FILE = DATA_DIR / "pantographs.toml"       # the lumped-mass pantograph parameter sets
THESIS_TABLES_FILE = DATA_DIR / "thesis_tables.toml"   # the thesis's published figures (aero uplift, tables)
CALIBRATED_2MASS_FILE = DATA_DIR / "thesis-2mass-calibrated.toml"  # `plant-server calibrate`'s fit
