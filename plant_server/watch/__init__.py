"""A live view of a running plant, as an observer (SPEC.md §4.13): observer, view, plot; the
command is plant_server/commands/watch.py."""
