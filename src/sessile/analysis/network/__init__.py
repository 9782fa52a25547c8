"""Network construction: the contact network (:mod:`.contacts`) and the contact-angle mappings J(c) (:mod:`.mappings`).

The old names ``sessile.analysis.<module>`` stay aliases of these modules."""
