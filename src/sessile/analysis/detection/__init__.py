"""Community detection on the contact network: Leiden and components (:mod:`.communities`), our signed Louvain (:mod:`.louvain`), partition similarity and consensus (:mod:`.similarity`), the resampled-network test (:mod:`.resampling`).

The old names ``sessile.analysis.<module>`` stay aliases of these modules."""
