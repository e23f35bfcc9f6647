"""The paper's studies and report on top of the co-simulation runtime (docs/design.md).

The report of ``orchestrate paper`` (:mod:`.report`) and what it is made of: the analysis of
runs against the paper (:mod:`.analysis`), the parameter studies (:mod:`.studies`), unbalance
(:mod:`.unbalance`), the PID baseline (:mod:`.pid_comparison`), the plant options
(:mod:`.plant_options`), the stability margins (:mod:`.margins`, :mod:`.flatness_margins`,
:mod:`.margins_report`) and the benchmarks (:mod:`.bench`).
"""
