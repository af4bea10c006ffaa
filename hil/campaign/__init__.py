"""Campaigns: many walks built on the single-walk bench (``hil.runner.run_scenario``).

Generated campaigns (`amos-hil campaign SPEC.toml --out DIR`): ``spec`` (the
campaign file), ``generate`` (courses from the seed), ``oracle`` (a course's
expectations from the gait table and the gait's stride), ``tasks`` (one run,
one Dask task, in the worker's own folder), ``cluster`` (the embedded
LocalCluster or a lab's scheduler), ``store`` (DIR/results.jsonl),
``shrink`` (a failing course to a smallest one), ``ab`` (paired A/B
statistics), ``report`` (terminal, JSON, report.md, junit.xml) and ``cli``.
"""
