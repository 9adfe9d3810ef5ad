"""map_scorer on a fleet's bags, with Ray: one replay task per bag, a tree of state merges.

    python -m map_scorer_fleet run --bags 'fleet/*/*.mcap' --out OUT --params-file F

`plan` is the job's plan (pure), `bags` finds the bags and reads their start time and vehicle,
`tasks` is what a worker does (one replay, one merge, each through the map_scorer binary),
`work` keeps every task's state for reuse, `run` drives the job, `cli` parses its command line.
"""
