"""plant-server watch: a live view of a running plant, as an observer (SPEC.md §4.13)."""
