"""Measures of a colony and of its partitions, by family:

- order (:mod:`.order`): S, S_sigma, the radial order S_r;
- density (:mod:`.density`): g(r) and the packing fraction eta (its kernels in :mod:`.packing`);
- correlation (:mod:`.correlation`): C2(r), its zero crossing, Pearson's r;
- contact structure (:mod:`.structure`): contact numbers and contact-angle statistics of the bulk;
- domains (:mod:`.domains`): sizes, enclosing radii, silhouette;
- layers (:mod:`.layers`, 3D): the fraction of cells out of the first layer."""
