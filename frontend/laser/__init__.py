"""Parts of Chen & Wang's appearance-based topological inference over 2D laser scans (seed 001).

One concept per module: ``wavelet`` (3-level db1 compression), ``segmentation`` (submaps by
heading change and scan dissimilarity, fixed-length topological nodes), ``pca_space`` (the map
space, eqs. 1-4), ``submap_model`` (Gaussian submap models and the observation likelihood,
eqs. 6-9) and ``markov`` (the two-level Markov inference, eqs. 11-22); beyond the paper,
``scan_map`` (the mapped scans by slot: labels, ranges, eigenframes, submap sums),
``verification`` (the ICP fitness bounds and the odometry gate), ``odometry_record`` (the stored
scans' odometry and the gate's checks between them), ``revisits`` (sequence check, partners and
tracking of a confirmed revisit), ``local_submap`` (neighbouring scans merged into one ICP
target), ``alignment`` (the batched ICP checks that make a match) and ``config`` (every
parameter).
"""
