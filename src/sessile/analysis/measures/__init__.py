"""Measures of a colony and of its partitions: orientational order (:mod:`.order`: S, S_sigma, S_r), pair structure and correlation (:mod:`.structure`: g(r), C2(r), contact statistics, Pearson), density (:mod:`.packing`: eta), domains (:mod:`.domains`: sizes, enclosing radii, silhouette).

The old names ``sessile.analysis.<module>`` stay aliases of these modules."""
