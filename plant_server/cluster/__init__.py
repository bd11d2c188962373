"""Where the many runs of a study or a calibration go (--executor): spec (the option), backends
(this machine's process pool), dask_backend (a Dask cluster), on_worker (what runs on a Dask
worker), drive (submit, collect, never hang), manifest (what is done, for resuming), bundle
(a results folder shipped back), progress (the bar), evaluations (calibration's map).
docs/cluster.md is the user's side of it.
"""
