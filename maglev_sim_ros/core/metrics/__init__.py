"""
What a run is judged by: ride comfort and the margins a control engineer checks.

:mod:`.comfort` the frequency-weighted r.m.s. acceleration of ISO 2631-1 (weighting W_k),
its maximum transient vibration value and the Sperling ride index Wz, from an acceleration
history; :mod:`.kpi` a run's key figures (gap margin, contact, currents, peak car-body
acceleration, the comfort indices per section); :mod:`.running` the same figures kept
while a run goes on (per step a copy into block buffers, the comfort history in a ring
buffer of bounded length: what the ``sim`` node reports). Plain numpy and scipy on arrays:
the studies, the trips, the node and ``analyze`` (on a recording) call the same functions.
"""
