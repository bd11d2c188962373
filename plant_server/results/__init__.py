"""A run's results folder: format (the files and the trace's layout), json_file (run.json and
summary.json, written whole or not at all), recorder (the run's side), trace_writer (the child
process writing trace.csv and the wire recording), trace (reading trace.csv), wire_recording
(reading recording.msgpack), report (summary and plots rebuilt from the folder), plots (on
figure_base's canvas; compare_plot for several runs).
"""
