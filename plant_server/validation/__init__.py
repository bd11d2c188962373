"""The models checked against the thesis and EN 50318, and the documents that says so: thesis
(what plant-server validate writes, plant_server/commands/validate.py) and doc, fe (docs/fe-validation.md) and fe_doc (with fe_ch8_doc, fe_notes_doc), runs, wave, static_plot.
"""
