"""The plants the serving loop steps: base (the Plant protocol and what every plant shares), lumped
(pantograph + lumped catenary), fe (pantograph + finite-element catenary), groups (a plant with several pantographs: each one's
channels, GROUP.NAME).
"""
