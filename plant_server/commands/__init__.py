"""The plant-server commands, one module per command, named after it (`plant-server study` is
commands/study.py). Each has `register(sub)`, which adds its parser to the subparsers and sets
`func=main`, and `main(args) -> exit status` (0 ok, 1 the run or a check failed, 2 bad input).
The table of them is plant_server/cli.py's COMMANDS; what run, serve and report print is
console.py. The work itself lives in the packages (launch, calibration, studies, validation,
results, watch, replay): a command reads its arguments, calls it and says what happened.
"""
