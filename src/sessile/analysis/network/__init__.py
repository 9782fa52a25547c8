"""Network construction: the contact network (:mod:`.contacts`) and the contact-angle mappings J(c) (:mod:`.mappings`)."""
