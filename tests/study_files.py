"""Study files shared by the study tests (not a test module).

``TINY``: the smallest study that exercises every task kind: two thesis-preset colonies to
generation 6, a two-value c_t sweep with resampling, a series, and the bundled K-12 colony
(frame 88).
"""

TINY = """
[model]
preset = "thesis"
[model.physics]
drag = 2.0
[ensemble]
colonies = 2
seed = 3
until_generation = 6.0
[frames]
generations = [5.0, 6.0]
nmi_generation = 6.0
snapshots = [6.0]
series_from = 5.0
series_step = 0.5
[sweep]
mappings = ["heaviside", "linear"]
ct = [0.2, 0.96]
repeats = 2
resamples = 2
resample_ct = [0.96]
consensus_ct = 0.2
[series]
mappings = ["heaviside", "linear"]
ct = [0.96]
repeats = 1
[[real]]
file = "bundled:k12"
frame = 88
"""
