"""Scenario files: scenario (TOML -> frozen dataclasses, --set), schema (typed accessors that collect
problems), errors (ScenarioError: every problem at once), expect (a summary against [expect]),
checks (what needs the built plant), controllers ([controllers.GROUP]: one controller per pantograph).
"""
